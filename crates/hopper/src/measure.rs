//! What a run measures (section 2.3): the mass flow rate through the orifice plane, and the
//! velocity field binned in (r, θ) about the apex (eqs 2.5–2.9) and on a Cartesian grid
//! (figures 6–8), in the layers one diameter thick at the glass walls and in the bulk.

use profile::{Bin, Profile, ProfileError};
use serde::{Deserialize, Serialize};

use crate::geometry::Geometry;

/// Mass crossing the orifice plane, accumulated in time bins.
pub struct MassFlowMeter {
    bin_s: f64,
    /// Mass (kg) per bin, downward crossings positive.
    pub mass_kg: Vec<f64>,
}

impl MassFlowMeter {
    pub fn new(bin_s: f64) -> Self {
        Self {
            bin_s,
            mass_kg: Vec::new(),
        }
    }

    pub fn add(&mut self, t: f64, m: f64) {
        let k = (t / self.bin_s).floor().max(0.0) as usize;
        if self.mass_kg.len() <= k {
            self.mass_kg.resize(k + 1, 0.0);
        }
        self.mass_kg[k] += m;
    }

    /// ṁ(t) in g/s at the centres of the bins that end by `t_end`. The run's clock is a sum
    /// of time steps, so `t_end` may fall a rounding error short of a bin's end: a bin counts
    /// as whole when it ends within 10⁻⁶ of a bin of `t_end`.
    pub fn series(&self, t_end: f64) -> Vec<(f64, f64)> {
        let n = (t_end / self.bin_s + 1e-6).floor() as usize;
        (0..n)
            .map(|k| {
                let m = self.mass_kg.get(k).copied().unwrap_or(0.0);
                ((k as f64 + 0.5) * self.bin_s, m * 1e3 / self.bin_s)
            })
            .collect()
    }
}

/// The steady value of a series over a window and how steady it is.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SteadyStats {
    pub mean: f64,
    /// Standard error of the mean by batch means (10 batches), which accounts for the
    /// correlation between neighbouring bins.
    pub se: f64,
    /// Least-squares slope × window length / mean.
    pub trend_rel: f64,
    /// |first-half mean − second-half mean| over their combined standard error.
    pub halves_z: f64,
    pub steady: bool,
    /// Strongest oscillation in the window (detrended periodogram).
    pub peak_hz: f64,
    pub peak_amplitude_rel: f64,
    pub peak_power_fraction: f64,
    pub oscillating: bool,
}

pub fn steady_stats(values: &[f64], bin_s: f64) -> SteadyStats {
    let n = values.len();
    let nf = n as f64;
    let mean = values.iter().sum::<f64>() / nf.max(1.0);
    let nb = 10.min(n.max(1));
    let per = n / nb.max(1);
    let batch: Vec<f64> = (0..nb)
        .filter(|_| per > 0)
        .map(|b| values[b * per..(b + 1) * per].iter().sum::<f64>() / per as f64)
        .collect();
    let bm = batch.iter().sum::<f64>() / batch.len().max(1) as f64;
    let se = if batch.len() > 1 {
        (batch.iter().map(|v| (v - bm).powi(2)).sum::<f64>()
            / ((batch.len() - 1) * batch.len()) as f64)
            .sqrt()
    } else {
        f64::NAN
    };
    // Linear trend.
    let tm = (nf - 1.0) / 2.0;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (k, v) in values.iter().enumerate() {
        let dx = k as f64 - tm;
        sxy += dx * (v - mean);
        sxx += dx * dx;
    }
    let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    let trend_rel = if mean != 0.0 { slope * nf / mean } else { 0.0 };
    let half = batch.len() / 2;
    let halves_z = if half >= 2 {
        let (a, b) = batch.split_at(half);
        let ma = a.iter().sum::<f64>() / a.len() as f64;
        let mb = b.iter().sum::<f64>() / b.len() as f64;
        let var = |s: &[f64], m: f64| {
            s.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (s.len() - 1) as f64
        };
        let se2 = var(a, ma) / a.len() as f64 + var(b, mb) / b.len() as f64;
        if se2 > 0.0 {
            (ma - mb).abs() / se2.sqrt()
        } else {
            0.0
        }
    } else {
        0.0
    };
    // Periodogram of the detrended series.
    let resid: Vec<f64> = values
        .iter()
        .enumerate()
        .map(|(k, v)| v - mean - slope * (k as f64 - tm))
        .collect();
    let total: f64 = resid.iter().map(|v| v * v).sum();
    let (mut peak_k, mut peak_p, mut sum_p) = (0usize, 0.0f64, 0.0f64);
    let mut power = vec![0.0; n / 2 + 1];
    for (k, pk) in power.iter_mut().enumerate().skip(1) {
        let (mut re, mut im) = (0.0, 0.0);
        for (t, v) in resid.iter().enumerate() {
            let a = 2.0 * std::f64::consts::PI * (k * t) as f64 / nf;
            re += v * a.cos();
            im -= v * a.sin();
        }
        *pk = re * re + im * im;
        sum_p += *pk;
    }
    for k in 2..power.len() {
        if power[k] > peak_p {
            peak_p = power[k];
            peak_k = k;
        }
    }
    // Power within ±1 bin of the peak, as a share of all non-zero frequencies.
    let band: f64 = (peak_k.saturating_sub(1)..=(peak_k + 1).min(power.len().saturating_sub(1)))
        .map(|k| power[k])
        .sum();
    let peak_power_fraction = if sum_p > 0.0 { band / sum_p } else { 0.0 };
    let peak_amplitude_rel = if mean != 0.0 && n > 0 {
        2.0 * band.sqrt() / nf / mean.abs()
    } else {
        0.0
    };
    let _ = total;
    let steady = trend_rel.abs() < 0.1 && halves_z < 4.0;
    let oscillating = peak_power_fraction > 0.35 && peak_amplitude_rel > 0.1;
    SteadyStats {
        mean,
        se,
        trend_rel,
        halves_z,
        steady,
        peak_hz: peak_k as f64 / (nf * bin_s),
        peak_amplitude_rel,
        peak_power_fraction,
        oscillating,
    }
}

