//! The job figures: ṁ over the grid (paper figure 22), the measured field against the best
//! case (figures 23, 24a), the per-radius constants (figures 9b, 9c / 24b, c) and the residual
//! map.

use std::collections::BTreeMap;

use plotters::prelude::*;
use profile::compare::{compare, CompareOptions};
use profile::{FieldFit, FitOptions, Profile};

use crate::plot::{
    chart, color, colorbar, legend, mesh, message, render, span, swatch, Chart, DrawResult, Mark,
    Scale, FONT, MEASURED, MODEL, SIZE,
};
use crate::Result;

/// One finished case on figure 22.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlowPoint {
    pub mu_g: f64,
    pub mu_p: f64,
    pub mu_w: f64,
    pub mass_flow_g_s: f64,
    pub mass_flow_se_g_s: Option<f64>,
}

/// The measured field and its two-stage fit (over all its radii, as the paper fits it).
#[derive(Clone, Debug)]
pub struct Measured {
    pub profile: Profile,
    pub fit: Option<FieldFit>,
    pub fit_error: Option<String>,
}

impl Measured {
    /// Fits `profile` with the default options of the profile crate.
    pub fn new(profile: Profile) -> Self {
        let (fit, fit_error) = match profile::fit::fit_two_stage(&profile, &FitOptions::default()) {
            Ok(f) => (Some(f), None),
            Err(e) => (None, Some(e.to_string())),
        };
        Self {
            profile,
            fit,
            fit_error,
        }
    }
}

/// A case's field (usually the best-ranked case) and its fit.
#[derive(Clone, Debug)]
pub struct Model {
    /// How the figures name it, e.g. `best case μg = 0.15, μp = 0.4, μw = 0.4`.
    pub label: String,
    pub profile: Profile,
    pub fit: Option<FieldFit>,
    pub fit_error: Option<String>,
}

/// Everything the job figures are drawn from.
#[derive(Clone, Debug)]
pub struct JobInputs {
    pub flow_points: Vec<FlowPoint>,
    pub measured_mass_flow_g_s: f64,
    /// Relative, e.g. 0.05.
    pub mass_flow_tolerance: f64,
    pub measured: Measured,
    pub model: Option<Model>,
    /// The r range the ranking compares, cm.
    pub r_range_cm: (f64, f64),
}

