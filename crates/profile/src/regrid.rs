//! A model field evaluated on the bins of a measured one, whatever their centres and sizes.
//!
//! Measured fields come on the grid the camera and the PIV software used; a DEM run bins its
//! samples on its own polar grid (dr = 0.2 cm, dθ = 2° by default). Every comparison — `hopper
//! compare`, the ranking's objectives, the figures' residual maps, the diagnosis residual —
//! asks the model for its value on each *measured* bin, so a case that has been run once
//! serves any measured grid. Per bin, in this order:
//!
//! 1. **same**: the model has a bin with the same centre and extent; its value as it is.
//! 2. **rebinned**: the measured bin's edges fall on model bin edges (a grid twice as coarse,
//!    a wider radial band, …). The model bins it covers hold the samples that fall inside
//!    it, so merging them — weighted by their sample counts, or by their area r dr dθ where
//!    counts are absent — is the mean of the same samples re-binned at the measured edges.
//!    Standard error √Σ (w_i/W)² se_i² (bins taken as independent).
//! 3. **interpolated**: otherwise. The bilinear interpolant of the model's bin values is
//!    averaged over the measured bin (midpoint quadrature, at least two points per axis and
//!    two per model bin width, weighted by r as the area is). Its statistical error is
//!    √Σ w_k² se_k² over the model bins k it draws on; its own error is estimated per axis
//!    from the model's second difference Δ²v there, as (½ |t(1 − t)| + 1/24) |Δ²v| — the
//!    linear-interpolation error at fraction t of a cell, plus the smoothing of a bin average
//!    (h² v''/24) — averaged over the bin, and added in quadrature to σ. Half a cell beyond
//!    the outermost model bins the interpolant extrapolates linearly (the same estimate
//!    grows there); at the centreline the field's symmetry supplies the mirror bins
//!    (v_r even, v_θ odd in θ).
//!
//! A measured bin that none of these reaches (outside the model's field: below the orifice,
//! above the free surface, in a hole left by too few samples) is left out and counted.
//!
//! Bin extents are the stated `dr_cm`/`dtheta_deg` where the source gives them; otherwise
//! [`extents`] infers them from the spacing of the centres.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use crate::field::bin_key;
use crate::{Bin, Profile};

/// A bin's footprint in (r, θ).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Extent {
    /// Inner radius, cm.
    pub r_lo_cm: f64,
    /// Outer radius, cm.
    pub r_hi_cm: f64,
    /// Smallest angle, degrees (≥ 0).
    pub theta_lo_deg: f64,
    /// Largest angle, degrees (≤ θw).
    pub theta_hi_deg: f64,
}

impl Extent {
    fn dr(&self) -> f64 {
        self.r_hi_cm - self.r_lo_cm
    }
    fn dtheta(&self) -> f64 {
        self.theta_hi_deg - self.theta_lo_deg
    }
}

/// How the model's value on a measured bin was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// A model bin with the same centre and extent.
    Same,
    /// Model bins merged at the measured bin's edges.
    Rebinned,
    /// The model's interpolant averaged over the measured bin, its error added to σ.
    Interpolated,
}

/// The model on one measured bin.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluated {
    /// The model's values at the measured bin's centre and extent; `vr_se_cm_s` includes the
    /// interpolation error.
    pub bin: Bin,
    /// How it was obtained.
    pub method: Method,
    /// The estimated interpolation error of v_r, cm/s (0 unless interpolated).
    pub interp_err_cm_s: f64,
}

/// How the measured bins were served.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Served {
    /// Bins with a model bin of the same centre and extent.
    pub same: usize,
    /// Bins made of whole model bins.
    pub rebinned: usize,
    /// Bins interpolated.
    pub interpolated: usize,
    /// Bins outside the model's field.
    pub outside_model: usize,
}

impl Served {
    /// Counts the outcome of [`onto`].
    pub fn of(evaluated: &[Option<Evaluated>]) -> Self {
        let mut s = Served::default();
        for e in evaluated {
            match e.as_ref().map(|e| e.method) {
                Some(Method::Same) => s.same += 1,
                Some(Method::Rebinned) => s.rebinned += 1,
                Some(Method::Interpolated) => s.interpolated += 1,
                None => s.outside_model += 1,
            }
        }
        s
    }
}

/// The distinct values of `v`, sorted, merged within `tol`.
fn distinct(mut v: Vec<f64>, tol: f64) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v.dedup_by(|a, b| (*a - *b).abs() <= tol);
    v
}

