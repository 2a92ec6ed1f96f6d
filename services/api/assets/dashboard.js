// The dashboard: reads the JSON API and the SVG figure routes, polls while work runs and
// updates the page in place (no reload, no plotting library: the server draws the figures).
"use strict";

// The figure lists come from the server's registry (`report::JOB_FIGURES`, `CASE_FIGURES`),
// written in where the placeholders stand when the script is served.
const JOB_FIGURES = /*JOB_FIGURES*/[];
const CASE_FIGURES = /*CASE_FIGURES*/[];
const SMOKE_JOB = {
  name: "smoke",
  preset: "smoke",
  grid: { mu_g: [0.1, 0.2], mu_p: [0.4], mu_w: [0.4] },
  overrides: { warmup_s: 0.15, measure_s: 0.2 },
  measured: { dataset: "gs15-d25-smooth", mass_flow_g_s: 229 },
};
const PAGE = 25;

// What tests read: when this page was loaded and how often it has polled since.
window.hopperDashboard = { loadedAt: Date.now(), polls: 0 };

const $ = (sel) => document.querySelector(sel);
const app = $("#app");

function esc(v) {
  return String(v ?? "").replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]);
}
function num(v, d) {
  return typeof v === "number" && isFinite(v) ? v.toFixed(d) : "–";
}
function duration(s) {
  if (typeof s !== "number" || !isFinite(s)) return "–";
  s = Math.round(s);
  if (s < 60) return `${s} s`;
  if (s < 3600) return `${Math.floor(s / 60)} min ${s % 60} s`;
  return `${Math.floor(s / 3600)} h ${Math.floor((s % 3600) / 60)} min`;
}
function when(t) {
  return t ? new Date(t * 1000).toLocaleString() : "–";
}
function badge(state) {
  return `<span class="badge ${esc(state)}">${esc(state)}</span>`;
}
function bar(fraction, id, wide) {
  const f = typeof fraction === "number" && isFinite(fraction) ? Math.max(0, Math.min(1, fraction)) : 0;
  return `<span class="progress${wide ? " wide" : ""}"><span class="bar"${id ? ` id="${esc(id)}"` : ""} data-progress="${f.toFixed(4)}" style="width:${(100 * f).toFixed(1)}%"></span></span>`;
}
function params(p) {
  return Object.entries(p || {}).map(([k, v]) => `${esc(k)} = ${esc(v)}`).join(", ");
}

