//! The batched kernel of plain pair contacts: touching pairs queued, gathered into
//! [`LANES`] lanes, eq 3.1 ([`eq31`]) evaluated lane by lane in vector registers, and the
//! forces scattered back in queue order.

use super::*;

/// Contacts evaluated together by [`contact_lanes`]: enough for the widest vector unit.
pub(super) const LANES: usize = 8;

/// The contacts of a batch, one array element per contact ("lane").
#[derive(Clone, Copy, Default)]
pub(super) struct Lanes {
    pub(super) d: [[f64; LANES]; 3],
    pub(super) rsum: [f64; LANES],
    pub(super) v: [[f64; LANES]; 3],
    pub(super) arm: [[f64; LANES]; 3],
    /// Inverse masses of the two bodies (0 for fixed grit).
    pub(super) im: [[f64; LANES]; 2],
    pub(super) shear: [[f64; LANES]; 3],
}

/// What [`contact_lanes`] gives back per lane.
#[derive(Clone, Copy, Default)]
pub(super) struct LanesOut {
    pub(super) f: [[f64; LANES]; 3],
    pub(super) c: [[f64; LANES]; 3],
    pub(super) shear: [[f64; LANES]; 3],
    pub(super) overlap: [f64; LANES],
}

/// Eq 3.1 without the extensions ([`eq31`]) for a batch of contacts in overlap, lane by
/// lane: the kernel has no branch, so the compiler evaluates the lanes in vector registers.
#[inline(always)]
pub(super) fn contact_lanes(c: &Consts, a: &Lanes, o: &mut LanesOut) {
    for l in 0..LANES {
        let (dx, dy, dz) = (a.d[0][l], a.d[1][l], a.d[2][l]);
        let dist = (dx * dx + dy * dy + dz * dz).sqrt();
        let inv = 1.0 / dist;
        let n = [dx * inv, dy * inv, dz * inv];
        let delta = a.rsum[l] - dist;
        let (imi, imj) = (a.im[0][l], a.im[1][l]);
        let touch = Touch {
            n,
            delta,
            v: [a.v[0][l], a.v[1][l], a.v[2][l]],
            arm: [a.arm[0][l], a.arm[1][l], a.arm[2][l]],
            m_eff: 1.0 / (imi + imj),
            mu: c.friction.for_pair(imi, imj),
        };
        let shear = [a.shear[0][l], a.shear[1][l], a.shear[2][l]];
        put_lane(
            [&mut o.f, &mut o.c, &mut o.shear],
            l,
            n,
            eq31(&c.law, &touch, shear),
        );
        o.overlap[l] = delta / a.rsum[l];
    }
}

/// Lane `l` of a batch's result from eq 3.1's: the force on the first body (F_n n + F_t),
/// n × F_t (the friction torque over −r) and the new history, into `[f, c, shear]`.
#[inline(always)]
pub(super) fn put_lane(out: [&mut [[f64; LANES]; 3]; 3], l: usize, n: [f64; 3], r: Eq31) {
    let [f, c, sh] = out;
    let Eq31 { fn_s, ft, shear } = r;
    let [nx, ny, nz] = n;
    let [ftx, fty, ftz] = ft;
    for k in 0..3 {
        sh[k][l] = shear[k];
        f[k][l] = fn_s * n[k] + ft[k];
    }
    c[0][l] = ny * ftz - nz * fty;
    c[1][l] = nz * ftx - nx * ftz;
    c[2][l] = nx * fty - ny * ftx;
}

/// The law's constants as the batched kernel reads them.
pub(super) struct Consts {
    pub(super) law: Law,
    pub(super) friction: Friction,
}

/// Which entries of which rows a call of [`rows_batched`] evaluates.
pub(super) enum Rows<'a> {
    /// The near entries of a block of rows.
    Near(std::ops::Range<usize>),
    /// The far entries of these rows.
    Far(&'a [u32]),
}

/// The plain kernel over `rows`: pairs apart have their history reset; pairs in overlap are
/// queued, evaluated [`LANES`] at a time and added to the bodies in queue order.
///
/// The portable listing ([`rows_portable`]) is compiled for AVX-512, for AVX2 and for the
/// baseline, and chosen at run time by the CPU's features: the lanes then run 8, 4 or 2
/// wide. Additions, multiplications, divisions and square roots round the same in every
/// width (nothing is fused or reassociated), so the three give bit-identical results.
///
/// On a CPU with AVX-512 the near entries are listed by [`super::wide::near_rows`] (unless
/// the kernel asks for the portable listing), with the same results.
pub(super) fn rows_batched(k: &Kernel<'_>, rows: Rows<'_>, out: &mut Out<'_>, s: &mut PassStats) {
    #[cfg(target_arch = "x86_64")]
    if let (Rows::Near(r), true) = (&rows, k.wide) {
        #[allow(unsafe_code)]
        // SAFETY: `k.wide` is set only where `wide::available()` said the CPU has the
        // features `near_rows` is compiled for.
        unsafe {
            super::wide::near_rows(k, r.clone(), out, s)
        };
        return;
    }
    rows_portable(k, rows, out, s);
}

/// [`rows_batched`] with the listing one pair at a time.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+avx2+fma", "x86_64+avx2+fma",))]
fn rows_portable(k: &Kernel<'_>, rows: Rows<'_>, out: &mut Out<'_>, s: &mut PassStats) {
    match rows {
        Rows::Near(r) => rows_batched_in(
            k,
            r.map(|i| (i, k.offsets[i] as usize..k.split[i] as usize)),
            out,
            s,
        ),
        Rows::Far(list) => rows_batched_in(
            k,
            list.iter().map(|&i| {
                let i = i as usize;
                (i, k.split[i] as usize..k.offsets[i + 1] as usize)
            }),
            out,
            s,
        ),
    }
}

