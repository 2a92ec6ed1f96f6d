//! The DEM system of a case: the contact law, friction, rolling resistance and adhesion of its
//! spec, gravity, the walls of its geometry, the recycling and the flux plane at the orifice.
//! Shared by the settling of a bed (`bed`) and the discharge (`run`).

use dem::{
    Adhesion, ContactLaw, Domain, FluxPlane, Friction, Particles, Recycle, RecycleMode,
    RollingModel, System, SystemConfig, Vec3,
};

use crate::case::Case;
use crate::error::Result;
use crate::geometry::WALL_FLOOR;
use crate::spec::RollingKind;

/// Gravity (m/s²): the one value of g in the project, the analysis's
/// [`profile::G_CM_S2`] in SI, so that Beverloo's and eq 4.6's ṁ use the g the DEM ran with.
pub const G: f64 = profile::G_CM_S2 / 100.0;

/// The DEM system for `case` with `particles`; `discharge` opens the floor and recycles
/// (re-inserting at the top, [`feed_mode`]).
pub fn build_system(
    case: &Case,
    particles: Particles,
    threads: usize,
    discharge: bool,
) -> Result<System> {
    build_system_recycling(case, particles, threads, discharge.then(|| feed_mode(case)))
}

/// The project's recycling (issue 14): beads that fall below the exit depth re-enter at the
/// top as a rain over the hopper's whole cross-section ([`RecycleMode::Reinsert`]): x across
/// the width the wedge has a skin below its top (so that a bead put a little below the top
/// is still inside), z between the glass walls (or over the period without them).
pub fn feed_mode(case: &Case) -> RecycleMode {
    let (spec, g) = (case.spec(), case.geometry());
    let skin = spec.skin_over_d * case.d_mean_m();
    let r_max = 0.5 * (spec.d_mean_mm + 3.0 * spec.d_sd_mm) * 1e-3;
    // The distance to a sidewall along its normal is the horizontal one times cos θw, so a
    // centre a radius inside the box in x must be r_max (1/cos θw − 1) further in to be a
    // radius from the wall.
    let half = g.half_width(g.height - skin) - r_max * (1.0 / g.theta_w.cos() - 1.0);
    RecycleMode::Reinsert {
        x: (-half, half),
        z: (0.0, g.b),
    }
}

/// [`build_system`] with the recycling chosen: `None` keeps the floor closed (settling);
/// `Some(mode)` opens it and recycles the column in that mode. The periodic mode is the
/// set-up the project had before issue 14, kept for the study that replaced it
/// (`examples/recycling.rs`).
pub fn build_system_recycling(
    case: &Case,
    particles: Particles,
    threads: usize,
    recycle: Option<RecycleMode>,
) -> Result<System> {
    let discharge = recycle.is_some();
    let (spec, d, g) = (case.spec(), case.derived(), case.geometry());
    let law = ContactLaw {
        kn: d.kn,
        kt: spec.kt_over_kn * d.kn,
        gamma_n: d.gamma_n,
        gamma_t: spec.gamma_t_over_gamma_n * d.gamma_n,
    };
    let rolling = if spec.mu_r > 0.0 {
        match spec.rolling_model {
            RollingKind::ConstantTorque => RollingModel::ConstantTorque { mu_r: spec.mu_r },
            RollingKind::Epsd => RollingModel::Epsd {
                mu_r: spec.mu_r,
                eta_r: spec.eta_r,
            },
        }
    } else {
        RollingModel::None
    };
    let cfg = SystemConfig {
        law,
        friction: Friction {
            particle: spec.mu_p,
            fixed: spec.mu_w,
        },
        rolling,
        adhesion: Adhesion {
            surface_energy_j_m2: spec.surface_energy_j_m2,
        },
        gravity: Vec3::new(0.0, -G, 0.0),
        dt: d.dt,
        // (skin_over_d × d_mean_mm) × 1e-3, in that order: skin_over_d × case.d_mean_m() (the
        // feed's skin) may round to another double, and the skin shapes the neighbour lists.
        skin: spec.skin_over_d * spec.d_mean_mm * 1e-3,
        domain: Domain {
            periodic_z: (!g.front_back_walls).then_some((0.0, g.b)),
            recycle_y: recycle.map(|mode| Recycle {
                y_lo: -g.exit_depth,
                y_hi: g.height,
                mode,
            }),
        },
        threads,
        sort_every: 20,
        // The orifice: beads leaving the hopper between its edges (with a diameter's margin
        // for the corner) count towards ṁ.
        flux_plane: Some(FluxPlane {
            y: 0.0,
            x_min: -0.5 * g.d0 - case.d_mean_m(),
            x_max: 0.5 * g.d0 + case.d_mean_m(),
            bin_s: spec.massflow_bin_s,
        }),
    };
    let mut walls = g.walls(spec.mu_w, spec.mu_g, spec.mu_p);
    // The floor is open from the first force evaluation on: the beads resting on it must not
    // get half a step of its support in the first kick.
    walls[WALL_FLOOR].enabled = !discharge;
    Ok(System::new(particles, walls, cfg)?)
}

#[cfg(test)]
mod tests {
    /// The one g is the 9.81 m/s² every run has used (cm/s² ÷ 100 rounds to the same double),
    /// so deriving it changed no result.
    #[test]
    fn g_is_the_runs_9_81_to_the_bit() {
        assert_eq!(super::G.to_bits(), 9.81_f64.to_bits());
    }
}
