//! The one registry of figures: their keys and titles (what the dashboard lists, what
//! `openapi.yaml`'s enums say) and the dispatch from a key to the code that draws it.

use crate::case::MapQuantity;
use crate::error::{Error, Result};
use crate::job::{
    convergence, corner, f_r, mass_flow_grid, residual_map, surrogate_maps, vr0_inverse_r,
    vr_theta, vr_x2, JobInputs,
};

/// A figure by key (the last path segment of its route, without `.svg`) and title.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FigureInfo {
    pub key: &'static str,
    pub title: &'static str,
}

/// The job figures, in the order the dashboard and the report show them.
pub const JOB_FIGURES: [FigureInfo; 9] = [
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
    FigureInfo {
        key: "posterior",
        title: "Posterior of the parameters (corner plot) with the grid and refined cases",
    },
    FigureInfo {
        key: "surrogate",
        title: "Surrogates of χ²/dof and of P(ṁ within tolerance) over each pair of axes",
    },
    FigureInfo {
        key: "convergence",
        title: "Best objective against the number of cases run",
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
        "posterior" | "surrogate" | "convergence" => {
            let (post, why) = match &inputs.posterior {
                Ok(p) => (Some(p.as_ref()), ""),
                Err(e) => (None, e.as_str()),
            };
            match key {
                "posterior" => corner(post, why),
                "surrogate" => surrogate_maps(post, why),
                _ => convergence(post, why),
            }
        }
        other => Err(Error::UnknownFigure(other.into())),
    }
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