/// The smallest gap between consecutive distinct values, if any.
fn min_gap(v: &[f64]) -> Option<f64> {
    v.windows(2)
        .map(|w| w[1] - w[0])
        .filter(|g| *g > 1e-9)
        .reduce(f64::min)
}

/// The extent of every bin of `p`, in the order of [`Profile::bins`]: the stated widths where
/// a bin has them; otherwise the radial width is the smaller gap from the bin's radius to its
/// neighbouring radii (so a missing radius does not widen its neighbours) and the angular
/// width the smallest gap between angles anywhere in the field. Angles are clipped to
/// [0, θw].
pub fn extents(p: &Profile) -> Vec<Extent> {
    let radii = distinct(p.bins().iter().map(|b| b.r_cm).collect(), 1e-6);
    let mut gaps = Vec::new();
    for g in p.radii() {
        let th: Vec<f64> = g.bins.iter().map(|b| b.theta_deg).collect();
        gaps.extend(th.windows(2).map(|w| w[1] - w[0]).filter(|d| *d > 1e-9));
    }
    let dtheta_all = gaps.into_iter().reduce(f64::min).unwrap_or_else(|| {
        let lo = p
            .bins()
            .iter()
            .map(|b| b.theta_deg)
            .fold(f64::INFINITY, f64::min);
        if lo > 1e-9 {
            2.0 * lo
        } else {
            p.theta_w_deg
        }
    });
    let dr_single = min_gap(&radii);
    let local_dr = |r: f64| -> f64 {
        let k = radii.partition_point(|x| *x < r - 1e-6);
        let prev = (k > 0).then(|| r - radii[k - 1]);
        let next = radii.get(k + 1).map(|x| x - r);
        match (prev, next) {
            (Some(a), Some(b)) => a.min(b),
            (Some(a), None) | (None, Some(a)) => a,
            (None, None) => dr_single.unwrap_or((dtheta_all.to_radians() * r).max(1e-6)),
        }
    };
    p.bins()
        .iter()
        .map(|b| {
            let dr = b.dr_cm.unwrap_or_else(|| local_dr(b.r_cm));
            let dt = b.dtheta_deg.unwrap_or(dtheta_all);
            Extent {
                r_lo_cm: b.r_cm - 0.5 * dr,
                r_hi_cm: b.r_cm + 0.5 * dr,
                theta_lo_deg: (b.theta_deg - 0.5 * dt).max(0.0),
                theta_hi_deg: (b.theta_deg + 0.5 * dt).min(p.theta_w_deg),
            }
        })
        .collect()
}

/// The model's bins on their regular polar lattice: r = r0 + i dr, θ = θ0 + j dθ.
struct Lattice<'a> {
    r0: f64,
    dr: f64,
    t0: f64,
    dt: f64,
    theta_w: f64,
    /// θ0 = dθ/2: the bin at index −1 − j mirrors bin j about the centreline.
    mirror: bool,
    nodes: HashMap<(i64, i64), &'a Bin>,
}

/// Which quantity a lookup reads, and how it reflects about the centreline.
#[derive(Clone, Copy)]
enum Q {
    Vr,
    Vtheta,
    Phi,
}

impl Q {
    fn value(self, b: &Bin) -> Option<f64> {
        match self {
            Q::Vr => Some(b.vr_cm_s),
            Q::Vtheta => b.vtheta_cm_s,
            Q::Phi => b.phi,
        }
    }
    fn se(self, b: &Bin) -> Option<f64> {
        match self {
            Q::Vr => b.vr_se_cm_s,
            Q::Vtheta => b.vtheta_se_cm_s,
            Q::Phi => Some(0.0),
        }
    }
    /// v_θ is odd in θ (it points away from the centreline on both sides).
    fn mirror_sign(self) -> f64 {
        match self {
            Q::Vtheta => -1.0,
            Q::Vr | Q::Phi => 1.0,
        }
    }
}

impl<'a> Lattice<'a> {
    fn of(model: &'a Profile) -> Option<Self> {
        let bins = model.bins();
        let radii = distinct(bins.iter().map(|b| b.r_cm).collect(), 1e-6);
        let angles = distinct(bins.iter().map(|b| b.theta_deg).collect(), 1e-6);
        let (dr, dt) = (min_gap(&radii)?, min_gap(&angles)?);
        let (r0, t0) = (radii[0], angles[0]);
        let mut nodes = HashMap::with_capacity(bins.len());
        for b in bins {
            let (u, w) = ((b.r_cm - r0) / dr, (b.theta_deg - t0) / dt);
            if (u - u.round()).abs() > 1e-3 || (w - w.round()).abs() > 1e-3 {
                return None;
            }
            nodes.insert((u.round() as i64, w.round() as i64), b);
        }
        Some(Lattice {
            r0,
            dr,
            t0,
            dt,
            theta_w: model.theta_w_deg,
            mirror: (t0 - 0.5 * dt).abs() < 1e-3 * dt,
            nodes,
        })
    }

