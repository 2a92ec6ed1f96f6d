//! Checks that a figure's SVG parses as XML and that every series its metadata declares is
//! really drawn: as many circles, triangles or cells of its colour as it has points, a
//! polyline with that many vertices; and the fixtures the tests draw from (scaled profiles,
//! sample maps, fake runs). A crate of its own so that no test fake ships in `report`: only
//! the tests of the crates that serve or write figures depend on it.

use hopper::measure::CartesianMaps;
use profile::{Bin, Profile};
use serde_json::{json, Value};

use report::{figure_meta as read_meta, FigureMeta, Mark, COLORBAR_STEPS};

/// Counts of the marks drawn in one figure.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Drawn {
    /// Filled circles (the data markers).
    pub circles: usize,
    pub triangles: usize,
    pub polylines: usize,
    pub rects: usize,
}

fn attr<'a>(n: &roxmltree::Node<'a, '_>, name: &str) -> &'a str {
    n.attribute(name).unwrap_or("")
}

/// Parses `svg` and checks it against its metadata; returns the metadata.
pub fn check(svg: &str) -> Result<FigureMeta, String> {
    let doc = roxmltree::Document::parse(svg).map_err(|e| format!("not XML: {e}"))?;
    let root = doc.root_element();
    if root.tag_name().name() != "svg" {
        return Err(format!("root element is <{}>", root.tag_name().name()));
    }
    let meta = read_meta(svg).ok_or("no hopper-figure metadata")?;
    let els: Vec<roxmltree::Node<'_, '_>> = root.descendants().filter(|n| n.is_element()).collect();
    let of = |tag: &'static str| els.iter().filter(move |n| n.tag_name().name() == tag);
    for s in &meta.series {
        let same =
            |n: &&roxmltree::Node<'_, '_>, a: &str| attr(n, a).eq_ignore_ascii_case(&s.color);
        let ok = match s.mark {
            Mark::Circles => {
                let k = of("circle").filter(|n| same(n, "fill")).count();
                (k == s.n).then_some(()).ok_or(format!("{k} circles"))
            }
            Mark::Triangles => {
                let k = of("polygon").filter(|n| same(n, "fill")).count();
                (k == s.n).then_some(()).ok_or(format!("{k} triangles"))
            }
            Mark::Line => of("polyline")
                .filter(|n| same(n, "stroke"))
                .any(|n| attr(n, "points").split_whitespace().count() == s.n)
                .then_some(())
                .ok_or("no polyline with that many vertices".to_string()),
            Mark::Band => of("rect")
                .filter(|n| same(n, "fill"))
                .any(|n| attr(n, "opacity").parse::<f64>().is_ok_and(|o| o < 1.0))
                .then_some(())
                .ok_or("no translucent rect".to_string()),
            Mark::Cells => {
                // Every filled rect but the white background is a cell or a colour-bar step.
                let k = of("rect")
                    .filter(|n| {
                        let f = attr(n, "fill");
                        f != "none" && !f.eq_ignore_ascii_case("#FFFFFF")
                    })
                    .count();
                (k == s.n + COLORBAR_STEPS)
                    .then_some(())
                    .ok_or(format!("{k} filled rects"))
            }
        };
        ok.map_err(|got| {
            format!(
                "{}: series {:?} declares {} {:?} in {} but the SVG has {got}",
                meta.figure, s.label, s.n, s.mark, s.color
            )
        })?;
    }
    Ok(meta)
}

/// What a figure draws, by element.
pub fn drawn(svg: &str) -> Result<Drawn, String> {
    let doc = roxmltree::Document::parse(svg).map_err(|e| format!("not XML: {e}"))?;
    let mut d = Drawn::default();
    for n in doc.descendants().filter(|n| n.is_element()) {
        match n.tag_name().name() {
            // Error bars add an open ring each; the data markers are the filled ones.
            "circle" if n.attribute("fill") != Some("none") => d.circles += 1,
            "polygon" => d.triangles += 1,
            "polyline" => d.polylines += 1,
            "rect" => d.rects += 1,
            _ => {}
        }
    }
    Ok(d)
}

/// The `<svg>…</svg>` documents inside an HTML page (the report, a dashboard snapshot).
pub fn svgs_in(html: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let mut rest = html;
    while let Some(i) = rest.find("<svg") {
        let Some(j) = rest[i..].find("</svg>") else {
            break;
        };
        out.push(&rest[i..i + j + "</svg>".len()]);
        rest = &rest[i + j..];
    }
    out
}

/// A model field for tests: `p` with every v_r (and its standard error) times `scale`.
pub fn scaled_profile(p: &Profile, scale: f64) -> Profile {
    let bins: Vec<Bin> = p
        .bins()
        .iter()
        .map(|b| Bin {
            vr_cm_s: b.vr_cm_s * scale,
            vr_se_cm_s: b.vr_se_cm_s.map(|s| s * scale),
            ..*b
        })
        .collect();
    Profile::new(bins, p.theta_w_deg).unwrap_or_else(|_| p.clone())
}

/// Maps for tests: `nx` × `ny` cells of 0.2 cm, a wedge-like downward flow, the outer corner
/// cells unseen (null), as a run stores them.
pub fn sample_maps(nx: usize, ny: usize) -> CartesianMaps {
    let dx = 0.2;
    let x0 = -0.5 * nx as f64 * dx;
    let mut vx = Vec::new();
    let mut vy = Vec::new();
    let mut phi = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            let x = x0 + (i as f64 + 0.5) * dx;
            let y = (j as f64 + 0.5) * dx;
            let inside = x.abs() < 0.75 + y * 0.36;
            vx.push(inside.then(|| -x * 2.0));
            vy.push(inside.then(|| -40.0 / (1.0 + y)));
            phi.push(if inside { 0.7 } else { 0.0 });
        }
    }
    CartesianMaps {
        dx_cm: dx,
        x0_cm: x0,
        y0_cm: 0.0,
        nx,
        ny,
        vx_cm_s: vx,
        vy_cm_s: vy,
        phi,
    }
}

/// What a worker would post for a case, for tests that need stored results without running
/// the DEM: the bundled measured field scaled by `scale` as the profile CSV, and a result with
/// the fields the figures read (`mass_flow_g_s`, its series and window, the maps, θw, D0).
pub fn fake_run(scale: f64, mass_flow_g_s: f64) -> (Value, String) {
    let measured = match profile::datasets::gs15_d25_smooth() {
        Ok(p) => p,
        Err(e) => return (json!({"error": e.to_string()}), String::new()),
    };
    let csv = scaled_profile(&measured, scale).to_csv_string();
    let series: Vec<(f64, f64)> = (0..30)
        .map(|k| {
            let t = 0.025 + 0.05 * k as f64;
            (t, mass_flow_g_s * (1.0 - (-t / 0.1).exp()))
        })
        .collect();
    let result = json!({
        "mass_flow_g_s": mass_flow_g_s,
        "mass_flow_se_g_s": 0.01 * mass_flow_g_s,
        "wall_time_s": 1.0,
        "warmup_s": 0.5,
        "mass_flow_series": series,
        "mass_flow": {"steady": true},
        "reentry": {"blocked": false},
        "maps": sample_maps(24, 30),
        "spec": {"theta_w_deg": 20.0, "d0_cm": 2.5},
        "simulator_version": hopper::SIMULATOR_VERSION,
    });
    (result, csv)
}