/// Figure 22: ṁ against μw, one line per (μg, μp), the measured ṁ and its tolerance band.
pub fn mass_flow_grid(points: &[FlowPoint], measured_g_s: f64, tolerance: f64) -> Result<String> {
    let key = |v: f64| (v * 1e6).round() as i64;
    let mut groups: BTreeMap<(i64, i64), Vec<FlowPoint>> = BTreeMap::new();
    for p in points.iter().filter(|p| p.mass_flow_g_s.is_finite()) {
        groups
            .entry((key(p.mu_g), key(p.mu_p)))
            .or_default()
            .push(*p);
    }
    for g in groups.values_mut() {
        g.sort_by(|a, b| a.mu_w.total_cmp(&b.mu_w));
    }
    let se = |p: &FlowPoint| p.mass_flow_se_g_s.filter(|s| s.is_finite()).unwrap_or(0.0);
    let xs = span(points.iter().map(|p| p.mu_w), 0.08);
    let band = (
        measured_g_s * (1.0 - tolerance),
        measured_g_s * (1.0 + tolerance),
    );
    let ys = span(
        points
            .iter()
            .filter(|p| p.mass_flow_g_s.is_finite())
            .flat_map(|p| [p.mass_flow_g_s - se(p), p.mass_flow_g_s + se(p)])
            .chain([band.0, band.1]),
        0.12,
    );
    render("mass-flow", SIZE, |root, meta| {
        let mut chart = chart(
            root,
            "ṁ against μw per (μg, μp)",
            17,
            xs.clone(),
            ys.clone(),
        )?;
        mesh(&mut chart, "μw (particle–sidewall friction)", "ṁ (g/s)")?;
        let grey = RGBColor(0x88, 0x88, 0x88);
        chart
            .draw_series([Rectangle::new(
                [(xs.start, band.0), (xs.end, band.1)],
                grey.mix(0.18).filled(),
            )])?
            .label(format!("measured ṁ ± {:.0} %", 100.0 * tolerance))
            .legend(swatch(grey));
        meta.push("tolerance band", Mark::Band, grey, 1);
        chart.draw_series(LineSeries::new(
            [(xs.start, measured_g_s), (xs.end, measured_g_s)],
            MEASURED.stroke_width(1),
        ))?;
        meta.push("measured ṁ", Mark::Line, MEASURED, 2);
        for (k, g) in groups.values().enumerate() {
            let c = color(k);
            let label = format!("μg = {:.2}, μp = {:.2}", g[0].mu_g, g[0].mu_p);
            chart
                .draw_series(LineSeries::new(
                    g.iter().map(|p| (p.mu_w, p.mass_flow_g_s)),
                    c.stroke_width(2),
                ))?
                .label(label.clone())
                .legend(swatch(c));
            chart.draw_series(g.iter().map(|p| {
                let e = se(p);
                ErrorBar::new_vertical(
                    p.mu_w,
                    p.mass_flow_g_s - e,
                    p.mass_flow_g_s,
                    p.mass_flow_g_s + e,
                    c.stroke_width(1),
                    6,
                )
            }))?;
            chart.draw_series(
                g.iter()
                    .map(|p| Circle::new((p.mu_w, p.mass_flow_g_s), 4, c.filled())),
            )?;
            meta.push(label.clone(), Mark::Line, c, g.len());
            meta.push(label, Mark::Circles, c, g.len());
        }
        if groups.is_empty() {
            meta.note = Some("no case has finished yet".into());
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)
    })
}

/// Radii (cm) at which both fields have bins, up to `n` spread over the range; the measured
/// radii where the fields share none (the model then has no lines).
fn pick_radii(measured: &Profile, model: Option<&Profile>, n: usize) -> Vec<f64> {
    let key = |r: f64| (r * 1e3).round() as i64;
    let ours: Vec<f64> = measured.radii().iter().map(|g| g.r_cm).collect();
    let shared: Vec<f64> = match model {
        Some(m) => {
            let theirs: Vec<i64> = m.radii().iter().map(|g| key(g.r_cm)).collect();
            ours.iter()
                .copied()
                .filter(|r| theirs.contains(&key(*r)))
                .collect()
        }
        None => Vec::new(),
    };
    let all = if shared.is_empty() { ours } else { shared };
    if all.len() <= n {
        return all;
    }
    (0..n)
        .map(|i| all[i * (all.len() - 1) / (n - 1).max(1)])
        .collect()
}

fn bins_at(p: &Profile, r: f64) -> Vec<&profile::Bin> {
    p.radii()
        .into_iter()
        .find(|g| (g.r_cm - r).abs() < 1e-3)
        .map(|g| g.bins)
        .unwrap_or_default()
}

/// How many radii figures 23 and 24a show.
const RADII_SHOWN: usize = 5;

/// The top of the v_r axis at `radii`: the measured v_r + se and the model's v_r.
fn vr_top(m: &Profile, model: Option<&Model>, radii: &[f64]) -> f64 {
    let values = radii.iter().flat_map(|r| {
        let mut v: Vec<f64> = bins_at(m, *r)
            .iter()
            .map(|b| b.vr_cm_s + b.vr_se_cm_s.unwrap_or(0.0))
            .collect();
        if let Some(x) = model {
            v.extend(bins_at(&x.profile, *r).iter().map(|b| b.vr_cm_s));
        }
        v
    });
    span(values.chain([0.0]), 0.06).end
}