/// Which layer of the bed a sample belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layer {
    /// Centres within one mean diameter of a glass wall: what the camera sees.
    Wall = 0,
    Bulk = 1,
}

#[derive(Clone, Copy, Default)]
struct Acc {
    n: f64,
    sr: f64,
    sr2: f64,
    st: f64,
    st2: f64,
    area: f64,
}

/// Velocity samples binned in (r, θ), with batches in time for standard errors.
pub struct PolarSampler {
    pub dr: f64,
    pub r_offset: f64,
    pub dtheta: f64,
    nr: usize,
    nt: usize,
    nbatch: usize,
    acc: Vec<Acc>,
    frames: Vec<u64>,
}

/// One (r, θ) bin of a run's profile, in the paper's units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProfileBin {
    pub r_cm: f64,
    pub theta_deg: f64,
    /// Mean radial speed towards the apex (eq 2.7).
    pub vr_cm_s: f64,
    pub vr_se_cm_s: f64,
    /// |mean tangential velocity| (eq 2.7); positive sign convention: towards the centreline.
    pub vtheta_cm_s: f64,
    pub vtheta_se_cm_s: f64,
    /// Signed mean tangential velocity, positive away from the centreline.
    pub vtheta_signed_cm_s: f64,
    /// r.m.s. fluctuations (eq 2.9).
    pub ur_cm_s: f64,
    pub utheta_cm_s: f64,
    /// Area fraction per glass wall of the beads touching it (eq 2.8); in the bulk, of the
    /// beads' projections per bead layer.
    pub phi: f64,
    pub samples: u64,
}

impl PolarSampler {
    /// Bins of `dr` (m) whose edges sit at `r_offset + k dr` and of `dtheta` (rad) from 0 to θw.
    pub fn new(
        g: &Geometry,
        r_max: f64,
        dr: f64,
        r_offset: f64,
        dtheta: f64,
        nbatch: usize,
    ) -> Self {
        let nr = ((r_max - r_offset) / dr).ceil().max(1.0) as usize;
        let nt = (g.theta_w / dtheta).round().max(1.0) as usize;
        Self {
            dr,
            r_offset,
            dtheta,
            nr,
            nt,
            nbatch,
            acc: vec![Acc::default(); 2 * nbatch * nr * nt],
            frames: vec![0; nbatch],
        }
    }

    fn idx(&self, layer: Layer, batch: usize, ir: usize, it: usize) -> usize {
        ((layer as usize * self.nbatch + batch) * self.nr + ir) * self.nt + it
    }

