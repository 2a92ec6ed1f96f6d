//! The dashboard and the figures over HTTP against a real server on a random port: the pages
//! and assets, every SVG route parsed and its points counted against the stored results, the
//! report, the pages of jobs and cases, and the token rules. Results are posted by a stand-in
//! worker (`e2e::post_fake_results`), so no DEM runs here; the browser test in `.ci/run` runs
//! a real smoke job.
#![allow(clippy::unwrap_used)]

use std::time::Instant;

use crate::common::spawn_app;
use report::Mark;
use serde_json::{json, Value};
use testkit::{check, svgs_in};

/// Six quick cases: μg × μw, on the bundled data.
fn quick_job() -> Value {
    json!({"name": "dashboard test", "preset": "quick",
           "grid": {"mu_g": [0.10, 0.15, 0.20], "mu_p": [0.4], "mu_w": [0.4, 0.5]},
           "measured": {"dataset": "gs15-d25-smooth", "mass_flow_g_s": 229}})
}

async fn text(c: &reqwest::Client, url: &str) -> (u16, String, String) {
    let r = c.get(url).send().await.unwrap();
    let status = r.status().as_u16();
    let ct = r
        .headers()
        .get("content-type")
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_string();
    (status, ct, r.text().await.unwrap())
}

async fn json(c: &reqwest::Client, url: &str) -> Value {
    let (status, _, body) = text(c, url).await;
    assert_eq!(status, 200, "{url}: {body}");
    serde_json::from_str(&body).unwrap()
}

async fn svg(c: &reqwest::Client, url: &str) -> (String, report::FigureMeta) {
    let (status, ct, body) = text(c, url).await;
    assert_eq!(status, 200, "{url}: {body}");
    assert_eq!(ct, "image/svg+xml", "{url}");
    let meta = check(&body).unwrap_or_else(|e| panic!("{url}: {e}"));
    (body, meta)
}

