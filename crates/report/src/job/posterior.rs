//! Beyond the grid (issue 19): the posterior as a corner plot with the grid and refined cases
//! on it, the surrogates' means over each pair of axes, and the best objective as cases
//! accumulate.

use calib::PosteriorReport;
use plotters::prelude::*;

use crate::error::Result;
use crate::plot::{colorbar, message, render, span, Area, DrawResult, Mark, Scale, FONT};

/// Sample dots drawn per panel at most (the rest add ink, not information).
const MAX_DOTS: usize = 400;
const SAMPLES: RGBColor = RGBColor(0x1f, 0x77, 0xb4);
const GRID: RGBColor = RGBColor(0x1f, 0x1f, 0x1f);
const REFINED: RGBColor = RGBColor(0xd6, 0x27, 0x28);
const HIST: RGBColor = RGBColor(0x2c, 0xa0, 0x2c);
/// The dots on cells likely within the ṁ tolerance (near white, unlike the background).
const DOT: RGBColor = RGBColor(0xfe, 0xfe, 0xfe);

/// A case's coordinates on the posterior's axes.
fn case_points(p: &PosteriorReport, refined: bool) -> Vec<Vec<f64>> {
    p.cases
        .iter()
        .filter(|c| c.refined == refined)
        .filter_map(|c| {
            p.parameters
                .iter()
                .map(|n| c.params.get(n).and_then(serde_json::Value::as_f64))
                .collect()
        })
        .collect()
}

fn panel_caption(p: &PosteriorReport, i: usize) -> String {
    let m = &p.posterior.marginals[i];
    format!(
        "{} = {:.3} [{:.3}, {:.3}] 95 %",
        m.name, m.median, m.ci95.0, m.ci95.1
    )
}

/// The corner plot: each parameter's marginal (a histogram line) on the diagonal, each pair's
/// samples below it, with the grid cases (circles) and the refined ones (triangles).
pub fn corner(post: Option<&PosteriorReport>, why: &str) -> Result<String> {
    const TITLE: &str = "Posterior of the parameters, grid and refined cases";
    let Some(p) = post else {
        return message("posterior", TITLE, why);
    };
    let d = p.parameters.len();
    let side = (220 * d as u32).clamp(320, 760);
    let grid_pts = case_points(p, false);
    let refined_pts = case_points(p, true);
    let samples = &p.posterior.samples;
    let stride = (samples.len() / MAX_DOTS).max(1);
    let dots: Vec<&Vec<f64>> = samples.iter().step_by(stride).collect();
    render("posterior", (side, side + 30), |root, meta| {
        let area = root.titled(TITLE, (FONT, 16))?;
        let panels = area.split_evenly((d, d));
        let mut pairs = 0;
        let range = |i: usize| {
            let m = &p.posterior.marginals[i];
            m.prior.0..m.prior.1
        };
        for i in 0..d {
            for j in 0..d {
                let a = &panels[i * d + j];
                if j > i {
                    continue;
                }
                if i == j {
                    let h = histogram(samples.iter().map(|s| s[i]), range(i), 24);
                    let top = h.iter().map(|v| v.1).fold(0.0, f64::max).max(1e-12);
                    let mut c = ChartBuilder::on(a)
                        .caption(panel_caption(p, i), (FONT, 11))
                        .margin(6)
                        .x_label_area_size(24)
                        .y_label_area_size(8)
                        .build_cartesian_2d(range(i), 0.0..1.1 * top)?;
                    c.configure_mesh()
                        .disable_y_axis()
                        .x_labels(5)
                        .light_line_style(WHITE.mix(0.0))
                        .bold_line_style(BLACK.mix(0.06))
                        .label_style((FONT, 10))
                        .draw()?;
                    c.draw_series(LineSeries::new(h.iter().copied(), HIST.stroke_width(2)))?;
                    meta.push(
                        format!("marginal of {}", p.parameters[i]),
                        Mark::Line,
                        HIST,
                        h.len(),
                    );
                } else {
                    let mut c = ChartBuilder::on(a)
                        .margin(6)
                        .x_label_area_size(24)
                        .y_label_area_size(40)
                        .build_cartesian_2d(range(j), range(i))?;
                    c.configure_mesh()
                        .x_labels(5)
                        .y_labels(5)
                        .x_desc(p.parameters[j].as_str())
                        .y_desc(p.parameters[i].as_str())
                        .axis_desc_style((FONT, 11))
                        .light_line_style(WHITE.mix(0.0))
                        .bold_line_style(BLACK.mix(0.06))
                        .label_style((FONT, 10))
                        .draw()?;
                    c.draw_series(
                        dots.iter()
                            .map(|s| Circle::new((s[j], s[i]), 1, SAMPLES.mix(0.35).filled())),
                    )?;
                    c.draw_series(
                        grid_pts
                            .iter()
                            .map(|s| Circle::new((s[j], s[i]), 3, GRID.filled())),
                    )?;
                    c.draw_series(
                        refined_pts
                            .iter()
                            .map(|s| TriangleMarker::new((s[j], s[i]), 4, REFINED.filled())),
                    )?;
                    pairs += 1;
                }
            }
        }
        // One series per kind over every pair panel (the check counts them by colour).
        meta.push(
            "posterior samples",
            Mark::Circles,
            SAMPLES,
            pairs * dots.len(),
        );
        meta.push("grid cases", Mark::Circles, GRID, pairs * grid_pts.len());
        meta.push(
            "refined cases",
            Mark::Triangles,
            REFINED,
            pairs * refined_pts.len(),
        );
        Ok(())
    })
}