    pub fn begin_frame(&mut self, batch: usize) {
        self.frames[batch.min(self.nbatch - 1)] += 1;
    }

    /// Adds one particle at polar position (r, θ ≥ 0) with velocity components (c_r outward,
    /// c_θ away from the centreline). `area` is the disc area it adds to the area fraction:
    /// its projection π d²/4 if it touches the glass (what the camera counts, eq 2.8), else 0.
    #[allow(clippy::too_many_arguments)]
    pub fn add(
        &mut self,
        layer: Layer,
        batch: usize,
        r: f64,
        theta: f64,
        c_r: f64,
        c_t: f64,
        area: f64,
    ) {
        let fr = (r - self.r_offset) / self.dr;
        let ft = theta / self.dtheta;
        if fr < 0.0 || ft < 0.0 {
            return;
        }
        let (ir, it) = (fr as usize, ft as usize);
        if ir >= self.nr || it >= self.nt {
            return;
        }
        let k = self.idx(layer, batch.min(self.nbatch - 1), ir, it);
        let a = &mut self.acc[k];
        a.n += 1.0;
        a.sr += c_r;
        a.sr2 += c_r * c_r;
        a.st += c_t;
        a.st2 += c_t * c_t;
        a.area += area;
    }

    /// The binned profile of one layer; bins with fewer than `min_samples` are left out, and
    /// so are radii left with fewer than 3 angles (the orifice and the free surface cut
    /// through them; eq 4.1 cannot be fitted there).
    /// `walls` is how many glass walls the layer spans (area fraction per wall).
    pub fn profile(&self, layer: Layer, min_samples: u64, walls: f64) -> Vec<ProfileBin> {
        let frames: u64 = self.frames.iter().sum();
        let mut out = Vec::new();
        for ir in 0..self.nr {
            for it in 0..self.nt {
                let mut tot = Acc::default();
                let mut batch_means = Vec::with_capacity(self.nbatch);
                for b in 0..self.nbatch {
                    let a = self.acc[self.idx(layer, b, ir, it)];
                    tot.n += a.n;
                    tot.sr += a.sr;
                    tot.sr2 += a.sr2;
                    tot.st += a.st;
                    tot.st2 += a.st2;
                    tot.area += a.area;
                    if a.n > 0.0 {
                        batch_means.push((a.n, a.sr / a.n, a.st / a.n));
                    }
                }
                if tot.n < min_samples as f64 || tot.n == 0.0 {
                    continue;
                }
                let mr = tot.sr / tot.n;
                let mt = tot.st / tot.n;
                // Batch-means standard error, weighted by batch counts.
                let nb = batch_means.len() as f64;
                let (se_r, se_t) = if nb >= 3.0 {
                    let mut vr = 0.0;
                    let mut vt = 0.0;
                    for (n, r, t) in &batch_means {
                        let w = n / tot.n;
                        vr += w * w * (r - mr).powi(2);
                        vt += w * w * (t - mt).powi(2);
                    }
                    ((vr * nb / (nb - 1.0)).sqrt(), (vt * nb / (nb - 1.0)).sqrt())
                } else {
                    (f64::NAN, f64::NAN)
                };
                let r_c = self.r_offset + (ir as f64 + 0.5) * self.dr;
                // θ is folded about the centreline (|x|), so each bin gathers two mirror cells.
                let bin_area = 2.0 * r_c * self.dtheta * self.dr;
                let phi = if frames > 0 {
                    tot.area / (frames as f64 * bin_area * walls)
                } else {
                    0.0
                };
                out.push(ProfileBin {
                    r_cm: round6(r_c * 100.0),
                    theta_deg: round6(((it as f64 + 0.5) * self.dtheta).to_degrees()),
                    vr_cm_s: -mr * 100.0,
                    vr_se_cm_s: se_r * 100.0,
                    vtheta_cm_s: mt.abs() * 100.0,
                    vtheta_se_cm_s: se_t * 100.0,
                    vtheta_signed_cm_s: mt * 100.0,
                    ur_cm_s: (tot.sr2 / tot.n - mr * mr).max(0.0).sqrt() * 100.0,
                    utheta_cm_s: (tot.st2 / tot.n - mt * mt).max(0.0).sqrt() * 100.0,
                    phi,
                    samples: tot.n as u64,
                });
            }
        }
        let mut kept = Vec::with_capacity(out.len());
        let mut k = 0;
        while k < out.len() {
            let r = out[k].r_cm;
            let end = out[k..]
                .iter()
                .position(|b| b.r_cm != r)
                .map_or(out.len(), |e| k + e);
            if end - k >= 3 {
                kept.extend_from_slice(&out[k..end]);
            }
            k = end;
        }
        kept
    }
}

