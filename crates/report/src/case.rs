//! The figures of one case: the Cartesian v_y, v_x and φ maps of the wall layer (paper
//! figures 6–8) and ṁ(t) with the measuring window.

use hopper::measure::CartesianMaps;
use plotters::prelude::*;

use crate::error::Result;
use crate::plot::{
    chart, colorbar, legend, mesh, message, render, span, swatch, Mark, Scale, MEASURED, MODEL,
    SIZE,
};

/// Which map of [`CartesianMaps`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MapQuantity {
    /// Horizontal velocity, cm/s (signed: a diverging scale, white at 0).
    Vx,
    /// Vertical velocity, cm/s (negative downwards).
    Vy,
    /// Area fraction of the beads touching the glass.
    Phi,
}

impl MapQuantity {
    pub fn key(self) -> &'static str {
        match self {
            MapQuantity::Vx => "vx",
            MapQuantity::Vy => "vy",
            MapQuantity::Phi => "phi",
        }
    }

    pub fn parse(key: &str) -> Option<Self> {
        match key {
            "vx" => Some(Self::Vx),
            "vy" => Some(Self::Vy),
            "phi" => Some(Self::Phi),
            _ => None,
        }
    }

    fn describe(self) -> (&'static str, &'static str) {
        match self {
            MapQuantity::Vx => ("v_x in the glass-wall layer", "v_x (cm/s)"),
            MapQuantity::Vy => ("v_y in the glass-wall layer", "v_y (cm/s)"),
            MapQuantity::Phi => ("Area fraction φ at the glass", "φ (dimensionless)"),
        }
    }
}

/// A map of one quantity over (x, y), with the wedge's sidewalls (half-angle `theta_w_deg`,
/// orifice `d0_cm` at y = 0) drawn over it. Cells where no bead was seen stay blank.
pub fn cartesian_map(
    maps: &CartesianMaps,
    q: MapQuantity,
    theta_w_deg: f64,
    d0_cm: f64,
) -> Result<String> {
    let figure = q.key();
    let (title, desc) = q.describe();
    let n = maps.nx * maps.ny;
    if n == 0 || maps.vx_cm_s.len() < n || maps.vy_cm_s.len() < n || maps.phi.len() < n {
        return message(figure, title, "the run stored no map");
    }
    let cells: Vec<(usize, usize, f64)> = (0..n)
        .filter_map(|k| {
            let seen = maps.vx_cm_s[k].is_some();
            let v = match q {
                MapQuantity::Vx => maps.vx_cm_s[k],
                MapQuantity::Vy => maps.vy_cm_s[k],
                MapQuantity::Phi => seen.then_some(maps.phi[k]),
            };
            v.filter(|v| v.is_finite())
                .map(|v| (k % maps.nx, k / maps.nx, v))
        })
        .collect();
    if cells.is_empty() {
        return message(figure, title, "no bead was seen in the wall layer");
    }
    let (scale, range) = match q {
        MapQuantity::Vx => {
            let m = cells.iter().map(|c| c.2.abs()).fold(1e-9, f64::max);
            (Scale::Diverging, -m..m)
        }
        MapQuantity::Vy => (Scale::Sequential, span(cells.iter().map(|c| c.2), 0.0)),
        MapQuantity::Phi => (
            Scale::Sequential,
            0.0..cells.iter().map(|c| c.2).fold(1e-9, f64::max),
        ),
    };
    let dx = maps.dx_cm;
    let (x0, y0) = (maps.x0_cm, maps.y0_cm);
    let (x1, y1) = (x0 + maps.nx as f64 * dx, y0 + maps.ny as f64 * dx);
    // Equal scales on x and y, so the wedge keeps its shape.
    let plot_h = 440.0;
    let px_per_cm = plot_h / (y1 - y0);
    let plot_w = ((x1 - x0) * px_per_cm).clamp(160.0, 700.0);
    let size = (
        (plot_w + 60.0 + 24.0 + 96.0) as u32,
        (plot_h + 44.0 + 60.0) as u32,
    );
    let tan = theta_w_deg.to_radians().tan();
    // Each sidewall from the orifice edge up to the top of the map or the edge of the plot,
    // whichever it reaches first (plotters does not clip).
    let wall = |side: f64| -> Vec<(f64, f64)> {
        let edge = if side < 0.0 { -x0 } else { x1 };
        let y_top = if tan > 0.0 {
            y1.min((edge - 0.5 * d0_cm) / tan)
        } else {
            y1
        };
        vec![
            (side * 0.5 * d0_cm, 0.0),
            (side * (0.5 * d0_cm + y_top * tan), y_top),
        ]
    };
    render(figure, size, |root, meta| {
        let (left, right) = root.split_horizontally(size.0 - 96);
        let mut chart = chart(&left, title, 16, x0..x1, y0..y1)?;
        mesh(&mut chart, "x (cm)", "y above the orifice (cm)")?;
        let t = |v: f64| (v - range.start) / (range.end - range.start);
        chart.draw_series(cells.iter().map(|&(i, j, v)| {
            let (cx, cy) = (x0 + i as f64 * dx, y0 + j as f64 * dx);
            Rectangle::new([(cx, cy), (cx + dx, cy + dx)], scale.at(t(v)).filled())
        }))?;
        meta.push(desc, Mark::Cells, BLACK, cells.len());
        for side in [-1.0, 1.0] {
            chart.draw_series(LineSeries::new(wall(side), BLACK.stroke_width(2)))?;
        }
        meta.push("sidewalls", Mark::Line, BLACK, 2);
        colorbar(&right, range.clone(), scale, desc)
    })
}