#[inline(always)]
pub(super) fn rows_batched_in(
    k: &Kernel<'_>,
    rows: impl Iterator<Item = (usize, std::ops::Range<usize>)>,
    out: &mut Out<'_>,
    s: &mut PassStats,
) {
    let c = Consts {
        law: Law::new(&k.cfg.law, k.cfg.dt),
        friction: k.cfg.friction,
    };
    let mut lanes = Lanes::default();
    let mut res = LanesOut::default();
    // Row and entry (relative to the block) of each queued lane, one word each: one store
    // per listed pair instead of three.
    let mut queued = [0u64; LANES];
    let mut n = 0;
    for (i, range) in rows {
        let Sphere { x: xi, r: ri } = k.spheres[i];
        let row_tag = (i as u64) << 32;
        for e in range {
            let j = k.js[e] as usize;
            let sj = &k.spheres[j];
            let mut d = xi - sj.x;
            k.image.apply(&mut d);
            let rsum = ri + sj.r;
            let local = e - out.entry_base;
            let touch = d.norm_squared() < rsum * rsum;
            // Whether a pair touches is a coin toss in a dense bed, so it is not a branch:
            // every pair is written into slot `n` and only a touching one advances `n`. Its
            // history is taken into the slot and cleared in the list — a pair apart keeps
            // the zero, a touching one gets its new history from `scatter`.
            for a in 0..3 {
                lanes.d[a][n] = d[a];
            }
            lanes.rsum[n] = rsum;
            let sh = &mut out.shear[local];
            for a in 0..3 {
                lanes.shear[a][n] = sh[a];
            }
            *sh = Vec3::zeros();
            queued[n] = row_tag | local as u64;
            n += usize::from(touch);
            if n == LANES {
                gather_motion(k, &queued, out.entry_base, &mut lanes);
                contact_lanes(&c, &lanes, &mut res);
                scatter(k, &queued, &res, out, s);
                n = 0;
            }
        }
    }
    if n > 0 {
        gather_motion(k, &queued[..n], out.entry_base, &mut lanes);
        pad_lanes(&mut lanes, n);
        contact_lanes(&c, &lanes, &mut res);
        scatter(k, &queued[..n], &res, out, s);
    }
}

/// Unused lanes `n..` repeat lane 0, so they compute something finite; they are dropped.
#[inline(always)]
pub(super) fn pad_lanes(lanes: &mut Lanes, n: usize) {
    for l in n..LANES {
        for a in 0..3 {
            lanes.d[a][l] = lanes.d[a][0];
            lanes.v[a][l] = lanes.v[a][0];
            lanes.arm[a][l] = lanes.arm[a][0];
            lanes.shear[a][l] = lanes.shear[a][0];
        }
        lanes.rsum[l] = lanes.rsum[0];
        lanes.im[0][l] = lanes.im[0][0];
        lanes.im[1][l] = lanes.im[1][0];
    }
}

/// Row and entry (relative to the block) of a queued pair.
#[inline(always)]
pub(super) fn unpack(q: u64) -> (usize, usize) {
    ((q >> 32) as usize, (q & 0xffff_ffff) as usize)
}

/// The motion of the queued pairs into their lanes: relative velocity, the rotation's arm
/// (r_i ω_i + r_j ω_j) and the inverse masses. Read only for touching pairs.
#[inline(always)]
pub(super) fn gather_motion(k: &Kernel<'_>, queued: &[u64], base: usize, lanes: &mut Lanes) {
    for (l, &q) in queued.iter().enumerate() {
        let (i, local) = unpack(q);
        let j = k.js[local + base] as usize;
        let (bi, bj) = (&k.bodies[i], &k.bodies[j]);
        let v = bi.v - bj.v;
        let arm = k.spheres[i].r * bi.w + k.spheres[j].r * bj.w;
        for a in 0..3 {
            lanes.v[a][l] = v[a];
            lanes.arm[a][l] = arm[a];
        }
        lanes.im[0][l] = bi.im;
        lanes.im[1][l] = bj.im;
    }
}

/// Adds a batch's forces and friction torques to both bodies, in queue order, and stores the
/// new histories.
#[inline(always)]
pub(super) fn scatter(
    k: &Kernel<'_>,
    queued: &[u64],
    res: &LanesOut,
    out: &mut Out<'_>,
    s: &mut PassStats,
) {
    for (l, &q) in queued.iter().enumerate() {
        let (i, local) = unpack(q);
        let j = k.js[local + out.entry_base] as usize;
        let f = Vec3::new(res.f[0][l], res.f[1][l], res.f[2][l]);
        let c = Vec3::new(res.c[0][l], res.c[1][l], res.c[2][l]);
        out.shear[local] = Vec3::new(res.shear[0][l], res.shear[1][l], res.shear[2][l]);
        s.max_overlap_over_d = s.max_overlap_over_d.max(res.overlap[l]);
        let (ri, rj) = (k.spheres[i].r, k.spheres[j].r);
        let a = &mut out.acc[i - out.acc_base];
        a.f += f;
        a.t -= ri * c;
        if k.bodies[j].im != 0.0 {
            let a = &mut out.acc[j - out.acc_base];
            a.f -= f;
            a.t -= rj * c;
        }
    }
    s.contacts += queued.len();
}