/// The measured bins of radius `r` at x = `x_of(bin)`: filled circles with ±se bars, in the
/// legend as "r = … cm".
fn measured_points(
    chart: &mut Chart<'_, '_>,
    meta: &mut crate::FigureMeta,
    bins: &[&profile::Bin],
    x_of: impl Fn(&profile::Bin) -> f64,
    c: RGBColor,
    r: f64,
) -> DrawResult {
    chart
        .draw_series(bins.iter().map(|b| {
            let e = b.vr_se_cm_s.unwrap_or(0.0);
            ErrorBar::new_vertical(
                x_of(b),
                b.vr_cm_s - e,
                b.vr_cm_s,
                b.vr_cm_s + e,
                c.stroke_width(1),
                5,
            )
        }))?
        .label(format!("r = {r:.2} cm"))
        .legend(swatch(c));
    chart.draw_series(
        bins.iter()
            .map(|b| Circle::new((x_of(b), b.vr_cm_s), 3, c.filled())),
    )?;
    meta.push(
        format!("measured r = {r:.2} cm"),
        Mark::Circles,
        c,
        bins.len(),
    );
    Ok(())
}

/// Figure 23: measured v_r (points with error bars) and the model (lines) against θ at
/// several r.
pub fn vr_theta(measured: &Measured, model: Option<&Model>) -> Result<String> {
    let m = &measured.profile;
    let radii = pick_radii(m, model.map(|x| &x.profile), RADII_SHOWN);
    let theta_w = m.theta_w_deg;
    let top = vr_top(m, model, &radii);
    let caption = match model {
        Some(x) => format!("v_r against θ: measured (points), {} (lines)", x.label),
        None => "v_r against θ: measured".into(),
    };
    render("vr-theta", SIZE, |root, meta| {
        let mut chart = chart(root, &caption, 15, 0.0..theta_w, 0.0..top)?;
        mesh(&mut chart, "θ (degrees)", "v_r (cm/s)")?;
        for (k, r) in radii.iter().enumerate() {
            let c = color(k);
            let ours = bins_at(m, *r);
            measured_points(&mut chart, meta, &ours, |b| b.theta_deg, c, *r)?;
            if let Some(x) = model {
                let theirs = bins_at(&x.profile, *r);
                if !theirs.is_empty() {
                    chart.draw_series(LineSeries::new(
                        theirs.iter().map(|b| (b.theta_deg, b.vr_cm_s)),
                        c.stroke_width(2),
                    ))?;
                    meta.push(format!("model r = {r:.2} cm"), Mark::Line, c, theirs.len());
                }
            }
        }
        if model.is_some() && !meta.series.iter().any(|s| s.mark == Mark::Line) {
            meta.note = Some("the best case has no bins at the measured radii".into());
        }
        legend(&mut chart, SeriesLabelPosition::LowerLeft)
    })
}

/// Samples of eq 4.1 at one radius, v_r0 (1 − F x²), for x² in [0, x2_max].
fn eq41_line(vr0: f64, f: f64, x2_max: f64) -> Vec<(f64, f64)> {
    (0..=10)
        .map(|i| {
            let x2 = x2_max * i as f64 / 10.0;
            (x2, vr0 * (1.0 - f * x2))
        })
        .collect()
}

fn radius_fit(fit: Option<&FieldFit>, r: f64) -> Option<&profile::fit::RadiusFit> {
    fit?.radii.iter().find(|x| (x.r_cm - r).abs() < 1e-3)
}