/// ṁ(t) from the opening of the orifice, the measuring window (t ≥ `warmup_s`) shaded, the
/// run's mean ṁ over it, and the measured ṁ when the case is seen from a job.
pub fn mass_flow_time(
    series: &[(f64, f64)],
    warmup_s: f64,
    mean_g_s: f64,
    se_g_s: f64,
    measured_g_s: Option<f64>,
) -> Result<String> {
    let pts: Vec<(f64, f64)> = series
        .iter()
        .copied()
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect();
    if pts.is_empty() {
        return message("mass-flow-t", "ṁ(t)", "the run stored no ṁ series");
    }
    let xs = span(pts.iter().map(|p| p.0).chain([0.0]), 0.02);
    let ys = span(
        pts.iter()
            .map(|p| p.1)
            .chain([0.0, mean_g_s])
            .chain(measured_g_s),
        0.08,
    );
    let t_end = pts.last().map_or(warmup_s, |p| p.0);
    let window = RGBColor(0x2c, 0xa0, 0x2c);
    render("mass-flow-t", SIZE, |root, meta| {
        let caption = format!("ṁ(t): mean over the window {mean_g_s:.1} ± {se_g_s:.1} g/s");
        let mut chart = chart(root, &caption, 16, xs.clone(), ys.clone())?;
        mesh(&mut chart, "t after opening (s)", "ṁ (g/s)")?;
        chart
            .draw_series([Rectangle::new(
                [(warmup_s, ys.start), (t_end, ys.end)],
                window.mix(0.12).filled(),
            )])?
            .label(format!("measuring window, t ≥ {warmup_s:.2} s"))
            .legend(swatch(window));
        meta.push("measuring window", Mark::Band, window, 1);
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), MODEL.stroke_width(2)))?
            .label("ṁ(t)")
            .legend(swatch(MODEL));
        meta.push("ṁ(t)", Mark::Line, MODEL, pts.len());
        if mean_g_s.is_finite() {
            chart.draw_series(LineSeries::new(
                [(warmup_s, mean_g_s), (t_end, mean_g_s)],
                MODEL.mix(0.6).stroke_width(1),
            ))?;
        }
        if let Some(m) = measured_g_s {
            chart
                .draw_series(LineSeries::new(
                    [(xs.start, m), (xs.end, m)],
                    MEASURED.stroke_width(1),
                ))?
                .label(format!("measured ṁ = {m:.1} g/s"))
                .legend(swatch(MEASURED));
            meta.push("measured ṁ", Mark::Line, MEASURED, 2);
        }
        legend(&mut chart, SeriesLabelPosition::LowerRight)
    })
}