// A token given once in the fragment (#token=…) is kept in this browser and removed from the
// address bar. The fragment never leaves the browser: no request line, proxy or server log
// sees it. (?token=… still works, but that reaches the server's access path.)
(function takeToken() {
  const u = new URL(location.href);
  const h = new URLSearchParams(u.hash.replace(/^#/, ""));
  const t = h.get("token") ?? u.searchParams.get("token");
  if (t !== null) {
    localStorage.setItem("hopperToken", t);
    u.searchParams.delete("token");
    h.delete("token");
    const rest = h.toString();
    history.replaceState(null, "", u.pathname + u.search + (rest ? "#" + rest : ""));
  }
})();

function showTokenPrompt(reason) {
  $("#token-box").innerHTML = `<span class="error">${esc(reason)}</span> <input id="token-input" placeholder="bearer token" size="24"> <button id="token-save">use</button>`;
  $("#token-save").onclick = () => {
    localStorage.setItem("hopperToken", $("#token-input").value.trim());
    location.reload();
  };
}

function authHeaders() {
  const token = localStorage.getItem("hopperToken");
  return token ? { Authorization: `Bearer ${token}` } : {};
}

async function api(path, opts = {}) {
  const headers = Object.assign({}, opts.headers || {}, authHeaders());
  const r = await fetch(path, Object.assign({}, opts, { headers }));
  if (r.status === 401 || r.status === 403) showTokenPrompt(`HTTP ${r.status}: a valid user token is needed`);
  if (!r.ok) {
    let reason = `HTTP ${r.status}`;
    try {
      const e = await r.json();
      reason = `${e.error}${e.field ? ` (${e.field})` : ""}: ${e.reason}`;
    } catch (_) { /* not JSON */ }
    throw new Error(reason);
  }
  return r;
}
const getJson = async (path) => (await api(path)).json();

// Runs `fn` now and then every `ms` until it returns false; errors are shown, polling goes on.
function poll(ms, fn, errorEl) {
  const tick = async () => {
    let again = true;
    try {
      again = (await fn()) !== false;
      if (errorEl) errorEl.textContent = "";
    } catch (e) {
      if (errorEl) errorEl.textContent = e.message;
    }
    window.hopperDashboard.polls += 1;
    if (again) setTimeout(tick, ms);
  };
  tick();
}

function finished(state) {
  return state === "done" || state === "failed" || state === "cancelled";
}

// ---- the job list -------------------------------------------------------------------------

function jobsView() {
  let offset = 0;
  app.innerHTML = `
    <h1>Calibration jobs</h1>
    <p class="error" id="jobs-error"></p>
    <table id="jobs"><thead><tr><th class="l">job</th><th class="l">preset</th><th class="l">state</th>
      <th class="l">progress</th><th>cases done</th><th>ETA</th><th class="l">created</th></tr></thead><tbody></tbody></table>
    <div class="pager"><button id="jobs-prev">‹ newer</button><button id="jobs-next">older ›</button><span id="jobs-range"></span></div>
    <details id="submit" open><summary>Submit a job</summary>
      <p class="muted">A job as JSON (see the README); this one is the tiny smoke grid.</p>
      <textarea id="job-json">${esc(JSON.stringify(SMOKE_JOB, null, 2))}</textarea><br>
      <button id="submit-job">Submit</button> <span class="error" id="submit-error"></span>
    </details>`;
  let total = 0;
  const load = async () => {
    const page = await getJson(`/v1/jobs?limit=${PAGE}&offset=${offset}`);
    total = page.total;
    $("#jobs tbody").innerHTML = page.jobs.map((j) => `
      <tr data-job="${esc(j.id)}"><td class="l"><a href="/jobs/${esc(j.id)}">${esc(j.name || j.id.slice(0, 12))}</a></td>
      <td class="l">${esc(j.preset)}</td><td class="l">${badge(j.state)}</td>
      <td class="l">${bar(j.progress)} ${num(100 * j.progress, 0)} %</td>
      <td>${esc(j.counts.done)} / ${esc(j.total)}${j.counts.failed ? ` (${esc(j.counts.failed)} failed)` : ""}</td>
      <td>${finished(j.state) ? "–" : duration(j.eta_s)}</td><td class="l">${esc(when(j.created_at))}</td></tr>`).join("")
      || `<tr><td class="l" colspan="7">no job yet</td></tr>`;
    $("#jobs-range").textContent = total ? `jobs ${offset + 1}–${offset + page.jobs.length} of ${total}` : "";
    $("#jobs-prev").disabled = offset === 0;
    $("#jobs-next").disabled = offset + PAGE >= total;
  };
  $("#jobs-prev").onclick = () => { offset = Math.max(0, offset - PAGE); load(); };
  $("#jobs-next").onclick = () => { offset += PAGE; load(); };
  $("#submit-job").onclick = async () => {
    $("#submit-error").textContent = "";
    try {
      const body = JSON.parse($("#job-json").value);
      const r = await api("/v1/jobs", { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
      const job = await r.json();
      location.href = `/jobs/${encodeURIComponent(job.id)}`;
    } catch (e) {
      $("#submit-error").textContent = e.message;
    }
  };
  poll(2000, load, $("#jobs-error"));
}

// ---- one job ------------------------------------------------------------------------------

function rankingRows(entries) {
  return entries.map((e) => {
    const notes = [];
    if (e.refined === true) notes.push(`refined, round ${e.round}`);
    if (e.steady === false) notes.push("unsteady ṁ");
    if (e.reentry_blocked === true) notes.push("re-entry blocked");
    for (const k of ["field_error", "fit_error", "error"]) if (e[k]) notes.push(e[k]);
    if (e.rank == null) notes.push(e.state);
    return `<tr class="${e.within_tolerance === true ? "ok" : ""}" data-case="${esc(e.case_id)}">
      <td>${esc(e.rank ?? "–")}</td><td class="l">${params(e.params)}</td>
      <td>${num(e.mass_flow_g_s, 1)}</td><td>${num(e.mass_flow_rel_err == null ? null : 100 * e.mass_flow_rel_err, 1)}</td>
      <td>${num(e.vr_rmse_cm_s, 2)}</td><td>${num(e.chi2_per_dof, 2)}</td><td>${num(e.score, 2)}</td>
      <td>${num(e.a0, 1)}</td><td>${num(e.a1, 2)}</td><td>${num(e.b0, 3)}</td><td>${num(e.b1, 4)}</td>
      <td class="l">${esc(notes.join("; "))}</td></tr>`;
  }).join("");
}

function figureGrid(list, id) {
  return `<div class="figures" id="${id}">${list.map(([k, t]) =>
    `<figure data-figure="${k}"><div class="svg"><p class="muted">loading…</p></div><figcaption>${esc(t)}</figcaption></figure>`).join("")}</div>`;
}

// Fetches each figure and puts its SVG inline (so it inherits the page and tests can read it).
async function loadFigures(root, urlOf) {
  await Promise.all([...root.querySelectorAll("figure")].map(async (f) => {
    const box = f.querySelector(".svg");
    try {
      box.innerHTML = await (await api(urlOf(f.dataset.figure))).text();
      f.dataset.loaded = "1";
    } catch (e) {
      box.innerHTML = `<p class="muted">${esc(e.message)}</p>`;
    }
  }));
}

function jobView(id) {
  let offset = 0;
  let seenFinished = -1;
  let last = null;
  app.innerHTML = `
    <h1 id="job-title">Job ${esc(id)}</h1>
    <p id="job-meta" class="muted"></p>
    <p>${bar(0, "job-progress-bar", true)}</p>
    <p id="job-progress-text"></p>
    <p class="error" id="job-error"></p>
    <p><button id="report-download">Download the HTML report</button> <button id="cases-download">Download the cases table (CSV)</button> <button id="job-cancel">Cancel the job</button></p>
    <h2>Ranking</h2>
    <p class="muted" id="ranking-procedure"></p>
    <table id="ranking"><thead><tr><th>rank</th><th class="l">grid point</th><th>ṁ (g/s)</th><th>Δṁ (%)</th>
      <th>v_r RMSE (cm/s)</th><th>χ²/dof</th><th>score</th><th>a0 (cm²/s)</th><th>a1 (cm/s)</th><th>b0</th><th>b1 (1/cm)</th><th class="l">notes</th></tr></thead>
      <tbody><tr><td class="l" colspan="14">no case has finished yet</td></tr></tbody></table>
    <h2>Cases</h2>
    <table id="cases"><thead><tr><th>#</th><th class="l">grid point</th><th class="l">state</th><th class="l">progress</th><th class="l">phase</th>
      <th>attempts</th><th>ṁ (g/s)</th><th>a0</th><th>a1</th><th>b0</th><th>b1</th><th>wall (s)</th></tr></thead><tbody></tbody></table>
    <div class="pager"><button id="cases-prev">‹ previous</button><button id="cases-next">next ›</button><span id="cases-range"></span></div>
    <h2>Parameters beyond the grid</h2>
    <p class="muted">The posterior through Gaussian-process surrogates of ṁ and the field (uniform prior on the grid's box);
      its corner plot and the surrogates are among the figures below.</p>
    <div id="posterior"><p class="muted">Needs three cases with results.</p></div>
    <h2>Figures</h2>
    <p class="muted">Drawn on the server from the stored results; redrawn as cases finish.</p>
    ${figureGrid(JOB_FIGURES, "job-figures")}
    <h2>Diagnosis: what the best case still gets wrong</h2>
    <div id="diagnosis"><p class="muted">Available when the job is done.</p></div>`;

  // The posterior panel: per parameter its mean and credible intervals, the directions the
  // data do not pin, the cases inside the 95 % region; 409 until three cases have results.
  const loadPosterior = async () => {
    const el = $("#posterior");
    const r = await fetch(`/v1/jobs/${encodeURIComponent(id)}/posterior`, { headers: authHeaders() });
    if (r.status === 409) {
      const b = await r.json();
      el.innerHTML = `<p class="muted">${esc(b.reason || "not yet")}</p>`;
      return;
    }
    if (!r.ok) throw new Error(`posterior: HTTP ${r.status}`);
    const p = await r.json();
    const m = p.posterior.marginals.map((x) => `<tr data-param="${esc(x.name)}"><td class="l">${esc(x.name)}</td>
      <td>${num(x.mean, 4)}</td><td>${num(x.sd, 4)}</td><td>[${num(x.ci68[0], 4)}, ${num(x.ci68[1], 4)}]</td>
      <td>[${num(x.ci95[0], 4)}, ${num(x.ci95[1], 4)}]</td><td>[${num(x.prior[0], 3)}, ${num(x.prior[1], 3)}]</td></tr>`).join("");
    const d = p.posterior.directions.map((x) => `<li>${esc(x.label)}: ${esc(x.verdict)} (posterior SD ${num(x.sd_ratio, 2)} of the prior's)</li>`).join("");
    const inside = p.cases.filter((c) => c.inside_95).map((c) => `${params(c.params)}${c.refined ? " (refined)" : ""}`);
    el.innerHTML = `<table id="posterior-table"><thead><tr><th class="l">parameter</th><th>mean</th><th>SD</th><th>68 %</th><th>95 %</th><th>box</th></tr></thead>
      <tbody>${m}</tbody></table>
      <p>Directions, least pinned first:</p><ul id="posterior-directions">${d}</ul>
      <p id="posterior-inside">${inside.length} case(s) inside the 95 % region (${esc(p.grid_cases_inside_95)} of the grid, ${esc(p.refined_cases)} refined case(s) in the job): ${inside.join("; ")}</p>`;
  };

  // The closing-the-loop panel: start a diagnosis, follow it, show the answer, the candidate
  // table and the residual map before and after adding the effect.
  let diagShown = null;
  const loadDiagnosis = async (jobState) => {
    const el = $("#diagnosis");
    const r = await fetch(`/v1/jobs/${encodeURIComponent(id)}/diagnosis`, { headers: authHeaders() });
    if (r.status === 404) {
      if (jobState === "done" && diagShown !== "start") {
        diagShown = "start";
        el.innerHTML = `<p><button id="diagnose">Diagnose this job</button>
          <span class="muted">probes each missing effect around the best case, then recalibrates with the one the residual points to</span></p>`;
        $("#diagnose").onclick = async () => {
          $("#diagnose").disabled = true;
          await api(`/v1/jobs/${encodeURIComponent(id)}/diagnosis`, { method: "POST", headers: { "content-type": "application/json" }, body: "{}" });
          diagShown = null;
        };
      }
      return false;
    }
    if (!r.ok) throw new Error(`diagnosis: HTTP ${r.status}`);
    const d = await r.json();
    const key = `${d.id}:${d.state}:${d.cases_finished}`;
    if (key === diagShown) return d.state === "done" || d.state === "failed";
    diagShown = key;
    if (d.state !== "done") {
      el.innerHTML = `<p id="diagnosis-state">${badge(d.state)} ${esc(d.cases_finished)} of ${esc(d.cases_total)} probe and recalibration cases finished
        ${d.error ? `<span class="error">${esc(d.error)}</span>` : ""}</p>`;
      return d.state === "failed";
    }
    const rows = (d.candidates || []).map((c) => `<tr data-effect="${esc(c.effect)}"><td class="l">${esc(c.effect)}</td><td class="l">${esc(c.param)}</td>
      <td>${num(c.probe_value, 3)}</td><td>${num(c.delta_chi2, 1)}</td><td>${num(100 * c.explained_fraction, 0)} %</td><td>${num(c.delta_bic, 1)}</td>
      <td>${typeof c.p_value_adjusted === "number" && c.p_value_adjusted < 1e-3 ? esc(c.p_value_adjusted.toExponential(1)) : num(c.p_value_adjusted, 3)}</td><td>${num(c.estimate, 4)}</td>
      <td>${num(c.chi2_dof_recalibrated, 2)}</td><td class="l">${esc(c.why)}</td></tr>`).join("");
    const figs = [["before", id, d.before && d.before.case_id]];
    if (d.after && d.recalibration_job_id) figs.push(["after", d.recalibration_job_id, d.after.case_id]);
    el.innerHTML = `<p id="diagnosis-effect" data-effect="${esc(d.effect)}"><strong>${esc(d.effect)}</strong>
      ${d.parameter ? `(${esc(d.parameter.param)} = ${num(d.parameter.value, 4)} ${esc(d.parameter.unit)})` : ""} · v_r χ²/dof
      ${num(d.chi2_dof_before, 2)} → ${d.chi2_dof_after == null ? "–" : num(d.chi2_dof_after, 2)}</p>
      <p>${esc(d.conclusion)}</p>
      <table id="candidates"><thead><tr><th class="l">candidate</th><th class="l">parameter</th><th>probe</th><th>Δχ²</th><th>explains</th>
        <th>ΔBIC</th><th>p (adj.)</th><th>estimate</th><th>recal. χ²/dof</th><th class="l">verdict</th></tr></thead><tbody>${rows}</tbody></table>
      <div class="figures" id="diagnosis-figures">${figs.map(([k]) =>
        `<figure data-figure="residual-${k}"><div class="svg"><p class="muted">loading…</p></div><figcaption>Residual map ${k} adding the effect</figcaption></figure>`).join("")}</div>`;
    await Promise.all(figs.map(async ([k, job, c]) => {
      const box = el.querySelector(`figure[data-figure="residual-${k}"] .svg`);
      box.innerHTML = await (await api(`/v1/jobs/${encodeURIComponent(job)}/figures/residual.svg?case=${encodeURIComponent(c)}`)).text();
    }));
    return true;
  };

  const loadCases = async () => {
    const page = await getJson(`/v1/jobs/${encodeURIComponent(id)}/cases?limit=${PAGE}&offset=${offset}`);
    $("#cases tbody").innerHTML = page.cases.map((c) => `
      <tr data-case="${esc(c.case_id)}" data-state="${esc(c.state)}"><td>${esc(Number(c.ord) + 1)}</td>
      <td class="l"><a href="/cases/${esc(c.case_id)}?job=${esc(id)}">${params(c.params)}</a></td>
      <td class="l">${badge(c.state)}</td><td class="l">${bar(c.state === "done" ? 1 : c.progress)} ${num(100 * (c.state === "done" ? 1 : c.progress || 0), 0)} %</td>
      <td class="l">${esc(c.phase || "")}</td><td>${esc(c.attempts)} / ${esc(c.max_attempts)}</td><td>${num(c.mass_flow_g_s, 1)}</td>
      <td>${num(c.a0, 1)}</td><td>${num(c.a1, 2)}</td><td>${num(c.b0, 3)}</td><td>${num(c.b1, 4)}</td><td>${num(c.wall_time_s, 0)}</td></tr>`).join("");
    $("#cases-range").textContent = `cases ${page.total ? offset + 1 : 0}–${offset + page.cases.length} of ${page.total}`;
    $("#cases-prev").disabled = offset === 0;
    $("#cases-next").disabled = offset + PAGE >= page.total;
  };
  $("#cases-prev").onclick = () => { offset = Math.max(0, offset - PAGE); loadCases(); };
  $("#cases-next").onclick = () => { offset += PAGE; loadCases(); };

  const loadRanking = async () => {
    const r = await getJson(`/v1/jobs/${encodeURIComponent(id)}/ranking?limit=50`);
    $("#ranking-procedure").textContent = `${r.procedure}${r.complete ? "" : " (partial)"}; r ∈ [${num(r.r_range_cm[0], 2)}, ${num(r.r_range_cm[1], 2)}] cm`;
    if (r.entries.some((e) => e.rank != null)) $("#ranking tbody").innerHTML = rankingRows(r.entries);
  };

  $("#report-download").onclick = () => downloadRoute(`/v1/jobs/${encodeURIComponent(id)}/report`, `hopper-report-${id}.html`);
  // Every case with its parameters, ṁ, a0…b1 with SEs and objectives, for pandas (issue 20).
  $("#cases-download").onclick = () => downloadRoute(`/v1/jobs/${encodeURIComponent(id)}/cases.csv`, `${id}-cases.csv`);
  $("#job-cancel").onclick = async () => {
    await api(`/v1/jobs/${encodeURIComponent(id)}/cancel`, { method: "POST" });
  };

  poll(1000, async () => {
    const j = await getJson(`/v1/jobs/${encodeURIComponent(id)}`);
    $("#job-title").textContent = `Job ${j.name || j.id}`;
    $("#job-meta").innerHTML = `${badge(j.state)} preset ${esc(j.preset)} · ${esc(j.total)} cases · created ${esc(when(j.created_at))} · id ${esc(j.id)}`;
    const b = $("#job-progress-bar");
    b.style.width = `${(100 * j.progress).toFixed(1)}%`;
    b.dataset.progress = j.progress.toFixed(4);
    const c = j.counts;
    $("#job-progress-text").textContent = `${num(100 * j.progress, 1)} % · ${c.done} done, ${c.running} running, ${c.queued} queued` +
      `${c.failed ? `, ${c.failed} failed` : ""}${c.cancelled ? `, ${c.cancelled} cancelled` : ""}` +
      (finished(j.state) ? "" : ` · ETA ${duration(j.eta_s)}`);
    $("#job-cancel").disabled = finished(j.state);
    await loadCases();
    // Ranking and figures change only when a case finishes (or the job does).
    const nFinished = c.done + c.failed + (finished(j.state) ? 1 : 0);
    if (nFinished !== seenFinished) {
      seenFinished = nFinished;
      await loadRanking();
      await loadPosterior();
      await loadFigures($("#job-figures"), (k) => `/v1/jobs/${encodeURIComponent(id)}/figures/${k}.svg?v=${nFinished}`);
    }
    const stop = finished(j.state) && last !== null && finished(last);
    last = j.state;
    const diagDone = await loadDiagnosis(j.state);
    return !(stop && diagDone);
  }, $("#job-error"));
}

// ---- downloads ------------------------------------------------------------------------------

/** Saves `blob` as a file named `name` (the browser's download). */
function download(blob, name) {
  const a = document.createElement("a");
  a.href = URL.createObjectURL(blob);
  a.download = name;
  a.click();
}

/** Fetches an API route with the token and saves the answer as `name`. */
async function downloadRoute(path, name) {
  download(await (await api(path)).blob(), name);
}

// ---- one case -----------------------------------------------------------------------------

function caseView(id) {
  const job = new URL(location.href).searchParams.get("job");
  const q = job ? `?job=${encodeURIComponent(job)}` : "";
  const vsMeasured = job ? JOB_FIGURES.filter(([k]) => ["vr-theta", "vr-x2", "residual"].includes(k)) : [];
  app.innerHTML = `
    <h1 id="case-title">Case ${esc(id.slice(0, 16))}…</h1>
    <p>${job ? `<a href="/jobs/${esc(job)}">← back to the job</a>` : ""}</p>
    <p id="case-meta" class="muted"></p>
    <p class="error" id="case-error"></p>
    <h2>Maps and ṁ(t)</h2>
    ${figureGrid(CASE_FIGURES, "case-figures")}
    ${vsMeasured.length ? `<h2>This case against the measurement</h2>${figureGrid(vsMeasured, "case-vs-measured")}` : ""}
    <h2>Exports</h2>
    <p><button id="profile-download">Download profile.csv</button> <button id="spec-download">Download the case spec (JSON)</button>${job ? ` <button id="job-cases-download">Download the job's cases table (CSV)</button>` : ""}</p>
    <pre id="case-export-cmds" class="muted"></pre>`;
  // Exports (issue 20): the field in the project's CSV, the spec (for `hopper simulate
  // spec.json --snapshots S`), and the command that writes this case as a LAMMPS deck.
  const short = id.slice(0, 12);
  $("#profile-download").onclick = () => downloadRoute(`/v1/cases/${encodeURIComponent(id)}/profile`, `profile-${short}.csv`);
  $("#spec-download").onclick = async () => {
    const c = await getJson(`/v1/cases/${encodeURIComponent(id)}?view=summary`);
    download(new Blob([JSON.stringify(c.spec, null, 1)], { type: "application/json" }), `spec-${short}.json`);
  };
  if (job) $("#job-cases-download").onclick = () => downloadRoute(`/v1/jobs/${encodeURIComponent(job)}/cases.csv`, `${job}-cases.csv`);
  $("#case-export-cmds").textContent =
    `hopper export lammps --case-id ${id} --api ${location.origin} --out lammps-${short}/   # a LAMMPS deck of this case\n` +
    `hopper simulate spec-${short}.json --snapshots 0.05 --out run-${short}/   # particle snapshots (ParaView, OVITO)`;
  let drawn = false;
  poll(2000, async () => {
    const c = await getJson(`/v1/cases/${encodeURIComponent(id)}?view=summary`);
    const s = c.spec || {};
    const r = c.result || {};
    $("#case-title").textContent = `Case μg = ${num(s.mu_g, 2)}, μp = ${num(s.mu_p, 2)}, μw = ${num(s.mu_w, 2)}`;
    $("#case-meta").innerHTML = `${badge(c.state)} preset ${esc(s.preset)} · ṁ = ${num(r.mass_flow_g_s, 1)} ± ${num(r.mass_flow_se_g_s, 1)} g/s` +
      ` · ${r.mass_flow && r.mass_flow.steady === false ? "unsteady ṁ" : "steady ṁ"}` +
      ` · a0 = ${num(c.a0, 1)}, a1 = ${num(c.a1, 2)}, b0 = ${num(c.b0, 3)}, b1 = ${num(c.b1, 4)}` +
      ` · ${esc(r.particles ?? "–")} beads · wall ${num(r.wall_time_s, 0)} s${c.error ? ` · ${esc(c.error_kind)}: ${esc(c.error)}` : ""}`;
    if (c.state === "done" && !drawn) {
      drawn = true;
      await loadFigures($("#case-figures"), (k) => `/v1/cases/${encodeURIComponent(id)}/figures/${k}.svg${q}`);
      if (vsMeasured.length) {
        await loadFigures($("#case-vs-measured"), (k) => `/v1/jobs/${encodeURIComponent(job)}/figures/${k}.svg?case=${encodeURIComponent(id)}`);
      }
    }
    return !(c.state === "done" || c.state === "failed");
  }, $("#case-error"));
}

// ---- routing ------------------------------------------------------------------------------

(function route() {
  const m = location.pathname.match(/^\/(jobs|cases)\/([^/]+)\/?$/);
  if (m && m[1] === "jobs") jobView(decodeURIComponent(m[2]));
  else if (m && m[1] === "cases") caseView(decodeURIComponent(m[2]));
  else jobsView();
})();