/// Figure 24a: v_r against (θ/θw)² at several r, measured points with the stage-1 eq 4.1 fit
/// at each radius (solid), the model's points (triangles) and its fit (faint).
pub fn vr_x2(measured: &Measured, model: Option<&Model>) -> Result<String> {
    let m = &measured.profile;
    let tw = m.theta_w_deg;
    let radii = pick_radii(m, model.map(|x| &x.profile), RADII_SHOWN);
    let top = vr_top(m, model, &radii);
    let caption = match model {
        Some(x) => format!(
            "v_r against (θ/θw)²: measured (●), {} (▲), eq 4.1 fits",
            x.label
        ),
        None => "v_r against (θ/θw)² with the eq 4.1 fits".into(),
    };
    render("vr-x2", SIZE, |root, meta| {
        let mut chart = chart(root, &caption, 14, 0.0..1.0, 0.0..top)?;
        mesh(&mut chart, "(θ/θw)² (dimensionless)", "v_r (cm/s)")?;
        for (k, r) in radii.iter().enumerate() {
            let c = color(k);
            let ours = bins_at(m, *r);
            measured_points(&mut chart, meta, &ours, |b| b.x2(tw), c, *r)?;
            let x2_max = ours.iter().map(|b| b.x2(tw)).fold(0.0, f64::max);
            if let Some(rf) = radius_fit(measured.fit.as_ref(), *r) {
                let line = eq41_line(rf.vr0_stage1_cm_s, rf.f_stage1, x2_max);
                meta.push(
                    format!("eq 4.1 fit, measured r = {r:.2} cm"),
                    Mark::Line,
                    c,
                    line.len(),
                );
                chart.draw_series(LineSeries::new(line, c.stroke_width(2)))?;
            }
            if let Some(x) = model {
                let theirs = bins_at(&x.profile, *r);
                chart.draw_series(
                    theirs
                        .iter()
                        .map(|b| TriangleMarker::new((b.x2(tw), b.vr_cm_s), 4, c.filled())),
                )?;
                meta.push(
                    format!("model r = {r:.2} cm"),
                    Mark::Triangles,
                    c,
                    theirs.len(),
                );
                if let Some(rf) = radius_fit(x.fit.as_ref(), *r) {
                    let line = eq41_line(rf.vr0_stage1_cm_s, rf.f_stage1, x2_max);
                    chart.draw_series(LineSeries::new(line, c.mix(0.45).stroke_width(2)))?;
                }
            }
        }
        legend(&mut chart, SeriesLabelPosition::LowerLeft)
    })
}

/// One field's per-radius points (x, y, se) and its line, for figures 9b and 9c.
struct Constants {
    label: String,
    color: RGBColor,
    mark: Mark,
    points: Vec<(f64, f64, f64)>,
    line: Vec<(f64, f64)>,
}

fn both_fits<'a>(
    measured: &'a Measured,
    model: Option<&'a Model>,
) -> Vec<(String, RGBColor, Mark, &'a FieldFit)> {
    let mut out = Vec::new();
    if let Some(f) = &measured.fit {
        out.push(("measured".to_string(), MEASURED, Mark::Circles, f));
    }
    if let Some(x) = model {
        if let Some(f) = &x.fit {
            out.push((x.label.clone(), MODEL, Mark::Triangles, f));
        }
    }
    out
}

fn fits_missing(measured: &Measured, model: Option<&Model>) -> String {
    let mut why = Vec::new();
    if let Some(e) = &measured.fit_error {
        why.push(format!("measured: {e}"));
    }
    match model {
        Some(x) => {
            if let Some(e) = &x.fit_error {
                why.push(format!("{}: {e}", x.label));
            }
        }
        None => why.push("no case has finished yet".into()),
    }
    why.join("; ")
}