/// The field's precision over `r_cm` (the preset's resolved range): the RMS over the bins
/// there of SE(v_r) relative to the centreline speed at the bin's radius (the largest |v_r|
/// over θ at that r), so that the slow bins by the sidewalls weigh by what they add to a
/// profile's misfit, not by their own small speed. None: no bin there has a finite SE.
pub fn field_rel_se(bins: &[ProfileBin], r_cm: (f64, f64)) -> Option<f64> {
    let inside = |b: &&ProfileBin| b.r_cm >= r_cm.0 && b.r_cm <= r_cm.1;
    let mut v0: Vec<(f64, f64)> = Vec::new();
    for b in bins.iter().filter(inside) {
        match v0.iter_mut().find(|(r, _)| *r == b.r_cm) {
            Some((_, v)) => *v = v.max(b.vr_cm_s.abs()),
            None => v0.push((b.r_cm, b.vr_cm_s.abs())),
        }
    }
    let (mut sum, mut n) = (0.0, 0usize);
    for b in bins.iter().filter(inside) {
        let centre = v0.iter().find(|(r, _)| *r == b.r_cm).map_or(0.0, |p| p.1);
        if b.vr_se_cm_s.is_finite() && centre > 0.0 {
            sum += (b.vr_se_cm_s / centre).powi(2);
            n += 1;
        }
    }
    (n > 0).then(|| (sum / n as f64).sqrt())
}

fn round6(v: f64) -> f64 {
    (v * 1e6).round() / 1e6
}

/// A standard error as the profile CSV writes it: four decimals, or an empty cell where it is
/// not finite (a bin seen in fewer than three batches).
fn se_text(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.4}")
    } else {
        String::new()
    }
}

/// The number that reading back a value written with four decimals gives. Rust's `{:.4}`
/// rounds the exact binary value to four decimals and the reader takes the nearest `f64` to
/// that decimal; `(v * 1e4).round() / 1e4` rounds `v * 1e4` once more on the way and can land
/// on the other side of a half-way case, so the value is made the way the writer makes it.
fn as_written(v: f64) -> f64 {
    format!("{v:.4}")
        .parse()
        .expect("a number written with `{:.4}` reads back")
}

/// The wall-layer profile as the fit and the comparison read it, without the CSV: the columns
/// of the measured format (r, θ, v_r, v_θ and their standard errors) and the sample counts,
/// each value exactly as reading [`profile_csv`] back gives it (r and θ are written in the
/// shortest form that reads back as it is, speeds to four decimals, a standard error left out
/// where it is not finite). So a fit of this profile is bit for bit the fit of the stored CSV
/// (`calib::model_profile`), which the figures redo; the errors are those of the reader, with
/// the same line numbers (bin k on line k + 2, below the header).
pub fn model_profile(bins: &[ProfileBin], theta_w_deg: f64) -> Result<Profile, ProfileError> {
    let stored_se = |v: f64| v.is_finite().then(|| as_written(v));
    let bins = bins
        .iter()
        .map(|b| Bin {
            r_cm: b.r_cm,
            theta_deg: b.theta_deg,
            vr_cm_s: as_written(b.vr_cm_s),
            vr_se_cm_s: stored_se(b.vr_se_cm_s),
            vtheta_cm_s: Some(as_written(b.vtheta_cm_s)),
            vtheta_se_cm_s: stored_se(b.vtheta_se_cm_s),
            phi: None,
            count: Some(b.samples),
            dr_cm: None,
            dtheta_deg: None,
        })
        .collect();
    Profile::new(bins, theta_w_deg)
}

