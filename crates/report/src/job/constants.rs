//! Figures 9b, 9c (24b, c): the per-radius constants of the fit, v_r0 against 1/r with eq 4.2
//! and F against r with eq 4.3, measured and model.

use plotters::prelude::*;
use profile::FieldFit;

use super::{Measured, Model};
use crate::error::Result;
use crate::plot::{
    chart, legend, mesh, message, render, span, swatch, Mark, MEASURED, MODEL, SIZE,
};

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