/// A normalised histogram of `values` over `range` as the points of a step line.
fn histogram(
    values: impl Iterator<Item = f64>,
    range: std::ops::Range<f64>,
    bins: usize,
) -> Vec<(f64, f64)> {
    let w = (range.end - range.start) / bins as f64;
    let mut counts = vec![0.0; bins];
    let mut n = 0.0;
    for v in values {
        let k = ((v - range.start) / w).floor();
        if k >= 0.0 && (k as usize) < bins {
            counts[k as usize] += 1.0;
            n += 1.0;
        }
    }
    let mut out = Vec::with_capacity(2 * bins);
    for (k, c) in counts.iter().enumerate() {
        let y = c / (n * w).max(1e-300);
        out.push((range.start + k as f64 * w, y));
        out.push((range.start + (k + 1) as f64 * w, y));
    }
    out
}

/// The field surrogate's χ²/dof over each pair of axes (the others at the MAP), with the
/// cells where the ṁ surrogate gives P(within tolerance) ≥ 0.5 dotted; one shared colour
/// scale. Without a field surrogate, P(within tolerance) itself.
pub fn surrogate_maps(post: Option<&PosteriorReport>, why: &str) -> Result<String> {
    const TITLE: &str = "Surrogates over each pair of axes (others at the MAP)";
    let Some(p) = post else {
        return message("surrogate", TITLE, why);
    };
    if p.maps.is_empty() {
        return message(
            "surrogate",
            TITLE,
            "the box has one axis: there is no pair to map",
        );
    }
    let field = p.maps.iter().all(|m| m.chi2_per_dof.is_some());
    let value = |m: &calib::PairMap, iy: usize, ix: usize| -> f64 {
        match &m.chi2_per_dof {
            Some(c) if field => c[iy][ix].ln(),
            _ => m.p_within_tolerance[iy][ix],
        }
    };
    let all: Vec<f64> = p
        .maps
        .iter()
        .flat_map(|m| {
            (0..m.ys.len()).flat_map(move |iy| (0..m.xs.len()).map(move |ix| value(m, iy, ix)))
        })
        .collect();
    let vr = span(all.iter().copied(), 0.0);
    let n = p.maps.len();
    let cols = n.min(3);
    let rows = n.div_ceil(cols);
    let size = (300 * cols as u32 + 96, 300 * rows as u32 + 30);
    let desc = if field {
        "ln χ²/dof (surrogate mean)"
    } else {
        "P(ṁ within tolerance)"
    };
    render("surrogate", size, |root, meta| {
        let area = root.titled(TITLE, (FONT, 16))?;
        let (left, right) = area.split_horizontally(size.0 - 96);
        let panels = left.split_evenly((rows, cols));
        let mut cells = 0;
        let mut dots = 0;
        for (k, m) in p.maps.iter().enumerate() {
            cells += draw_map(&panels[k], p, m, &value, vr.clone(), field, &mut dots)?;
        }
        meta.push(desc, Mark::Cells, BLACK, cells);
        if field {
            meta.push("P(ṁ within tolerance) ≥ 0.5", Mark::Circles, DOT, dots);
        }
        colorbar(&right, vr.clone(), Scale::Sequential, desc)
    })
}

