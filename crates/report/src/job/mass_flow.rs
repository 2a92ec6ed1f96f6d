//! Figure 22: ṁ against μw, one line per (μg, μp), with the measured ṁ and its tolerance band.

use std::collections::BTreeMap;

use plotters::prelude::*;

use super::FlowPoint;
use crate::error::Result;
use crate::plot::{chart, color, legend, mesh, render, span, swatch, Mark, MEASURED, SIZE};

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
