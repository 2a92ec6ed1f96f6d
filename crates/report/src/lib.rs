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
mod html;
mod job;
mod plot;

pub use case::{cartesian_map, mass_flow_time, MapQuantity};

pub use html::{escape, report_html, utc_time, CaseFitRow, JobSummary, Report};
pub use job::{
    f_r, mass_flow_grid, residual_map, vr0_inverse_r, vr_theta, vr_x2, FlowPoint, JobInputs,
    Measured, Model,
};
pub use plot::{FigureMeta, Mark, SeriesMeta, COLORBAR_STEPS, METADATA_ID};

/// Why a figure could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// plotters refused (a degenerate range, a write into the string that failed).
    #[error("drawing {figure}: {reason}")]
    Draw {
        figure: &'static str,
        reason: String,
    },
    /// No figure has this key.
    #[error("no figure named {0:?}")]
    UnknownFigure(String),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

/// A figure by key (the last path segment of its route, without `.svg`) and title.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FigureInfo {
    pub key: &'static str,
    pub title: &'static str,
}

/// The job figures, in the order the dashboard and the report show them.
pub const JOB_FIGURES: [FigureInfo; 6] = [
    FigureInfo {
        key: "mass-flow",
        title: "ṁ against μw per (μg, μp), measured ṁ and tolerance band (paper figure 22)",
    },
    FigureInfo {
        key: "vr-theta",
        title: "v_r against θ at several r: measured and best case (figure 23)",
    },
    FigureInfo {
        key: "vr-x2",
        title: "v_r against (θ/θw)² with the eq 4.1 fits (figure 24a)",
    },
    FigureInfo {
        key: "vr0-r",
        title: "v_r0 against 1/r with eq 4.2 (figures 9b, 24b)",
    },
    FigureInfo {
        key: "f-r",
        title: "F against r with eq 4.3 (figures 9c, 24c)",
    },
    FigureInfo {
        key: "residual",
        title: "Residual map, measured − best case v_r over (r, θ)",
    },
];

/// The figures of one case, in order.
pub const CASE_FIGURES: [FigureInfo; 4] = [
    FigureInfo {
        key: "vy",
        title: "v_y map (paper figure 6)",
    },
    FigureInfo {
        key: "vx",
        title: "v_x map (figure 7)",
    },
    FigureInfo {
        key: "phi",
        title: "Area fraction φ map (figure 8)",
    },
    FigureInfo {
        key: "mass-flow-t",
        title: "ṁ(t) with the measuring window",
    },
];

/// A case figure as the API dispatches it: a `match` on this has an arm per figure, so a new
/// case figure cannot end up drawn by another's code. [`CASE_FIGURES`] lists them (key and
/// title) for the dashboard, the report and `openapi.yaml`; tests hold the list, this enum
/// and the spec together.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CaseFigure {
    /// A wall-layer map (figures 6–8).
    Map(MapQuantity),
    /// ṁ(t) with the measuring window.
    MassFlowTime,
}

impl CaseFigure {
    /// Every case figure, in [`CASE_FIGURES`]' order.
    pub const ALL: [CaseFigure; 4] = [
        CaseFigure::Map(MapQuantity::Vy),
        CaseFigure::Map(MapQuantity::Vx),
        CaseFigure::Map(MapQuantity::Phi),
        CaseFigure::MassFlowTime,
    ];

    /// The figure of a route's key (`vy`, …, `mass-flow-t`), if there is one.
    pub fn parse(key: &str) -> Option<Self> {
        match key {
            "mass-flow-t" => Some(CaseFigure::MassFlowTime),
            k => MapQuantity::parse(k).map(CaseFigure::Map),
        }
    }

    pub fn key(self) -> &'static str {
        match self {
            CaseFigure::Map(q) => q.key(),
            CaseFigure::MassFlowTime => "mass-flow-t",
        }
    }
}

/// Draws the job figure `key` from `inputs`.
pub fn job_figure(key: &str, inputs: &JobInputs) -> Result<String> {
    let model = inputs.model.as_ref();
    match key {
        "mass-flow" => mass_flow_grid(
            &inputs.flow_points,
            inputs.measured_mass_flow_g_s,
            inputs.mass_flow_tolerance,
        ),
        "vr-theta" => vr_theta(&inputs.measured, model),
        "vr-x2" => vr_x2(&inputs.measured, model),
        "vr0-r" => vr0_inverse_r(&inputs.measured, model),
        "f-r" => f_r(&inputs.measured, model),
        "residual" => residual_map(&inputs.measured, model, inputs.r_range_cm),
        other => Err(Error::UnknownFigure(other.into())),
    }
}

/// Reads the metadata of a figure drawn here (what the series are and how many points each
/// has); `None` when `svg` has none.
pub fn figure_meta(svg: &str) -> Option<FigureMeta> {
    plot::read_meta(svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The figure list the dashboard, the report and the spec read is the enum the API
    /// dispatches on, in the same order, and every key parses back to its figure.
    #[test]
    fn the_case_figure_list_is_the_dispatch_enum() {
        let listed: Vec<&str> = CASE_FIGURES.iter().map(|f| f.key).collect();
        let dispatched: Vec<&str> = CaseFigure::ALL.iter().map(|f| f.key()).collect();
        assert_eq!(listed, dispatched);
        for f in CaseFigure::ALL {
            assert_eq!(CaseFigure::parse(f.key()), Some(f));
        }
        assert_eq!(CaseFigure::parse("mass-flow"), None);
    }
}
