//! Where a diagnosis looks on the job's grid: the friction neighbours of the best case (the
//! directions the residual is regressed on beside the candidates' signatures), and each
//! contender's recalibration grid. Pure: grid axes and grid points in, cases and axes out.

use std::collections::BTreeMap;

use serde_json::{Map, Value};

use crate::attribute::{recalibration_values, CandidateScore};
use crate::candidates::Candidate;

/// Two grid values are one when they agree to 1e-12 relative (values come through JSON).
fn same(a: Option<&Value>, b: Option<&Value>) -> bool {
    match (a.and_then(Value::as_f64), b.and_then(Value::as_f64)) {
        (Some(x), Some(y)) => (x - y).abs() <= 1e-12 * x.abs().max(1.0),
        _ => a == b,
    }
}

/// `v` is the next value above or below `b` among an axis's values.
pub fn is_adjacent(values: &[Value], b: f64, v: f64) -> bool {
    let mut xs: Vec<f64> = values.iter().filter_map(Value::as_f64).collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    let Some(i) = xs.iter().position(|x| (x - b).abs() <= 1e-12) else {
        return false;
    };
    let near = |j: Option<usize>| {
        j.and_then(|j| xs.get(j))
            .is_some_and(|x| (x - v).abs() <= 1e-12)
    };
    near(i.checked_sub(1)) || near(Some(i + 1))
}

/// For each numeric grid axis with more than one value: the `done` cases (id, grid point) one
/// grid step either side of the best case, everything else equal, as (axis, value − best
/// value, case id).
pub fn friction_neighbours(
    grid: &BTreeMap<String, Vec<Value>>,
    best_params: &Map<String, Value>,
    done: &[(String, Map<String, Value>)],
) -> Vec<(String, f64, String)> {
    let mut out = Vec::new();
    for (axis, values) in grid.iter().filter(|(_, v)| v.len() > 1) {
        let Some(b) = best_params.get(axis).and_then(Value::as_f64) else {
            continue;
        };
        for (case_id, params) in done {
            let Some(v) = params.get(axis).and_then(Value::as_f64) else {
                continue;
            };
            let others_equal = best_params
                .iter()
                .all(|(k, bv)| k == axis || same(params.get(k), Some(bv)));
            if others_equal && (v - b).abs() > 1e-12 && is_adjacent(values, b, v) {
                out.push((axis.clone(), v - b, case_id.clone()));
            }
        }
    }
    out
}

/// The recalibration grid of one contender: its parameter's values around the estimate
/// ([`recalibration_values`]), and (with `with_friction`) each multi-valued axis of the job's
/// `grid` at the best value and its grid neighbours.
pub fn recalibration_grid(
    c: &Candidate,
    score: &CandidateScore,
    grid: &BTreeMap<String, Vec<Value>>,
    best_params: &Map<String, Value>,
    with_friction: bool,
) -> BTreeMap<String, Vec<Value>> {
    let mut out = BTreeMap::new();
    out.insert(
        c.param.to_string(),
        recalibration_values(c, score)
            .into_iter()
            .map(Value::from)
            .collect(),
    );
    if with_friction {
        for (axis, values) in grid.iter().filter(|(_, v)| v.len() > 1) {
            let Some(b) = best_params.get(axis).and_then(Value::as_f64) else {
                continue;
            };
            let near: Vec<Value> = values
                .iter()
                .filter(|v| {
                    v.as_f64()
                        .is_some_and(|x| (x - b).abs() <= 1e-12 || is_adjacent(values, b, x))
                })
                .cloned()
                .collect();
            out.insert(axis.clone(), near);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn point(v: Value) -> Map<String, Value> {
        v.as_object().cloned().unwrap_or_default()
    }

    #[test]
    fn neighbours_are_one_step_along_one_axis() {
        let grid: BTreeMap<String, Vec<Value>> = [
            ("mu_p".to_string(), vec![json!(0.3), json!(0.4), json!(0.5)]),
            ("mu_w".to_string(), vec![json!(0.4), json!(0.6)]),
            ("mu_g".to_string(), vec![json!(0.1)]),
        ]
        .into_iter()
        .collect();
        let best = point(json!({"mu_p": 0.4, "mu_w": 0.4, "mu_g": 0.1}));
        let done = vec![
            (
                "up".to_string(),
                point(json!({"mu_p": 0.5, "mu_w": 0.4, "mu_g": 0.1})),
            ),
            (
                "down".to_string(),
                point(json!({"mu_p": 0.3, "mu_w": 0.4, "mu_g": 0.1})),
            ),
            (
                "diag".to_string(),
                point(json!({"mu_p": 0.5, "mu_w": 0.6, "mu_g": 0.1})),
            ),
            (
                "w".to_string(),
                point(json!({"mu_p": 0.4, "mu_w": 0.6, "mu_g": 0.1})),
            ),
            ("self".to_string(), best.clone()),
        ];
        let mut n = friction_neighbours(&grid, &best, &done);
        n.sort_by(|a, b| a.2.cmp(&b.2));
        let ids: Vec<&str> = n.iter().map(|x| x.2.as_str()).collect();
        assert_eq!(ids, ["down", "up", "w"]);
        let up = n.iter().find(|x| x.2 == "up").map(|x| x.1);
        assert!(up.is_some_and(|d| (d - 0.1).abs() < 1e-12));
    }

    #[test]
    fn adjacency_skips_a_step_and_needs_the_best_on_the_axis() {
        let v = [json!(0.5), json!(0.3), json!(0.4), json!(0.4)];
        assert!(is_adjacent(&v, 0.4, 0.3));
        assert!(is_adjacent(&v, 0.4, 0.5));
        assert!(!is_adjacent(&v, 0.3, 0.5));
        assert!(!is_adjacent(&v, 0.35, 0.4));
    }
}
