//! The verdict between contenders: after the service has recalibrated each candidate effect
//! the screen could not separate (every case with the effect's parameter as a new axis), which
//! one the data support. Pure: the χ² of each contender's best recalibrated case in, the
//! verdict out.

use statrs::distribution::{ChiSquared, ContinuousCDF};

use crate::attribute::{Attribution, CandidateScore};
use crate::candidates::Effect;

/// Candidates whose Δχ² comes within this share of the leader's are all recalibrated, and the
/// DEM decides between them: a linear signature from one probe run is a screen, not a verdict
/// (two slowdowns — rolling resistance and cohesion — can look alike to first order, and the
/// probe's own sampling noise is in the signature).
pub const CONTENDER_SHARE: f64 = 0.8;
/// At most this many contenders are recalibrated.
pub const MAX_CONTENDERS: usize = 3;

/// The candidates to recalibrate: every significant one whose Δχ² comes within
/// [`CONTENDER_SHARE`] of the leader's, at most [`MAX_CONTENDERS`], in the screen's order;
/// none when the attribution names no effect.
pub fn contenders(attribution: &Attribution) -> Vec<CandidateScore> {
    if attribution.effect == Effect::None {
        return Vec::new();
    }
    let lead = attribution.candidates.first().map_or(0.0, |c| c.delta_chi2);
    attribution
        .candidates
        .iter()
        .filter(|c| c.significant && c.delta_chi2 >= CONTENDER_SHARE * lead)
        .take(MAX_CONTENDERS)
        .cloned()
        .collect()
}

/// How the verdict was reached.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Decided {
    /// One contender was recalibrated.
    Alone,
    /// Its best recalibrated case left the least χ², by at least the χ²₁ critical value at the
    /// diagnosis's α over the screen's leader (or it is the screen's leader).
    ByRecalibration,
    /// Another contender's best case left less χ², but by less than the χ²₁ critical value:
    /// the recalibrations cannot tell the two apart, and the screen's leader — the effect whose
    /// signature explained more of the residual — stands. `rival` is the contender with the
    /// least χ², `delta_chi2` what it had in hand.
    ScreenLeader { rival: Effect, delta_chi2: f64 },
}

/// The winner among `recalibrated` (each contender's effect and the total χ² of its best
/// recalibrated case), given the screen's order of effects (most Δχ² first) and the
/// diagnosis's significance level `alpha`. `None` when nothing was recalibrated.
///
/// Why the screen's leader keeps a tie: each recalibration fits its effect's parameter and
/// the friction around the best case, so two effects that slow the flow alike can both reach
/// the noise floor, and the one whose best grid point happens to land nearer leaves slightly
/// less χ². A difference below the χ²₁ critical value is no evidence for either; the linear
/// screen, which weighs the whole signature of each effect against the residual, is.
pub fn verdict(
    screen: &[Effect],
    recalibrated: &[(Effect, f64)],
    alpha: f64,
) -> Option<(Effect, Decided)> {
    let (best, best_chi2) = recalibrated
        .iter()
        .copied()
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    if recalibrated.len() == 1 {
        return Some((best, Decided::Alone));
    }
    let leader = screen
        .iter()
        .find_map(|e| recalibrated.iter().find(|(r, _)| r == e).copied());
    match leader {
        Some((lead, lead_chi2)) if lead != best => {
            let delta = lead_chi2 - best_chi2;
            if delta < critical_chi2_1(alpha) {
                Some((
                    lead,
                    Decided::ScreenLeader {
                        rival: best,
                        delta_chi2: delta,
                    },
                ))
            } else {
                Some((best, Decided::ByRecalibration))
            }
        }
        _ => Some((best, Decided::ByRecalibration)),
    }
}

/// The χ²₁ value exceeded with probability `alpha` (3.84 at 0.05, 6.63 at 0.01).
pub fn critical_chi2_1(alpha: f64) -> f64 {
    ChiSquared::new(1.0)
        .map(|c| c.inverse_cdf(1.0 - alpha.clamp(1e-12, 0.5)))
        .unwrap_or(f64::INFINITY)
}

#[cfg(test)]
mod tests {
    use super::*;
    use Effect::{Cohesion, RollingResistance, RoughSidewalls};

    #[test]
    fn the_critical_value_is_chi2_1s() {
        assert!((critical_chi2_1(0.05) - 3.841).abs() < 1e-3);
        assert!((critical_chi2_1(0.01) - 6.635).abs() < 1e-3);
    }

    /// A recalibration overturns the screen only by a significant margin.
    #[test]
    fn the_screen_leader_keeps_a_tie_and_loses_a_clear_defeat() {
        let screen = [Cohesion, RollingResistance, RoughSidewalls];
        let tie = [(Cohesion, 101.0), (RollingResistance, 98.5)];
        assert_eq!(
            verdict(&screen, &tie, 0.05),
            Some((
                Cohesion,
                Decided::ScreenLeader {
                    rival: RollingResistance,
                    delta_chi2: 2.5
                }
            ))
        );
        let clear = [(Cohesion, 120.0), (RollingResistance, 98.5)];
        assert_eq!(
            verdict(&screen, &clear, 0.05),
            Some((RollingResistance, Decided::ByRecalibration))
        );
        // The leader winning outright, a lone contender, nothing recalibrated.
        let won = [(Cohesion, 90.0), (RollingResistance, 98.5)];
        assert_eq!(
            verdict(&screen, &won, 0.05),
            Some((Cohesion, Decided::ByRecalibration))
        );
        assert_eq!(
            verdict(&screen, &[(RoughSidewalls, 5.0)], 0.05),
            Some((RoughSidewalls, Decided::Alone))
        );
        assert_eq!(verdict(&screen, &[], 0.05), None);
        // A leader the service did not recalibrate: the next in the screen's order leads.
        let later = [(RoughSidewalls, 99.0), (RollingResistance, 98.0)];
        assert_eq!(
            verdict(&screen, &later, 0.05).map(|v| v.0),
            Some(RollingResistance)
        );
    }
}