    /// The bin at (i, j), through the centreline mirror where j < 0; the flag says mirrored.
    fn node(&self, i: i64, j: i64) -> Option<(&'a Bin, bool)> {
        if j < 0 {
            if !self.mirror {
                return None;
            }
            return self.nodes.get(&(i, -1 - j)).map(|b| (*b, true));
        }
        self.nodes.get(&(i, j)).map(|b| (*b, false))
    }

    fn value(&self, q: Q, i: i64, j: i64) -> Option<f64> {
        let (b, m) = self.node(i, j)?;
        q.value(b).map(|v| if m { q.mirror_sign() * v } else { v })
    }

    /// The model cell's extent.
    fn cell(&self, i: i64, j: i64) -> Extent {
        let (r, t) = (self.r0 + i as f64 * self.dr, self.t0 + j as f64 * self.dt);
        Extent {
            r_lo_cm: r - 0.5 * self.dr,
            r_hi_cm: r + 0.5 * self.dr,
            theta_lo_deg: (t - 0.5 * self.dt).max(0.0),
            theta_hi_deg: (t + 0.5 * self.dt).min(self.theta_w),
        }
    }

    /// Index of the lattice edge at `x` (edges at x0 − h/2 + k h), if `x` is one.
    fn edge(x: f64, x0: f64, h: f64) -> Option<i64> {
        let k = (x - (x0 - 0.5 * h)) / h;
        ((k - k.round()).abs() < 1e-4).then(|| k.round() as i64)
    }

    /// Whole model cells covering `e` exactly, if its edges are cell edges and every cell
    /// is there.
    fn cover(&self, e: &Extent) -> Option<Vec<(i64, i64)>> {
        let i_lo = Self::edge(e.r_lo_cm, self.r0, self.dr)?;
        let i_hi = Self::edge(e.r_hi_cm, self.r0, self.dr)?;
        let j_lo = if e.theta_lo_deg <= 1e-9 && self.mirror {
            0
        } else {
            Self::edge(e.theta_lo_deg, self.t0, self.dt)?
        };
        let j_hi = match Self::edge(e.theta_hi_deg, self.t0, self.dt) {
            Some(j) => j,
            // The top edge is θw and the model's last cell is clipped there.
            None if (e.theta_hi_deg - self.theta_w).abs() < 1e-9 => {
                ((self.theta_w - (self.t0 - 0.5 * self.dt)) / self.dt).ceil() as i64
            }
            None => return None,
        };
        if i_hi <= i_lo || j_hi <= j_lo || j_lo < 0 {
            return None;
        }
        let cells: Vec<(i64, i64)> = (i_lo..i_hi)
            .flat_map(|i| (j_lo..j_hi).map(move |j| (i, j)))
            .collect();
        cells
            .iter()
            .all(|k| self.nodes.contains_key(k))
            .then_some(cells)
    }

    /// Merges whole cells (weighted by sample counts, else by area).
    fn merge(&self, target: &Bin, cells: &[(i64, i64)]) -> Bin {
        let bins: Vec<&Bin> = cells.iter().map(|k| self.nodes[k]).collect();
        if let [one] = bins[..] {
            return Bin {
                r_cm: target.r_cm,
                theta_deg: target.theta_deg,
                ..*one
            };
        }
        let counts = bins.iter().all(|b| b.count.is_some_and(|c| c > 0));
        let w: Vec<f64> = bins
            .iter()
            .map(|b| match (counts, b.count) {
                (true, Some(c)) => c as f64,
                _ => b.r_cm,
            })
            .collect();
        let total: f64 = w.iter().sum();
        let mean = |q: Q| -> Option<f64> {
            bins.iter()
                .zip(&w)
                .map(|(b, w)| q.value(b).map(|v| w * v))
                .sum::<Option<f64>>()
                .map(|s| s / total)
        };
        let se = |q: Q| -> Option<f64> {
            bins.iter()
                .zip(&w)
                .map(|(b, w)| q.se(b).map(|s| (w / total * s).powi(2)))
                .sum::<Option<f64>>()
                .map(f64::sqrt)
        };
        Bin {
            vr_cm_s: mean(Q::Vr).unwrap_or(f64::NAN),
            vr_se_cm_s: se(Q::Vr),
            vtheta_cm_s: mean(Q::Vtheta),
            vtheta_se_cm_s: mean(Q::Vtheta).and(se(Q::Vtheta)),
            phi: mean(Q::Phi),
            count: counts.then(|| bins.iter().filter_map(|b| b.count).sum()),
            ..*target
        }
    }

