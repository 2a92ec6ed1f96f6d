//! What every figure shares: the SVG canvas, colours, axis ranges, colour maps and colour
//! bars, and the metadata that says what was plotted.

use std::ops::Range;

use plotters::coord::Shift;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The `id` of the `<metadata>` element every figure carries.
pub const METADATA_ID: &str = "hopper-figure";

/// Steps of a colour bar (each one `<rect>`).
pub const COLORBAR_STEPS: usize = 40;

/// How a series is drawn, so a reader of the SVG knows which elements to count.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mark {
    /// Filled `<circle>`s (measured data, one per point), with error bars as `<line>`s.
    Circles,
    /// Filled triangular `<polygon>`s (a model's data, one per point).
    Triangles,
    /// One `<polyline>` with one vertex per point.
    Line,
    /// Filled `<rect>`s of varying colour, one per cell (maps); `color` is not theirs.
    Cells,
    /// One translucent `<rect>` (a tolerance band or a window).
    Band,
}

/// One plotted series.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SeriesMeta {
    pub label: String,
    pub mark: Mark,
    /// `#RRGGBB` as plotters writes it (upper case).
    pub color: String,
    /// Points (or cells) drawn.
    pub n: usize,
}

/// What a figure holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FigureMeta {
    pub figure: String,
    pub series: Vec<SeriesMeta>,
    /// Why the figure is empty or partial (no common bins, no fit, …).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

impl FigureMeta {
    pub fn new(figure: &str) -> Self {
        Self {
            figure: figure.into(),
            series: Vec::new(),
            note: None,
        }
    }

    pub fn push(&mut self, label: impl Into<String>, mark: Mark, color: RGBColor, n: usize) {
        self.series.push(SeriesMeta {
            label: label.into(),
            mark,
            color: hex(color),
            n,
        });
    }
}

/// Series colours (matplotlib's tab10): distinct on screen and in print.
pub const PALETTE: [RGBColor; 10] = [
    RGBColor(0x1f, 0x77, 0xb4),
    RGBColor(0xd6, 0x27, 0x28),
    RGBColor(0x2c, 0xa0, 0x2c),
    RGBColor(0xff, 0x7f, 0x0e),
    RGBColor(0x94, 0x67, 0xbd),
    RGBColor(0x8c, 0x56, 0x4b),
    RGBColor(0xe3, 0x77, 0xc2),
    RGBColor(0x17, 0xbe, 0xcf),
    RGBColor(0xbc, 0xbd, 0x22),
    RGBColor(0x7f, 0x7f, 0x7f),
];

/// The measured data's colour where only two things are compared (measured, model).
pub const MEASURED: RGBColor = RGBColor(0x1f, 0x1f, 0x1f);
/// The model's colour in those figures.
pub const MODEL: RGBColor = RGBColor(0xd6, 0x27, 0x28);

pub fn color(k: usize) -> RGBColor {
    PALETTE[k % PALETTE.len()]
}

pub fn hex(c: RGBColor) -> String {
    format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
}

pub const FONT: &str = "sans-serif";
pub const SIZE: (u32, u32) = (680, 440);

pub type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;
pub type DrawResult = std::result::Result<(), Box<dyn std::error::Error>>;

/// Draws one figure into an SVG string and writes `meta` into it.
pub fn render(
    figure: &'static str,
    size: (u32, u32),
    draw: impl FnOnce(&Area<'_>, &mut FigureMeta) -> DrawResult,
) -> Result<String> {
    let mut meta = FigureMeta::new(figure);
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, size).into_drawing_area();
        let drawn = root
            .fill(&WHITE)
            .map_err(Into::into)
            .and_then(|()| draw(&root, &mut meta))
            .and_then(|()| root.present().map_err(Into::into));
        drawn.map_err(|e| Error::Draw {
            figure,
            reason: e.to_string(),
        })?;
    }
    Ok(with_meta(&buf, &meta))
}

pub type Chart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// The chart every x–y figure uses: a caption of `caption_px`, room for the axis labels.
pub fn chart<'a, 'b>(
    area: &'a Area<'b>,
    caption: &str,
    caption_px: u32,
    xs: Range<f64>,
    ys: Range<f64>,
) -> std::result::Result<Chart<'a, 'b>, Box<dyn std::error::Error>> {
    Ok(ChartBuilder::on(area)
        .caption(caption, (FONT, caption_px))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(60)
        .build_cartesian_2d(xs, ys)?)
}

/// A figure with nothing to plot: the reason, centred, and metadata without series.
pub fn message(figure: &'static str, title: &str, note: &str) -> Result<String> {
    let lines = wrap(note, 80);
    let height = 90 + 20 * lines.len() as u32;
    render(figure, (SIZE.0, height), |root, meta| {
        meta.note = Some(note.into());
        let area = root.titled(title, (FONT, 17))?;
        for (k, line) in lines.iter().enumerate() {
            area.draw(&Text::new(
                line.clone(),
                (20, 30 + 20 * k as i32),
                (FONT, 14).into_font().color(&BLACK.mix(0.7)),
            ))?;
        }
        Ok(())
    })
}

