//! The paper's figures drawn as SVG on the server (plotters' SVG backend) and the
//! self-contained HTML report, so the dashboard needs no JavaScript plotting library and the
//! report carries the very same pictures. Pure: data in, text out; the API and the `hopper
//! report` command gather the data.
//!
//! Every SVG opens with a `<metadata id="hopper-figure">` element holding JSON: the figure's
//! key and, per plotted series, its label, mark, colour and number of points. Tests (and the
//! dashboard's browser test) count the marks actually drawn in that colour against it, so a
//! figure that lost its data is caught, not just one that lost its axes.

mod case;
mod error;
mod html;
mod job;
mod plot;
mod registry;

pub use case::{cartesian_map, mass_flow_time, MapQuantity};

pub use error::{Error, Result};
pub use html::{escape, report_html, utc_time, CaseFitRow, JobSummary, Report};
pub use job::{
    convergence, corner, f_r, mass_flow_grid, residual_map, surrogate_maps, vr0_inverse_r,
    vr_theta, vr_x2, FlowPoint, JobInputs, Measured, Model,
};
pub use plot::{FigureMeta, Mark, SeriesMeta, COLORBAR_STEPS, METADATA_ID};
pub use registry::{job_figure, CaseFigure, FigureInfo, CASE_FIGURES, JOB_FIGURES};

/// Reads the metadata of a figure drawn here (what the series are and how many points each
/// has); `None` when `svg` has none.
pub fn figure_meta(svg: &str) -> Option<FigureMeta> {
    plot::read_meta(svg)
}