    /// (i0, t) with nodes i0 and i0 + 1 present and u = i0 + t, t ∈ [−½, 3/2]; interior
    /// brackets first.
    fn brackets(u: f64) -> [(i64, f64); 3] {
        let f = u.floor() as i64;
        [
            (f, u - f as f64),
            (f - 1, u - (f - 1) as f64),
            (f + 1, u - (f + 1) as f64),
        ]
    }

    /// The signed mean second difference along one axis over the stencils centred on the
    /// bracket's nodes, for quantity `q`; 0 where no stencil fits.
    fn second_difference(&self, q: Q, i0: i64, j0: i64, along_r: bool) -> f64 {
        let (mut sum, mut n) = (0.0, 0);
        for (a, b) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            let (i, j) = (i0 + a, j0 + b);
            let at = |k: i64| {
                if along_r {
                    self.value(q, i + k, j)
                } else {
                    self.value(q, i, j + k)
                }
            };
            if let (Some(m), Some(c), Some(p)) = (at(-1), at(0), at(1)) {
                sum += m - 2.0 * c + p;
                n += 1;
            }
        }
        if n > 0 {
            sum / n as f64
        } else {
            0.0
        }
    }

    /// The interpolant of `q` averaged over `e`: (value, statistical se, interpolation
    /// error); `None` where the model's field does not reach.
    fn interpolate(&self, q: Q, e: &Extent) -> Option<(f64, Option<f64>, f64)> {
        let nr = ((2.0 * e.dr() / self.dr).ceil() as usize).max(2);
        let nt = ((2.0 * e.dtheta() / self.dt).ceil() as usize).max(2);
        // Real node → (weight, signed weight) as the point weights add up.
        let mut weights: HashMap<(i64, i64), (f64, f64)> = HashMap::new();
        let (mut value, mut err, mut wsum) = (0.0, 0.0, 0.0);
        for a in 0..nr {
            let r = e.r_lo_cm + (a as f64 + 0.5) * e.dr() / nr as f64;
            for b in 0..nt {
                let th = e.theta_lo_deg + (b as f64 + 0.5) * e.dtheta() / nt as f64;
                let (u, w) = ((r - self.r0) / self.dr, (th - self.t0) / self.dt);
                let found = Self::brackets(u).into_iter().find_map(|(i0, t)| {
                    if !(-0.5 - 1e-9..=1.5 + 1e-9).contains(&t) {
                        return None;
                    }
                    Self::brackets(w).into_iter().find_map(|(j0, s)| {
                        if !(-0.5 - 1e-9..=1.5 + 1e-9).contains(&s) {
                            return None;
                        }
                        let corners = [
                            (i0, j0, (1.0 - t) * (1.0 - s)),
                            (i0 + 1, j0, t * (1.0 - s)),
                            (i0, j0 + 1, (1.0 - t) * s),
                            (i0 + 1, j0 + 1, t * s),
                        ];
                        corners
                            .iter()
                            .all(|(i, j, _)| self.value(q, *i, *j).is_some())
                            .then_some((i0, t, j0, s, corners))
                    })
                });
                let (i0, t, j0, s, corners) = found?;
                let pw = r; // area element r dr dθ
                for (i, j, c) in corners {
                    let v = self.value(q, i, j)?;
                    value += pw * c * v;
                    let (key, sign) = if j < 0 {
                        ((i, -1 - j), q.mirror_sign())
                    } else {
                        ((i, j), 1.0)
                    };
                    let e = weights.entry(key).or_insert((0.0, 0.0));
                    e.0 += pw * c;
                    e.1 += pw * c * sign;
                }
                let d_r = self.second_difference(q, i0, j0, true);
                let d_t = self.second_difference(q, i0, j0, false);
                let point_err = (0.5 * (t * (1.0 - t)).abs() + 1.0 / 24.0) * d_r.abs()
                    + (0.5 * (s * (1.0 - s)).abs() + 1.0 / 24.0) * d_t.abs();
                err += pw * point_err;
                wsum += pw;
            }
        }
        let mut var = Some(0.0);
        for (k, (_, signed)) in &weights {
            let se = self.nodes.get(k).and_then(|b| q.se(b));
            var = var.zip(se).map(|(v, se)| v + (signed / wsum * se).powi(2));
        }
        Some((value / wsum, var.map(f64::sqrt), err / wsum))
    }

    fn evaluate(&self, target: &Bin, e: &Extent) -> Option<Evaluated> {
        if let Some(cells) = self.cover(e) {
            let same = cells.len() == 1 && {
                let c = self.cell(cells[0].0, cells[0].1);
                (c.r_lo_cm - e.r_lo_cm).abs() < 1e-6
                    && (c.r_hi_cm - e.r_hi_cm).abs() < 1e-6
                    && (c.theta_lo_deg - e.theta_lo_deg).abs() < 1e-6
                    && (c.theta_hi_deg - e.theta_hi_deg).abs() < 1e-6
            };
            return Some(Evaluated {
                bin: self.merge(target, &cells),
                method: if same { Method::Same } else { Method::Rebinned },
                interp_err_cm_s: 0.0,
            });
        }
        let (vr, vr_se, vr_err) = self.interpolate(Q::Vr, e)?;
        let vt = self.interpolate(Q::Vtheta, e);
        let phi = self.interpolate(Q::Phi, e).map(|p| p.0);
        let with_err = |se: Option<f64>, err: f64| se.map(|s| s.hypot(err));
        Some(Evaluated {
            bin: Bin {
                vr_cm_s: vr,
                vr_se_cm_s: with_err(vr_se, vr_err),
                // |v_θ|: an interpolant across the centreline mirror may dip below zero.
                vtheta_cm_s: vt.map(|v| v.0.abs()),
                vtheta_se_cm_s: vt.and_then(|v| with_err(v.1, v.2)),
                phi,
                count: None,
                ..*target
            },
            method: Method::Interpolated,
            interp_err_cm_s: vr_err,
        })
    }
}