/// Words of `text` in lines of at most about `width` characters.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    for word in text.split_whitespace() {
        match lines.last_mut() {
            Some(l) if l.chars().count() + 1 + word.chars().count() <= width => {
                l.push(' ');
                l.push_str(word);
            }
            _ => lines.push(word.to_string()),
        }
    }
    lines
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn with_meta(svg: &str, meta: &FigureMeta) -> String {
    let json = serde_json::to_string(meta).unwrap_or_else(|_| "{}".into());
    let tag = format!(
        "<metadata id=\"{METADATA_ID}\">{}</metadata>",
        xml_escape(&json)
    );
    match svg
        .find("<svg")
        .and_then(|i| svg[i..].find('>').map(|j| i + j + 1))
    {
        Some(at) => format!("{}\n{tag}{}", &svg[..at], &svg[at..]),
        None => svg.to_string(),
    }
}

pub fn read_meta(svg: &str) -> Option<FigureMeta> {
    let open = format!("<metadata id=\"{METADATA_ID}\">");
    let start = svg.find(&open)? + open.len();
    let end = start + svg[start..].find("</metadata>")?;
    let json = svg[start..end]
        .replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&amp;", "&");
    serde_json::from_str(&json).ok()
}

/// A range holding every finite value with `pad` of its width on each side; a single value
/// or none gets a sensible width so plotters never sees an empty range.
pub fn span(values: impl IntoIterator<Item = f64>, pad: f64) -> Range<f64> {
    let (lo, hi) = values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !lo.is_finite() {
        return 0.0..1.0;
    }
    let w = hi - lo;
    if w <= 1e-12 * lo.abs().max(1.0) {
        let d = 0.1 * lo.abs().max(0.5);
        return lo - d..hi + d;
    }
    lo - pad * w..hi + pad * w
}

/// A legend glyph: a small filled swatch, so legends add no circles, triangles or lines to
/// the counts of the data marks.
pub fn swatch(c: RGBColor) -> impl Fn((i32, i32)) -> Rectangle<(i32, i32)> {
    move |(x, y)| Rectangle::new([(x, y - 4), (x + 14, y + 4)], c.filled())
}

/// Standard look of a chart's mesh: faint major grid lines only, labelled axes.
pub fn mesh<X, Y>(
    chart: &mut ChartContext<'_, SVGBackend<'_>, Cartesian2d<X, Y>>,
    x_desc: &str,
    y_desc: &str,
) -> DrawResult
where
    X: Ranged<ValueType = f64> + plotters::coord::ranged1d::ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + plotters::coord::ranged1d::ValueFormatter<f64>,
{
    chart
        .configure_mesh()
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.08))
        .x_desc(x_desc)
        .y_desc(y_desc)
        .axis_desc_style((FONT, 15))
        .label_style((FONT, 12))
        .draw()?;
    Ok(())
}

/// The legend box, where the series were labelled.
pub fn legend<'a, 'b: 'a, X: Ranged, Y: Ranged>(
    chart: &mut ChartContext<'a, SVGBackend<'b>, Cartesian2d<X, Y>>,
    pos: SeriesLabelPosition,
) -> DrawResult {
    chart
        .configure_series_labels()
        .position(pos)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .label_font((FONT, 12))
        .draw()?;
    Ok(())
}

/// A colour map from a value in [0, 1].
#[derive(Clone, Copy, Debug)]
pub enum Scale {
    /// Viridis-like, dark blue → yellow (magnitudes).
    Sequential,
    /// Blue → white → red (signed values, white at the middle).
    Diverging,
}

impl Scale {
    pub fn at(self, t: f64) -> RGBColor {
        let stops: &[(f64, f64, f64)] = match self {
            Scale::Sequential => &[
                (68.0, 1.0, 84.0),
                (59.0, 82.0, 139.0),
                (33.0, 145.0, 140.0),
                (94.0, 201.0, 98.0),
                (253.0, 231.0, 37.0),
            ],
            Scale::Diverging => &[
                (33.0, 102.0, 172.0),
                (146.0, 197.0, 222.0),
                (247.0, 247.0, 247.0),
                (244.0, 165.0, 130.0),
                (178.0, 24.0, 43.0),
            ],
        };
        let t = if t.is_finite() {
            t.clamp(0.0, 1.0)
        } else {
            0.5
        };
        let f = t * (stops.len() - 1) as f64;
        let i = (f.floor() as usize).min(stops.len() - 2);
        let u = f - i as f64;
        let (a, b) = (stops[i], stops[i + 1]);
        let mix = |p: f64, q: f64| (p + (q - p) * u).round().clamp(0.0, 255.0) as u8;
        RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
    }
}

/// A vertical colour bar for values in `range`, labelled `desc`, drawn in `area`.
pub fn colorbar(area: &Area<'_>, range: Range<f64>, scale: Scale, desc: &str) -> DrawResult {
    let mut bar = ChartBuilder::on(area)
        .margin_top(40)
        .margin_bottom(52)
        .margin_right(8)
        .y_label_area_size(0)
        .right_y_label_area_size(46)
        .build_cartesian_2d(0.0..1.0, range.clone())?;
    bar.configure_mesh()
        .disable_x_mesh()
        .disable_x_axis()
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(WHITE.mix(0.0))
        .y_desc(desc)
        .axis_desc_style((FONT, 13))
        .label_style((FONT, 11))
        .draw()?;
    let step = (range.end - range.start) / COLORBAR_STEPS as f64;
    bar.draw_series((0..COLORBAR_STEPS).map(|k| {
        let lo = range.start + k as f64 * step;
        let t = (k as f64 + 0.5) / COLORBAR_STEPS as f64;
        Rectangle::new([(0.0, lo), (1.0, lo + step)], scale.at(t).filled())
    }))?;
    Ok(())
}