fn draw_constants(
    figure: &'static str,
    caption: &str,
    x_desc: &str,
    y_desc: &str,
    sets: &[Constants],
) -> Result<String> {
    let xs = span(
        sets.iter().flat_map(|s| {
            s.points
                .iter()
                .map(|p| p.0)
                .chain(s.line.iter().map(|p| p.0))
        }),
        0.05,
    );
    let ys = span(
        sets.iter().flat_map(|s| {
            s.points
                .iter()
                .flat_map(|p| [p.1 - p.2, p.1 + p.2])
                .chain(s.line.iter().map(|p| p.1))
        }),
        0.08,
    );
    render(figure, SIZE, |root, meta| {
        let mut chart = chart(root, caption, 16, xs.clone(), ys.clone())?;
        mesh(&mut chart, x_desc, y_desc)?;
        for s in sets {
            let c = s.color;
            chart
                .draw_series(LineSeries::new(s.line.iter().copied(), c.stroke_width(2)))?
                .label(s.label.clone())
                .legend(swatch(c));
            meta.push(format!("{} fit", s.label), Mark::Line, c, s.line.len());
            chart.draw_series(s.points.iter().map(|&(x, y, e)| {
                ErrorBar::new_vertical(x, y - e, y, y + e, c.stroke_width(1), 5)
            }))?;
            match s.mark {
                Mark::Triangles => {
                    chart.draw_series(
                        s.points
                            .iter()
                            .map(|&(x, y, _)| TriangleMarker::new((x, y), 4, c.filled())),
                    )?;
                }
                _ => {
                    chart.draw_series(
                        s.points
                            .iter()
                            .map(|&(x, y, _)| Circle::new((x, y), 3, c.filled())),
                    )?;
                }
            }
            meta.push(s.label.clone(), s.mark, c, s.points.len());
        }
        legend(&mut chart, SeriesLabelPosition::UpperLeft)
    })
}

/// One of figures 9b, 9c: per-radius values `point(radius) = (x, y, se)` of the measured
/// field and the model, each with its line `line(fit, x)` over its own x range.
struct ConstantsFigure<'a> {
    figure: &'static str,
    title: &'a str,
    caption: &'a str,
    x_desc: &'a str,
    y_desc: &'a str,
}

fn constants_figure(
    spec: ConstantsFigure<'_>,
    measured: &Measured,
    model: Option<&Model>,
    point: impl Fn(&profile::fit::RadiusFit) -> (f64, f64, f64),
    line: impl Fn(&FieldFit, f64) -> f64,
) -> Result<String> {
    let fits = both_fits(measured, model);
    if fits.is_empty() {
        return message(spec.figure, spec.title, &fits_missing(measured, model));
    }
    let sets: Vec<Constants> = fits
        .into_iter()
        .map(|(label, color, mark, f)| {
            let points: Vec<(f64, f64, f64)> = f
                .radii
                .iter()
                .map(|r| {
                    let (x, y, se) = point(r);
                    (x, y, if se.is_finite() { se } else { 0.0 })
                })
                .collect();
            let (lo, hi) = points
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                    (a.min(p.0), b.max(p.0))
                });
            let line = (0..=10)
                .map(|i| {
                    let x = lo + (hi - lo) * i as f64 / 10.0;
                    (x, line(f, x))
                })
                .collect();
            Constants {
                label,
                color,
                mark,
                points,
                line,
            }
        })
        .collect();
    draw_constants(spec.figure, spec.caption, spec.x_desc, spec.y_desc, &sets)
}

/// Figures 9b / 24b: the centreline speed v_r0 (stage 2) at each radius against 1/r, with the
/// eq 4.2 line v_r0 = a0 (1/r) + a1, measured and model.
pub fn vr0_inverse_r(measured: &Measured, model: Option<&Model>) -> Result<String> {
    constants_figure(
        ConstantsFigure {
            figure: "vr0-r",
            title: "v_r0 against 1/r",
            caption: "v_r0 against 1/r with eq 4.2, v_r0 = a0/r + a1",
            x_desc: "1/r (1/cm)",
            y_desc: "v_r0 (cm/s)",
        },
        measured,
        model,
        |r| (1.0 / r.r_cm, r.vr0_cm_s, r.vr0_se_cm_s),
        |f, x| f.a0 * x + f.a1,
    )
}

