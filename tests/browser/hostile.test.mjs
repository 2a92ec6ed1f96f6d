// Stored XSS (issue 16): every string a user or a worker can store — job name, worker name,
// heartbeat phase, result fields (`particles`), profile CSV, error kind and text — is posted
// with markup that would run script if it reached innerHTML unescaped. Those the API bounds
// refuse (a phase outside its enum, an error kind that is not a key) must be refused (4xx);
// the rest are stored and must show as text. The dashboard's list,
// job, case and diagnosis pages are then opened in headless Chromium; none may execute, and
// the strings must show as text. `hopper serve --workers 0` on loopback: this script is the
// user and the worker.
import { mkdtempSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { chromium } from "playwright-core";
import { CHROMIUM, startServer, shutDown } from "./server.mjs";

const log = (...a) => console.log("[hostile]", ...a);
const fail = (msg) => { throw new Error(msg); };

// Each payload bumps window.__xss if it runs, by a different route into the DOM.
const PAYLOADS = [
  `<img src=x onerror="window.__xss=(window.__xss||0)+1">`,
  `"><svg onload="window.__xss=(window.__xss||0)+1">`,
  `'><script>window.__xss=(window.__xss||0)+1</script>`,
  `</td></tr><iframe srcdoc="<script>parent.__xss=(parent.__xss||0)+1</script>">`,
];
const H = (i) => `h${i} ${PAYLOADS[i % PAYLOADS.length]}`;


async function post(base, path, body) {
  const r = await fetch(base + path, { method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(body) });
  const text = await r.text();
  let json = null;
  try { json = JSON.parse(text); } catch (_) { /* 204 or not JSON */ }
  return { status: r.status, json, text };
}

async function main() {
  const dir = mkdtempSync(join(tmpdir(), "hopper-hostile-"));
  const server = startServer(dir, ["--workers", "0"]);
  let browser;
  try {
    const base = await server.url;
    const health = await (await fetch(base + "/healthz")).json();
    // The user's strings.
    const job = await post(base, "/v1/jobs", { name: H(0), preset: "smoke", grid: { mu_g: [0.1, 0.2, 0.3] } });
    if (job.status !== 201) fail(`job: ${job.status} ${job.text}`);
    const jobId = job.json.id;
    // The worker's strings: a done case with hostile result fields, a failed one, a running one.
    const stored = [];
    const lease = async (i) => {
      const l = await post(base, "/v1/worker/lease", { worker: H(i) });
      if (l.status !== 200) fail(`lease: ${l.status} ${l.text}`);
      const hb = await post(base, `/v1/worker/cases/${l.json.case_id}/heartbeat`, { lease_token: l.json.lease_token, progress: 0.5, phase: H(i + 1) });
      if (hb.status !== 422) fail(`a hostile phase must be refused: ${hb.status} ${hb.text}`);
      const hb2 = await post(base, `/v1/worker/cases/${l.json.case_id}/heartbeat`, { lease_token: l.json.lease_token, progress: 0.5, phase: "warmup" });
      stored.push(`heartbeat ${hb2.status}`);
      return l.json;
    };
    const a = await lease(1);
    const done = await post(base, `/v1/worker/cases/${a.case_id}/result`, {
      lease_token: a.lease_token, outcome: "done", profile_csv: H(2), fit_error: H(3),
      result: { mass_flow_g_s: 228.0, mass_flow_se_g_s: 1.0, wall_time_s: 1.0, particles: H(0), preset: H(1), simulator_version: health.simulator_version },
    });
    stored.push(`done ${done.status}`);
    const b = await lease(2);
    const badKind = await post(base, `/v1/worker/cases/${b.case_id}/result`, {
      lease_token: b.lease_token, outcome: "failed", error_kind: H(3), error: H(0), permanent: true,
    });
    if (badKind.status !== 422) fail(`a hostile error kind must be refused: ${badKind.status} ${badKind.text}`);
    const failed = await post(base, `/v1/worker/cases/${b.case_id}/result`, {
      lease_token: b.lease_token, outcome: "failed", error_kind: "hostile_test", error: H(0), permanent: true,
    });
    stored.push(`failed ${failed.status}`);
    const c = await lease(3);
    log("stored:", stored.join(", "));

    try {
      browser = await chromium.launch({ executablePath: CHROMIUM, args: ["--no-sandbox", "--disable-dev-shm-usage"] });
    } catch (e) {
      fail(`Chromium at ${CHROMIUM} did not start: ${e.message}`);
    }
    const page = await browser.newPage();
    const dialogs = [];
    page.on("dialog", (d) => { dialogs.push(d.message()); d.dismiss(); });
    const pages = [`/`, `/jobs/${jobId}`, `/cases/${a.case_id}?job=${jobId}`, `/cases/${b.case_id}?job=${jobId}`, `/cases/${c.case_id}`];
    let shown = 0;
    for (const p of pages) {
      await page.goto(base + p);
      // A finished case's page polls once; the others keep polling.
      await page.waitForFunction(() => window.hopperDashboard && window.hopperDashboard.polls >= 1, null, { timeout: 30000 });
      await page.waitForTimeout(2500);
      const r = await page.evaluate(() => ({ xss: window.__xss || 0, frames: document.querySelectorAll("iframe, script:not([src])").length, text: document.body.innerText }));
      if (r.xss || r.frames) fail(`${p}: hostile markup ran (xss ${r.xss}, injected frames/scripts ${r.frames})`);
      const visible = PAYLOADS.filter((s) => r.text.includes(s.slice(0, 12))).length;
      shown += visible;
      log(`${p}: nothing ran; ${visible} payload(s) shown as text`);
    }
    if (dialogs.length) fail(`dialogs opened: ${dialogs.join("; ")}`);
    if (shown === 0) fail("no hostile string was shown at all: the test did not reach the pages");
    log("ok");
  } finally {
    await shutDown(browser, server, dir);
  }
}

main().catch((e) => {
  console.error("[hostile] FAILED:", e.message);
  process.exit(1);
});
