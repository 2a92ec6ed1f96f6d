// The dashboard in a real headless Chromium: start `hopper serve` (the real API and a local
// DEM worker) on a free port over a fresh database, open the dashboard, submit the smoke job
// from its form, watch the progress bar move without a reload, wait for the ranking table and
// the figures, check each figure's drawn points against its metadata, open the best case's
// page, and save screenshots under target/ci-artifacts/. Any failure — Chromium not starting
// included — exits non-zero with the reason.
import { mkdirSync, mkdtempSync, readFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { chromium } from "playwright-core";
import { ROOT, CHROMIUM, startServer, shutDown } from "./server.mjs";

const ARTIFACTS = join(ROOT, "target/ci-artifacts");
const BEDS = join(ROOT, "target/browser-beds");
const JOB_TIMEOUT_MS = Number(process.env.BROWSER_JOB_TIMEOUT_S || 900) * 1000;

const log = (...a) => console.log("[browser]", ...a);
function fail(msg) {
  throw new Error(msg);
}


/** In the page: each loaded figure's marks, counted by the rules of report::verify. */
function countFigures() {
  return [...document.querySelectorAll("#job-figures figure, #case-figures figure")].map((f) => {
    const svg = f.querySelector("svg");
    const meta = svg && svg.querySelector("metadata");
    if (!meta) return { key: f.dataset.figure, ok: false, why: "no svg or metadata" };
    const m = JSON.parse(meta.textContent);
    const same = (el, attr, c) => (el.getAttribute(attr) || "").toUpperCase() === c.toUpperCase();
    for (const s of m.series) {
      let k;
      if (s.mark === "circles") k = [...svg.querySelectorAll("circle")].filter((e) => same(e, "fill", s.color)).length;
      else if (s.mark === "triangles") k = [...svg.querySelectorAll("polygon")].filter((e) => same(e, "fill", s.color)).length;
      else if (s.mark === "line") k = [...svg.querySelectorAll("polyline")].some((e) => same(e, "stroke", s.color) && e.getAttribute("points").trim().split(/\s+/).length === s.n) ? s.n : -1;
      else continue;
      if (k !== s.n) return { key: m.figure, ok: false, why: `${s.label}: ${k} drawn, ${s.n} declared` };
    }
    const points = m.series.filter((s) => s.mark !== "band").reduce((a, s) => a + s.n, 0);
    return { key: m.figure, ok: true, points, note: m.note || null, bytes: svg.outerHTML.length };
  });
}

async function main() {
  mkdirSync(ARTIFACTS, { recursive: true });
  mkdirSync(BEDS, { recursive: true });
  const dir = mkdtempSync(join(tmpdir(), "hopper-browser-"));
  const server = startServer(dir, ["--workers", "1", "--threads", "2", "--bed-dir", BEDS]);
  let browser;
  const t0 = Date.now();
  try {
    const base = await server.url;
    log("API at", base);
    try {
      browser = await chromium.launch({ executablePath: CHROMIUM, args: ["--no-sandbox", "--disable-dev-shm-usage"] });
    } catch (e) {
      fail(`Chromium at ${CHROMIUM} did not start: ${e.message}`);
    }
    log("Chromium", browser.version());
    const page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
    const errors = [];
    page.on("pageerror", (e) => errors.push(e.message));

    await page.goto(`${base}/`);
    await page.waitForSelector("#jobs tbody tr");
    const listLoaded = await page.evaluate(() => window.hopperDashboard.loadedAt);
    await page.waitForFunction(() => window.hopperDashboard.polls >= 2);
    if ((await page.evaluate(() => window.hopperDashboard.loadedAt)) !== listLoaded) fail("the job list reloaded");

    // Submit the smoke job from the form; the page goes to the job.
    await Promise.all([page.waitForURL(/\/jobs\/[0-9a-f]+$/), page.click("#submit-job")]);
    const jobId = page.url().split("/").pop();
    log("job", jobId);
    await page.waitForSelector("#job-progress-bar", { state: "attached" });
    const loadedAt = await page.evaluate(() => window.hopperDashboard.loadedAt);

    // Watch the progress bar until the job is done, without reloading.
    const seen = new Set();
    let state = "";
    const deadline = Date.now() + JOB_TIMEOUT_MS;
    while (Date.now() < deadline) {
      const s = await page.evaluate(() => ({
        progress: document.querySelector("#job-progress-bar").dataset.progress,
        state: (document.querySelector("#job-meta .badge") || {}).textContent || "",
        text: document.querySelector("#job-progress-text").textContent,
      }));
      if (!seen.has(s.progress)) log("progress", s.progress, "|", s.text);
      seen.add(s.progress);
      state = s.state;
      if (["done", "failed", "cancelled"].includes(state)) break;
      await page.waitForTimeout(500);
    }
    if (state !== "done") fail(`job ended ${state || "not at all"} within ${JOB_TIMEOUT_MS / 1000} s`);
    const values = [...seen].map(Number).sort((a, b) => a - b);
    if (values.length < 3) fail(`the progress bar took only ${values.length} values: ${values}`);
    if (values[values.length - 1] !== 1) fail(`progress ended at ${values[values.length - 1]}`);
    const after = await page.evaluate(() => ({ loadedAt: window.hopperDashboard.loadedAt, polls: window.hopperDashboard.polls, navs: performance.getEntriesByType("navigation").length }));
    if (after.loadedAt !== loadedAt || after.navs !== 1) fail("the job page reloaded while it ran");
    log(`progress took ${values.length} values over ${after.polls} polls without a reload`);

    // The ranking table and the figures of the finished job.
    await page.waitForFunction(() => document.querySelectorAll("#ranking tbody tr[data-case]").length === 2);
    const firstRank = await page.textContent("#ranking tbody tr[data-case] td");
    if (firstRank.trim() !== "1") fail(`the ranking's first row has rank ${firstRank}`);
    await page.waitForFunction(() => {
      const all = document.querySelectorAll("#job-figures figure").length;
      return all >= 9 && document.querySelectorAll("#job-figures figure[data-loaded='1']").length === all;
    }, null, { timeout: 60000 });
    // Two cases are too few for the posterior: the panel says why (the API's 409 reason).
    await page.waitForFunction(() => /3 at least/.test(document.querySelector("#posterior").textContent), null, { timeout: 30000 });
    // The last redraw may still be landing: wait for figures that show finished cases.
    await page.waitForFunction(() => {
      const m = document.querySelector("#job-figures figure[data-figure='mass-flow'] metadata");
      return m && JSON.parse(m.textContent).series.some((s) => s.mark === "circles");
    }, null, { timeout: 30000 });
    const figs = await page.evaluate(countFigures);
    for (const f of figs) {
      if (!f.ok) fail(`figure ${f.key}: ${f.why}`);
      log(`figure ${f.key}: ${f.points} points, ${f.bytes} bytes${f.note ? ` (${f.note})` : ""}`);
    }
    const flow = figs.find((f) => f.key === "mass-flow");
    if (!flow || flow.points < 2) fail("figure 22 has no case on it");
    if (!(figs.find((f) => f.key === "vr-theta").points > 0)) fail("figure 23 has no points");
    await page.screenshot({ path: join(ARTIFACTS, "dashboard-job.png"), fullPage: true });

    // The cases table (issue 20): the button downloads the job's cases.csv, a row per case.
    const [download] = await Promise.all([page.waitForEvent("download"), page.click("#cases-download")]);
    const table = readFileSync(await download.path(), "utf8").trim().split("\n");
    if (!table[0].startsWith("case_id,ord,round,refined,rank,state,")) fail(`cases.csv header: ${table[0]}`);
    if (table.length !== 3) fail(`cases.csv has ${table.length - 1} rows, not 2`);
    log(`cases.csv: ${table.length - 1} rows, ${table[0].split(",").length} columns (${download.suggestedFilename()})`);

    // The best case's page: its maps and ṁ(t).
    const best = await page.getAttribute("#ranking tbody tr[data-case]", "data-case");
    await page.goto(`${base}/cases/${best}?job=${jobId}`);
    await page.waitForFunction(() => document.querySelectorAll("#case-figures figure[data-loaded='1']").length === 4, null, { timeout: 60000 });
    for (const f of await page.evaluate(countFigures)) {
      if (!f.ok) fail(`case figure ${f.key}: ${f.why}`);
      log(`case figure ${f.key}: ${f.points} points`);
    }
    // The case's exports: its profile.csv downloads, and the LAMMPS command names the case.
    const [prof] = await Promise.all([page.waitForEvent("download"), page.click("#profile-download")]);
    const head = readFileSync(await prof.path(), "utf8").split("\n")[0];
    if (!head.startsWith("r_cm,theta_deg,vr_cm_s")) fail(`profile.csv header: ${head}`);
    const cmds = await page.textContent("#case-export-cmds");
    if (!cmds.includes(`hopper export lammps --case-id ${best}`)) fail(`export commands: ${cmds}`);
    log(`case exports: profile.csv (${prof.suggestedFilename()}), the LAMMPS command`);
    await page.screenshot({ path: join(ARTIFACTS, "dashboard-case.png"), fullPage: true });
    await page.goto(`${base}/`);
    await page.waitForSelector(`#jobs tbody tr[data-job='${jobId}'] .badge.done`);
    await page.screenshot({ path: join(ARTIFACTS, "dashboard-jobs.png"), fullPage: true });
    if (errors.length) fail(`script errors in the page: ${errors.join("; ")}`);
    log(`ok in ${((Date.now() - t0) / 1000).toFixed(0)} s; screenshots in ${ARTIFACTS}`);
  } finally {
    await shutDown(browser, server, dir);
  }
}

main().catch((e) => {
  console.error("[browser] FAILED:", e.message);
  process.exit(1);
});