/// The profile in the reference CSV format (columns of `shared/reference/README.md`, plus
/// extra columns the reader ignores).
pub fn profile_csv(bins: &[ProfileBin]) -> String {
    let mut s = String::from(
        "r_cm,theta_deg,vr_cm_s,vr_se_cm_s,vtheta_cm_s,vtheta_se_cm_s,ur_cm_s,utheta_cm_s,phi,samples\n",
    );
    for b in bins {
        s.push_str(&format!(
            "{},{},{:.4},{},{:.4},{},{:.4},{:.4},{:.4},{}\n",
            b.r_cm,
            b.theta_deg,
            b.vr_cm_s,
            se_text(b.vr_se_cm_s),
            b.vtheta_cm_s,
            se_text(b.vtheta_se_cm_s),
            b.ur_cm_s,
            b.utheta_cm_s,
            b.phi,
            b.samples
        ));
    }
    s
}

/// Cartesian maps of v_x, v_y and area fraction in the wall layer (figures 6–8).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CartesianMaps {
    pub dx_cm: f64,
    pub x0_cm: f64,
    pub y0_cm: f64,
    pub nx: usize,
    pub ny: usize,
    /// Row-major (y outer), null where no particle was seen.
    pub vx_cm_s: Vec<Option<f64>>,
    pub vy_cm_s: Vec<Option<f64>>,
    pub phi: Vec<f64>,
}

pub struct CartesianSampler {
    dx: f64,
    x0: f64,
    nx: usize,
    ny: usize,
    n: Vec<f64>,
    sx: Vec<f64>,
    sy: Vec<f64>,
    area: Vec<f64>,
    frames: u64,
}

impl CartesianSampler {
    pub fn new(g: &Geometry, dx: f64) -> Self {
        let hw = g.half_width(g.height);
        let nx = ((2.0 * hw) / dx).ceil() as usize;
        let ny = (g.height / dx).ceil() as usize;
        Self {
            dx,
            x0: -0.5 * nx as f64 * dx,
            nx,
            ny,
            n: vec![0.0; nx * ny],
            sx: vec![0.0; nx * ny],
            sy: vec![0.0; nx * ny],
            area: vec![0.0; nx * ny],
            frames: 0,
        }
    }

    pub fn begin_frame(&mut self) {
        self.frames += 1;
    }

    /// A particle at (x, y); `area` as for [`PolarSampler::add`].
    pub fn add(&mut self, x: f64, y: f64, vx: f64, vy: f64, area: f64) {
        let fx = (x - self.x0) / self.dx;
        let fy = y / self.dx;
        if fx < 0.0 || fy < 0.0 {
            return;
        }
        let (ix, iy) = (fx as usize, fy as usize);
        if ix >= self.nx || iy >= self.ny {
            return;
        }
        let k = iy * self.nx + ix;
        self.n[k] += 1.0;
        self.sx[k] += vx;
        self.sy[k] += vy;
        self.area[k] += area;
    }

    pub fn maps(&self, walls: f64) -> CartesianMaps {
        let f = |s: &[f64]| -> Vec<Option<f64>> {
            s.iter()
                .zip(&self.n)
                .map(|(v, n)| (*n > 0.0).then(|| (v / n * 1e4).round() / 1e2))
                .collect()
        };
        let frames = self.frames.max(1) as f64;
        CartesianMaps {
            dx_cm: self.dx * 100.0,
            x0_cm: self.x0 * 100.0,
            y0_cm: 0.0,
            nx: self.nx,
            ny: self.ny,
            vx_cm_s: f(&self.sx),
            vy_cm_s: f(&self.sy),
            phi: self
                .area
                .iter()
                .map(|a| (a / (frames * self.dx * self.dx * walls) * 1e4).round() / 1e4)
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The run's clock is a sum of time steps and falls a rounding error short of a whole
    /// number of bins: the last bin still counts (the smoke case stored 59 of its 60).
    #[test]
    fn the_last_mass_flow_bin_is_kept() {
        let (dt, bin) = (1e-5, 0.01);
        let mut t = 0.0;
        for _ in 0..90_000 {
            t += dt;
        }
        assert!(t < 0.9, "the clock falls short: {t}");
        let mut m = MassFlowMeter::new(bin);
        for k in 0..90 {
            m.add((k as f64 + 0.5) * bin, 1e-3);
        }
        let s = m.series(t);
        assert_eq!(s.len(), 90);
        assert!(
            s.iter().all(|&(_, g_s)| (g_s - 100.0).abs() < 1e-9),
            "{s:?}"
        );
        // A bin that is only partly run is left out.
        assert_eq!(m.series(0.895).len(), 89);
    }
}