/// The model on every bin of `target`, in the order of its bins (`None`: outside the model's
/// field). The returned bins carry the target's centres and widths. A model whose bins do not
/// lie on one regular polar lattice (not a DEM profile) is used only where the centres and
/// extents coincide.
pub fn onto(model: &Profile, target: &Profile) -> Vec<Option<Evaluated>> {
    let ext = extents(target);
    let with_widths = |b: &Bin, e: &Extent| Bin {
        dr_cm: Some(e.dr()),
        dtheta_deg: Some(e.dtheta()),
        ..*b
    };
    match Lattice::of(model) {
        Some(lat) => target
            .bins()
            .iter()
            .zip(&ext)
            .map(|(b, e)| {
                lat.evaluate(&with_widths(b, e), e).map(|mut ev| {
                    ev.bin = with_widths(&ev.bin, e);
                    ev
                })
            })
            .collect(),
        None => {
            let model_ext = extents(model);
            let have: HashMap<(i64, i64), (&Bin, &Extent)> = model
                .bins()
                .iter()
                .zip(&model_ext)
                .map(|(b, e)| (bin_key(b.r_cm, b.theta_deg), (b, e)))
                .collect();
            target
                .bins()
                .iter()
                .zip(&ext)
                .map(|(b, e)| {
                    let (m, me) = have.get(&bin_key(b.r_cm, b.theta_deg))?;
                    let same =
                        (me.dr() - e.dr()).abs() < 1e-6 && (me.dtheta() - e.dtheta()).abs() < 1e-6;
                    same.then(|| Evaluated {
                        bin: with_widths(
                            &Bin {
                                r_cm: b.r_cm,
                                theta_deg: b.theta_deg,
                                ..**m
                            },
                            e,
                        ),
                        method: Method::Same,
                        interp_err_cm_s: 0.0,
                    })
                })
                .collect()
        }
    }
}

/// The model as a profile on the target's bins (those it reaches), with the count of how
/// they were served; `None` when it reaches none.
pub fn model_on(model: &Profile, target: &Profile) -> (Option<Profile>, Served) {
    let ev = onto(model, target);
    let served = Served::of(&ev);
    let bins: Vec<Bin> = ev.into_iter().flatten().map(|e| e.bin).collect();
    if bins.is_empty() {
        return (None, served);
    }
    (Profile::new(bins, target.theta_w_deg).ok(), served)
}