fn count(meta: &report::FigureMeta, mark: Mark) -> usize {
    meta.series
        .iter()
        .filter(|s| s.mark == mark)
        .map(|s| s.n)
        .sum()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dashboard_pages_figures_and_report() {
    let dir = tempfile::tempdir().unwrap();
    let server = spawn_app(&dir.path().join("hopper.db"), api::Config::default()).await;
    let base = server.url();
    let c = reqwest::Client::new();

    for page in ["/", "/jobs/abc", "/cases/abc"] {
        let (status, ct, body) = text(&c, &format!("{base}{page}")).await;
        assert_eq!(status, 200, "{page}");
        assert!(ct.starts_with("text/html"), "{page}: {ct}");
        assert!(body.contains("/assets/dashboard.js"));
    }
    let (status, ct, js) = text(&c, &format!("{base}/assets/dashboard.js")).await;
    assert_eq!((status, ct.starts_with("text/javascript")), (200, true));
    assert!(js.contains("/v1/jobs/"), "the script reads the API");

    let r = c
        .post(format!("{base}/v1/jobs"))
        .json(&quick_job())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let id = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();

    // Before any result: figures that say so, no series.
    let (_, meta) = svg(&c, &format!("{base}/v1/jobs/{id}/figures/mass-flow.svg")).await;
    assert_eq!(meta.note.as_deref(), Some("no case has finished yet"));
    let (_, meta) = svg(&c, &format!("{base}/v1/jobs/{id}/figures/residual.svg")).await;
    assert!(meta.series.is_empty());

    // ṁ falls with μg and μw; the best-matching field is the k = 2 case (scale 1.0).
    let b = base.clone();
    let ids = tokio::task::spawn_blocking(move || {
        e2e::post_fake_results(
            &b,
            None,
            |k| 0.94 + 0.03 * k as f64,
            |k| 250.0 - 6.0 * k as f64,
        )
    })
    .await
    .unwrap()
    .unwrap();
    assert_eq!(ids.len(), 6);
    let job: Value = json(&c, &format!("{base}/v1/jobs/{id}")).await;
    assert_eq!(job["state"], "done");

    let measured = profile::datasets::gs15_d25_smooth().unwrap();
    let mut sizes = Vec::new();
    let t0 = Instant::now();
    for f in report::JOB_FIGURES {
        let (body, meta) = svg(&c, &format!("{base}/v1/jobs/{id}/figures/{}.svg", f.key)).await;
        sizes.push((f.key, body.len()));
        match f.key {
            "mass-flow" => {
                // One line per μg (μp is fixed), a marker per case.
                assert_eq!(count(&meta, Mark::Circles), 6);
                assert_eq!(
                    meta.series
                        .iter()
                        .filter(|s| s.mark == Mark::Circles)
                        .count(),
                    3
                );
            }
            "vr-theta" => {
                assert_eq!(
                    meta.series.iter().filter(|s| s.mark == Mark::Line).count(),
                    5
                );
                assert!(count(&meta, Mark::Circles) >= 5 * 9);
            }
            "vr-x2" => assert_eq!(
                count(&meta, Mark::Circles),
                count(&meta, Mark::Triangles),
                "the model has the measured bins"
            ),
            "vr0-r" | "f-r" => assert!(count(&meta, Mark::Triangles) >= 3),
            "residual" => {
                let (lo, hi) = hopper::Preset::Quick.resolved_r_cm();
                let expected = measured
                    .bins()
                    .iter()
                    .filter(|b| b.r_cm >= lo && b.r_cm <= hi)
                    .count();
                assert_eq!(count(&meta, Mark::Cells), expected);
            }
            // The box is μg × μw (μp has one value): one pair panel, two marginals.
            "posterior" => {
                assert_eq!(meta.note, None, "{meta:?}");
                assert_eq!(count(&meta, Mark::Line), 2 * 48, "two 24-bin marginals");
                let grid = meta.series.iter().find(|s| s.label == "grid cases");
                assert_eq!(grid.map(|s| s.n), Some(6), "{meta:?}");
            }
            "surrogate" => assert_eq!(
                count(&meta, Mark::Cells),
                calib::PAIR_MAP_N * calib::PAIR_MAP_N
            ),
            "convergence" => {
                let dm = meta.series.iter().find(|s| s.label == "smallest ṁ error");
                assert_eq!(dm.map(|s| s.n), Some(6), "{meta:?}");
            }
            _ => unreachable!(),
        }
    }
    let job_figures_ms = t0.elapsed().as_millis();
    let ranking: Value = json(&c, &format!("{base}/v1/jobs/{id}/ranking?limit=2")).await;
    assert_eq!(ranking["entries"].as_array().unwrap().len(), 2);
    let best = ranking["entries"][0]["case_id"]
        .as_str()
        .unwrap()
        .to_string();
    assert_eq!(best, ids[2], "the unscaled field ranks first");
    for f in report::CASE_FIGURES {
        let url = format!("{base}/v1/cases/{best}/figures/{}.svg?job={id}", f.key);
        let (body, meta) = svg(&c, &url).await;
        sizes.push((f.key, body.len()));
        if f.key == "mass-flow-t" {
            assert_eq!(count(&meta, Mark::Line), 30 + 2, "ṁ(t) and the measured ṁ");
        } else {
            assert!(count(&meta, Mark::Cells) > 100, "{}", f.key);
        }
    }
    // Another case of the job instead of the best one.
    let (_, meta) = svg(
        &c,
        &format!("{base}/v1/jobs/{id}/figures/vr-theta.svg?case={}", ids[0]),
    )
    .await;
    assert!(meta.series[0].label.contains("r ="));
    for (url, status) in [
        (format!("/v1/jobs/{id}/figures/nope.svg"), 404),
        (format!("/v1/jobs/{id}/figures/mass-flow"), 404),
        (format!("/v1/jobs/{id}/figures/vr-theta.svg?case=zz"), 404),
        ("/v1/jobs/zz/figures/mass-flow.svg".to_string(), 404),
        ("/v1/cases/zz/figures/vy.svg".to_string(), 404),
    ] {
        assert_eq!(text(&c, &format!("{base}{url}")).await.0, status, "{url}");
    }

    // Pages: cases and jobs.
    let page: Value = json(&c, &format!("{base}/v1/jobs/{id}/cases?limit=4&offset=4")).await;
    assert_eq!(page["total"], 6);
    assert_eq!(page["cases"].as_array().unwrap().len(), 2);
    assert_eq!(page["cases"][0]["ord"], 4);
    let jobs: Value = json(&c, &format!("{base}/v1/jobs?limit=1&offset=0")).await;
    assert_eq!(jobs["total"], 1);
    assert_eq!(jobs["jobs"][0]["progress"], 1.0);
    assert_eq!(jobs["jobs"][0]["counts"]["done"], 6);

    // The case page's summary leaves the bulky arrays out.
    let full = text(&c, &format!("{base}/v1/cases/{best}")).await.2;
    let summary = text(&c, &format!("{base}/v1/cases/{best}?view=summary"))
        .await
        .2;
    let v: Value = serde_json::from_str(&summary).unwrap();
    assert!(v["result"]["mass_flow_g_s"].is_number());
    assert!(v["result"].get("maps").is_none());
    assert!(
        summary.len() * 4 < full.len(),
        "{} vs {}",
        summary.len(),
        full.len()
    );

    // The report: every figure inline and valid, the tables.
    let (status, ct, html) = text(&c, &format!("{base}/v1/jobs/{id}/report")).await;
    assert_eq!(status, 200);
    assert!(ct.starts_with("text/html"));
    let inline = svgs_in(&html);
    assert_eq!(
        inline.len(),
        report::JOB_FIGURES.len() + report::CASE_FIGURES.len()
    );
    for s in inline {
        check(s).unwrap();
    }
    assert!(html.contains("id=\"ranking\"") && html.contains("id=\"fits\""));
    eprintln!(
        "figure sizes (bytes): {sizes:?}; six job figures in {job_figures_ms} ms; report {} bytes",
        html.len()
    );
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pages_are_open_but_data_and_figures_need_the_token() {
    let dir = tempfile::tempdir().unwrap();
    let server = spawn_app(
        &dir.path().join("hopper.db"),
        api::Config {
            user_token: Some("u".into()),
            ..Default::default()
        },
    )
    .await;
    let base = server.url();
    let c = reqwest::Client::new();
    assert_eq!(text(&c, &format!("{base}/")).await.0, 200);
    assert_eq!(
        text(&c, &format!("{base}/assets/dashboard.css")).await.0,
        200
    );
    for url in [
        "/v1/jobs",
        "/v1/jobs/x/figures/mass-flow.svg",
        "/v1/jobs/x/report",
    ] {
        assert_eq!(text(&c, &format!("{base}{url}")).await.0, 401, "{url}");
    }
    let r = c
        .get(format!("{base}/v1/jobs"))
        .bearer_auth("u")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    server.shutdown().await;
}