/// Figures 9c / 24c: F (stage 1) at each radius against r, with the eq 4.3 line
/// F = b0 + b1 r, measured and model.
pub fn f_r(measured: &Measured, model: Option<&Model>) -> Result<String> {
    constants_figure(
        ConstantsFigure {
            figure: "f-r",
            title: "F against r",
            caption: "F against r with eq 4.3, F = b0 + b1 r",
            x_desc: "r (cm)",
            y_desc: "F (dimensionless)",
        },
        measured,
        model,
        |r| (r.r_cm, r.f_stage1, r.f_stage1_se),
        |f, x| f.b0 + f.b1 * x,
    )
}

/// The smallest gap between neighbouring distinct values (the bin width), or `default` when
/// there is a single value.
fn bin_width(mut v: Vec<f64>, default: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v.dedup_by(|a, b| (*a - *b).abs() < 1e-6);
    let gap = v
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold(f64::INFINITY, f64::min);
    if gap.is_finite() {
        gap
    } else {
        default
    }
}

/// The residual map: measured − model v_r on the bins both fields have in `r_range_cm` (the
/// bins the ranking compares), over (r, θ).
pub fn residual_map(
    measured: &Measured,
    model: Option<&Model>,
    r_range_cm: (f64, f64),
) -> Result<String> {
    const TITLE: &str = "Residual v_r, measured − best case";
    let Some(x) = model else {
        return message("residual", TITLE, "no case has finished yet");
    };
    let opts = CompareOptions {
        r_min_cm: Some(r_range_cm.0),
        r_max_cm: Some(r_range_cm.1),
        skip_fits: true,
        ..Default::default()
    };
    let cmp = match compare(&measured.profile, &x.profile, &opts) {
        Ok(c) => c,
        Err(e) => {
            let why = match e {
                profile::compare::CompareError::TooFewBins { used, min, .. } => {
                    format!(
                        "only {used} measured bin(s) can be compared, at least {min} are needed,"
                    )
                }
                e => e.to_string(),
            };
            return message(
                "residual",
                TITLE,
                &format!(
                    "{why} in the compared r ∈ [{:.2}, {:.2}] cm (measured r ∈ [{:.2}, {:.2}] cm, model r ∈ [{:.2}, {:.2}] cm)",
                    r_range_cm.0,
                    r_range_cm.1,
                    measured.profile.r_range_cm().0,
                    measured.profile.r_range_cm().1,
                    x.profile.r_range_cm().0,
                    x.profile.r_range_cm().1,
                ),
            );
        }
    };
    let cells: Vec<(f64, f64, f64)> = cmp
        .bins
        .iter()
        .map(|b| (b.r_cm, b.theta_deg, -b.diff_cm_s))
        .filter(|c| c.2.is_finite())
        .collect();
    let dr = bin_width(cells.iter().map(|c| c.0).collect(), 0.2);
    let dt = bin_width(cells.iter().map(|c| c.1).collect(), 2.0);
    let xs = span(
        cells.iter().flat_map(|c| [c.0 - dr / 2.0, c.0 + dr / 2.0]),
        0.0,
    );
    let tw = measured.profile.theta_w_deg;
    let m = cells.iter().map(|c| c.2.abs()).fold(1e-9, f64::max);
    let caption = format!("{TITLE} ({})", x.label);
    render("residual", SIZE, |root, meta| {
        let (left, right) = root.split_horizontally(SIZE.0 - 96);
        let mut chart = ChartBuilder::on(&left)
            .caption(caption, (FONT, 14))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(52)
            .build_cartesian_2d(xs.clone(), 0.0..tw)?;
        mesh(&mut chart, "r (cm)", "θ (degrees)")?;
        chart.draw_series(cells.iter().map(|&(r, t, v)| {
            Rectangle::new(
                [(r - dr / 2.0, t - dt / 2.0), (r + dr / 2.0, t + dt / 2.0)],
                Scale::Diverging.at(0.5 + 0.5 * v / m).filled(),
            )
        }))?;
        meta.push("measured − model", Mark::Cells, BLACK, cells.len());
        colorbar(&right, -m..m, Scale::Diverging, "Δv_r (cm/s)")
    })
}
