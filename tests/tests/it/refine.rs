//! Refinement and the posterior end to end (issue 19): a smoke grid through the real API and
//! worker processes, a refinement round proposed, run, stored and ranked, the posterior route,
//! and the same job again reusing every case, refined ones included.
#![allow(clippy::unwrap_used)]
#![allow(clippy::await_holding_lock)]

use serde_json::{json, Value};

use crate::common::{
    dem_lock, done, get, post_job, spawn_app, spawn_worker_with, wait_job, Reaper,
};

/// A 2 × 2 smoke grid over μg and μp, refined by up to 2 cases in rounds of 2; measured ṁ near
/// what the smoke hopper gives (≈ 98 g/s), so that stage ṁ can be met.
fn refine_job() -> Value {
    json!({"preset": "smoke",
           "grid": {"mu_g": [0.10, 0.20], "mu_p": [0.4, 0.6], "mu_w": [0.4]},
           "overrides": {"warmup_s": 0.15, "measure_s": 0.2},
           "measured": {"dataset": "gs15-d25-smooth", "mass_flow_g_s": 100},
           "refine": {"budget": 2, "batch": 2}})
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_refined_smoke_grid_is_proposed_run_ranked_and_has_a_posterior() {
    let _g = dem_lock();
    let dir = tempfile::tempdir().unwrap();
    let server = spawn_app(&dir.path().join("hopper.db"), api::Config::default()).await;
    let base = server.url();
    let _w = Reaper(vec![
        spawn_worker_with(&base, 1, Some("r1")),
        spawn_worker_with(&base, 1, Some("r2")),
    ]);
    let c = reqwest::Client::new();
    let sub = post_job(&c, &base, &refine_job()).await;
    assert_eq!(sub["cases"], 4);
    let id = sub["id"].as_str().unwrap().to_string();
    let job = wait_job(&c, &base, &id, 900, done).await;

    let ranking = get(&c, &format!("{base}/v1/jobs/{id}/ranking")).await;
    let entries = ranking["entries"].as_array().unwrap();
    let refined: Vec<&Value> = entries.iter().filter(|e| e["refined"] == true).collect();
    let end = &ranking["refinement"];
    eprintln!("refinement: {end}");
    for e in entries {
        eprintln!(
            "rank {} round {} mu_g {} mu_p {} mdot {} chi2/dof {}",
            e["rank"], e["round"], e["mu_g"], e["mu_p"], e["mass_flow_g_s"], e["chi2_per_dof"]
        );
    }
    assert!(
        !refined.is_empty(),
        "no refined case: the grid's 4 cases leave the surrogates unsure, so a round is due"
    );
    assert!(refined.len() <= 2, "budget of 2: {}", refined.len());
    assert_eq!(end["cases"], refined.len());
    assert_eq!(job["total"], 4 + refined.len());
    for e in &refined {
        assert_eq!(e["round"], 1);
        assert!(e["rank"].is_number(), "a refined case is ranked: {e}");
        let (g, p) = (e["mu_g"].as_f64().unwrap(), e["mu_p"].as_f64().unwrap());
        assert!(
            (0.10..=0.20).contains(&g) && (0.4..=0.6).contains(&p),
            "{e}"
        );
        assert_eq!(e["mu_w"], 0.4, "the held axis keeps its value");
        let grid_point = [0.10, 0.20].contains(&g) && [0.4, 0.6].contains(&p);
        assert!(!grid_point, "a refined case is not a grid point: {e}");
    }

    let post = get(&c, &format!("{base}/v1/jobs/{id}/posterior")).await;
    assert_eq!(post["parameters"], json!(["mu_g", "mu_p"]));
    assert_eq!(post["held"], json!(["mu_w"]));
    assert_eq!(post["refined_cases"], refined.len());
    let m = post["posterior"]["marginals"].as_array().unwrap();
    assert_eq!(m.len(), 2);
    for x in m {
        let (lo, hi) = (
            x["ci95"][0].as_f64().unwrap(),
            x["ci95"][1].as_f64().unwrap(),
        );
        let (l68, h68) = (
            x["ci68"][0].as_f64().unwrap(),
            x["ci68"][1].as_f64().unwrap(),
        );
        assert!(lo <= l68 && l68 <= h68 && h68 <= hi, "{x}");
        assert!(lo >= x["prior"][0].as_f64().unwrap() && hi <= x["prior"][1].as_f64().unwrap());
    }
    assert_eq!(
        post["convergence"].as_array().unwrap().len(),
        4 + refined.len()
    );
    assert!(post["posterior"]["samples"].as_array().unwrap().len() > 100);

    // The same job again: the grid is stored, the round it proposes is the same cases
    // (a function of the stored ones), so it too is reused and the job is done at once.
    let again = post_job(&c, &base, &refine_job()).await;
    let id2 = again["id"].as_str().unwrap();
    let j2 = wait_job(&c, &base, id2, 30, done).await;
    assert_eq!(j2["total"], job["total"]);
    let r2 = get(&c, &format!("{base}/v1/jobs/{id2}/ranking")).await;
    let ids = |r: &Value| {
        let mut v: Vec<String> = r["entries"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["case_id"].as_str().unwrap().to_string())
            .collect();
        v.sort();
        v
    };
    assert_eq!(ids(&r2), ids(&ranking));

    // Not enough cases for a posterior: 409 naming why.
    let small = post_job(
        &c,
        &base,
        &json!({"preset": "smoke", "grid": {"mu_g": [0.10, 0.20], "mu_p": [0.4], "mu_w": [0.4]},
                "overrides": {"warmup_s": 0.15, "measure_s": 0.2}}),
    )
    .await;
    let r = c
        .get(format!(
            "{base}/v1/jobs/{}/posterior",
            small["id"].as_str().unwrap()
        ))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 409);
    let body: Value = r.json().await.unwrap();
    assert!(body.to_string().contains("3 at least"), "{body}");
    server.shutdown().await;
}
