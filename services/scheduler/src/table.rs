//! A job's cases as one table for pandas and Parquet (issue 20): one row per case with every
//! parameter of its spec, ṁ and its SE, a0…b1 with their SEs, the job's objectives, state,
//! attempts and wall time ([`export::JOB_CASE_COLUMNS`] for the names and kinds).
//!
//! The store keeps a0…b1 but not their standard errors, so the fit is redone from each
//! case's stored profile CSV with [`calib::fit_model`] — bit for bit the fit the worker
//! stored (`worker/tests/it/fit.rs`), as the figures do — and the table takes every fit
//! column from that one fit.

use std::collections::HashMap;

use export::{flatten_json, Cell, Table, JOB_CASE_COLUMNS};
use serde_json::Value;

use crate::{jobs, off_async, Error, Result, Scheduler};

/// The cases table of a job, in grid order (refined cases after the grid's).
pub async fn cases_table(state: &Scheduler, job_id: &str) -> Result<Table> {
    let rows = state.store.job_cases(job_id).await?;
    if rows.is_empty() {
        // Tell "no such job" from "a job without cases" (which cannot be submitted).
        state.store.get_job(job_id).await?;
    }
    let ranks: HashMap<String, i64> = match jobs::ranking_of(state, job_id).await {
        Ok(r) => r
            .entries
            .iter()
            .filter_map(|e| Some((e.case_id.clone(), e.rank? as i64)))
            .collect(),
        Err(_) => HashMap::new(),
    };
    let mut profiles = Vec::with_capacity(rows.len());
    for r in &rows {
        profiles.push(if r.state == wire::CaseState::Done {
            state.store.case_profile_csv(&r.case_id).await?
        } else {
            None
        });
    }
    off_async(move || {
        let mut out = Vec::with_capacity(rows.len());
        for (r, csv) in rows.iter().zip(profiles) {
            let spec: Value = serde_json::from_str(&r.spec_json).unwrap_or(Value::Null);
            let axes: Value = serde_json::from_str(&r.params_json).unwrap_or(Value::Null);
            let objectives: Value = r
                .objectives_json
                .as_deref()
                .and_then(|t| serde_json::from_str(t).ok())
                .unwrap_or(Value::Null);
            let fit = match (csv, jobs::case_spec(&r.spec_json)) {
                (Some(csv), Some(s)) => Some(calib::fit_model(&csv, s.theta_w_deg, s.preset)),
                _ => None,
            };
            let f = |get: fn(&profile::FieldFit) -> f64| {
                Cell::float(fit.as_ref().and_then(|x| x.as_ref().ok()).map(get))
            };
            let obj_f = |k: &str| Cell::float(objectives.get(k).and_then(Value::as_f64));
            let obj_b = |k: &str| Cell::bool(objectives.get(k).and_then(Value::as_bool));
            let mut row: Vec<(String, Cell)> = vec![
                ("case_id".into(), Cell::Text(r.case_id.clone())),
                ("ord".into(), Cell::Int(r.ord)),
                ("round".into(), Cell::Int(r.round)),
                ("refined".into(), Cell::Bool(r.round > 0)),
                ("rank".into(), Cell::int(ranks.get(&r.case_id).copied())),
                ("state".into(), Cell::Text(r.state.as_str().to_string())),
                ("attempts".into(), Cell::Int(r.attempts)),
                ("max_attempts".into(), Cell::Int(r.max_attempts)),
                ("wall_time_s".into(), Cell::float(r.wall_time_s)),
            ];
            // The parameters: the grid axes first, then the rest of the spec.
            let mut params = Vec::new();
            flatten_json("", &axes, &mut params);
            let mut rest = Vec::new();
            flatten_json("", &spec, &mut rest);
            for (k, c) in rest {
                if !params.iter().any(|(p, _)| *p == k) {
                    params.push((k, c));
                }
            }
            for (k, c) in params {
                // A spec key never shadows a result column.
                let name = if JOB_CASE_COLUMNS.iter().any(|(n, _)| *n == k) {
                    format!("spec.{k}")
                } else {
                    k
                };
                row.push((name, c));
            }
            row.extend([
                ("mass_flow_g_s".into(), Cell::float(r.mass_flow_g_s)),
                ("mass_flow_se_g_s".into(), Cell::float(r.mass_flow_se_g_s)),
                ("a0_cm2_s".into(), f(|x| x.a0)),
                ("a0_se_cm2_s".into(), f(|x| x.a0_se)),
                ("a1_cm_s".into(), f(|x| x.a1)),
                ("a1_se_cm_s".into(), f(|x| x.a1_se)),
                ("b0".into(), f(|x| x.b0)),
                ("b0_se".into(), f(|x| x.b0_se)),
                ("b1_per_cm".into(), f(|x| x.b1)),
                ("b1_se_per_cm".into(), f(|x| x.b1_se)),
                ("r2_eq42".into(), f(|x| x.r2_eq42)),
                ("r2_eq43".into(), f(|x| x.r2_eq43)),
                (
                    "fit_error".into(),
                    match &fit {
                        Some(Err(e)) => Cell::Text(e.clone()),
                        _ => Cell::text(r.fit_error.as_deref()),
                    },
                ),
                ("mass_flow_rel_err".into(), Cell::float(r.mass_flow_rel_err)),
                ("within_tolerance".into(), Cell::bool(r.within_tolerance)),
                ("vr_rmse_cm_s".into(), Cell::float(r.vr_rmse_cm_s)),
                ("vr_rel_rmse".into(), Cell::float(r.vr_rel_rmse)),
                ("chi2_per_dof".into(), Cell::float(r.chi2_per_dof)),
                ("chi2_per_dof_se".into(), obj_f("chi2_per_dof_se")),
                ("n_bins".into(), Cell::int(r.n_bins)),
                ("r_min_cm".into(), Cell::float(r.r_min_cm)),
                ("r_max_cm".into(), Cell::float(r.r_max_cm)),
                ("score".into(), Cell::float(r.score)),
                ("steady".into(), obj_b("steady")),
                ("reentry_blocked".into(), obj_b("reentry_blocked")),
                (
                    "field_error".into(),
                    Cell::text(objectives.get("field_error").and_then(Value::as_str)),
                ),
                ("error_kind".into(), Cell::text(r.error_kind.as_deref())),
                ("error".into(), Cell::text(r.error.as_deref())),
                ("started_at_s".into(), Cell::float(r.started_at)),
                ("finished_at_s".into(), Cell::float(r.finished_at)),
            ]);
            out.push(row);
        }
        Table::from_rows(out, JOB_CASE_COLUMNS).map_err(|e| Error::Internal(e.to_string()))
    })
    .await?
}