fn draw_map(
    a: &Area<'_>,
    p: &PosteriorReport,
    m: &calib::PairMap,
    value: &dyn Fn(&calib::PairMap, usize, usize) -> f64,
    vr: std::ops::Range<f64>,
    field: bool,
    dots: &mut usize,
) -> std::result::Result<usize, Box<dyn std::error::Error>> {
    let step = |v: &[f64]| {
        if v.len() > 1 {
            v[1] - v[0]
        } else {
            1.0
        }
    };
    let (dx, dy) = (step(&m.xs), step(&m.ys));
    let xs = m.xs[0] - dx / 2.0..m.xs[m.xs.len() - 1] + dx / 2.0;
    let ys = m.ys[0] - dy / 2.0..m.ys[m.ys.len() - 1] + dy / 2.0;
    let mut c = ChartBuilder::on(a)
        .margin(8)
        .x_label_area_size(34)
        .y_label_area_size(44)
        .build_cartesian_2d(xs, ys)?;
    c.configure_mesh()
        .disable_mesh()
        .x_desc(p.parameters[m.x].as_str())
        .y_desc(p.parameters[m.y].as_str())
        .axis_desc_style((FONT, 12))
        .label_style((FONT, 10))
        .draw()?;
    let t = |v: f64| (v - vr.start) / (vr.end - vr.start).max(1e-300);
    let mut n = 0;
    let mut rects = Vec::new();
    let mut circles = Vec::new();
    for (iy, y) in m.ys.iter().enumerate() {
        for (ix, x) in m.xs.iter().enumerate() {
            let col = Scale::Sequential.at(t(value(m, iy, ix)));
            rects.push(Rectangle::new(
                [(x - dx / 2.0, y - dy / 2.0), (x + dx / 2.0, y + dy / 2.0)],
                col.filled(),
            ));
            n += 1;
            if field && m.p_within_tolerance[iy][ix] >= 0.5 {
                circles.push(Circle::new((*x, *y), 2, DOT.filled()));
            }
        }
    }
    *dots += circles.len();
    c.draw_series(rects)?;
    c.draw_series(circles)?;
    Ok(n)
}

/// The best objective against the number of cases: the lowest χ²/dof within the ṁ
/// tolerance (top) and the smallest |ṁ error| (bottom), the grid's end marked.
pub fn convergence(post: Option<&PosteriorReport>, why: &str) -> Result<String> {
    const TITLE: &str = "Best objective against the cases run";
    let Some(p) = post else {
        return message("convergence", TITLE, why);
    };
    let pts = &p.convergence;
    let grid_n = p.cases.iter().filter(|c| !c.refined).count();
    let n = pts.len().max(1) as f64;
    let chi: Vec<(f64, f64)> = pts
        .iter()
        .filter_map(|c| Some((c.cases as f64, c.best_chi2_per_dof?)))
        .collect();
    let dm: Vec<(f64, f64)> = pts
        .iter()
        .map(|c| (c.cases as f64, 100.0 * c.best_mass_flow_rel_err))
        .collect();
    let size = (680, 520);
    render("convergence", size, |root, meta| {
        let area = root.titled(TITLE, (FONT, 16))?;
        let (top, bottom) = area.split_vertically(240);
        let draw = |a: &Area<'_>,
                    line: &[(f64, f64)],
                    y_desc: &str,
                    c: RGBColor,
                    meta: &mut crate::plot::FigureMeta,
                    label: &str|
         -> DrawResult {
            let ys = span(line.iter().map(|v| v.1), 0.1);
            let mut ch = ChartBuilder::on(a)
                .margin(10)
                .x_label_area_size(36)
                .y_label_area_size(60)
                .build_cartesian_2d(0.5..n + 0.5, ys.clone())?;
            ch.configure_mesh()
                .light_line_style(WHITE.mix(0.0))
                .bold_line_style(BLACK.mix(0.08))
                .x_desc("cases run")
                .y_desc(y_desc)
                .axis_desc_style((FONT, 13))
                .label_style((FONT, 11))
                .draw()?;
            if !line.is_empty() {
                ch.draw_series(LineSeries::new(line.iter().copied(), c.stroke_width(2)))?;
                meta.push(label, Mark::Line, c, line.len());
            }
            let g = RGBColor(0x88, 0x88, 0x88);
            ch.draw_series(LineSeries::new(
                [
                    (grid_n as f64 + 0.5, ys.start),
                    (grid_n as f64 + 0.5, ys.end),
                ],
                g.stroke_width(1),
            ))?;
            Ok(())
        };
        draw(
            &top,
            &chi,
            "best χ²/dof in tolerance",
            RGBColor(0x1f, 0x77, 0xb4),
            meta,
            "best χ²/dof within the ṁ tolerance",
        )?;
        draw(
            &bottom,
            &dm,
            "best |Δṁ|/ṁ (%)",
            RGBColor(0xd6, 0x27, 0x28),
            meta,
            "smallest ṁ error",
        )?;
        if chi.is_empty() {
            meta.note = Some("no case within the ṁ tolerance has a compared field".into());
        }
        Ok(())
    })
}
