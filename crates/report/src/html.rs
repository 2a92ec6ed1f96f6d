//! The static HTML report of a job: one file, figures inline as SVG, the ranking table and the
//! fitted a0…b1 of every case, so it can be mailed or archived and opened anywhere.

use std::fmt::Write;

use calib::Ranking;
use serde::Deserialize;
use serde_json::{Map, Value};

/// The job as `GET /v1/jobs/{id}` shows it (what the report's header needs).
#[derive(Clone, Debug, Deserialize)]
pub struct JobSummary {
    pub id: String,
    #[serde(default)]
    pub name: Option<String>,
    pub state: String,
    #[serde(default)]
    pub preset: String,
    #[serde(default)]
    pub total: i64,
    #[serde(default)]
    pub progress: f64,
    #[serde(default)]
    pub created_at: f64,
}

/// One case as `GET /v1/jobs/{id}/cases` lists it (what the fits table needs).
#[derive(Clone, Debug, Deserialize)]
pub struct CaseFitRow {
    pub case_id: String,
    #[serde(default)]
    pub params: Map<String, Value>,
    pub state: String,
    #[serde(default)]
    pub mass_flow_g_s: Option<f64>,
    #[serde(default)]
    pub a0: Option<f64>,
    #[serde(default)]
    pub a1: Option<f64>,
    #[serde(default)]
    pub b0: Option<f64>,
    #[serde(default)]
    pub b1: Option<f64>,
    #[serde(default)]
    pub fit_error: Option<String>,
}

/// Everything a report shows.
#[derive(Clone, Debug)]
pub struct Report {
    pub job: JobSummary,
    pub ranking: Ranking,
    pub cases: Vec<CaseFitRow>,
    /// a0, a1, b0, b1 of the measured field (the first row of the fits table).
    pub measured_fit: Option<[f64; 4]>,
    /// (title, SVG) in the order shown.
    pub figures: Vec<(String, String)>,
    /// When the report was made (free text, e.g. an RFC 3339 time).
    pub generated: String,
}

/// HTML-escapes text for element content and attribute values.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

fn num(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.digits$}"),
        _ => "–".into(),
    }
}

fn params_label(p: &Map<String, Value>) -> String {
    p.iter()
        .map(|(k, v)| format!("{k} = {v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

const STYLE: &str = "body{font-family:sans-serif;margin:2em auto;max-width:1100px;color:#222}\
table{border-collapse:collapse;margin:1em 0;font-size:13px}\
th,td{border:1px solid #ccc;padding:3px 7px;text-align:right}th{background:#f2f2f2}\
td.l,th.l{text-align:left}tr.ok td{background:#f3fbf3}\
figure{margin:1.5em 0}figcaption{font-size:13px;color:#555}svg{max-width:100%;height:auto}";

/// The report as one self-contained HTML document.
pub fn report_html(r: &Report) -> String {
    let mut h = String::new();
    let title = match &r.job.name {
        Some(n) => format!("{} ({})", n, r.job.id),
        None => format!("job {}", r.job.id),
    };
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <title>hopper-calib report: {t}</title><style>{STYLE}</style></head><body>\n\
         <h1>Calibration report: {t}</h1>\n<p>Preset <b>{preset}</b>, {total} cases, state \
         <b>{state}</b> ({pct:.0} % done). Measured ṁ = {mdot:.1} g/s, tolerance ± {tol:.1} %; \
         fields compared over r ∈ [{r0:.2}, {r1:.2}] cm. Generated {gen}.</p>\n",
        t = escape(&title),
        preset = escape(&r.job.preset),
        total = r.job.total,
        state = escape(&r.job.state),
        pct = 100.0 * r.job.progress,
        mdot = r.ranking.measured_mass_flow_g_s,
        tol = 100.0 * r.ranking.mass_flow_tolerance,
        r0 = r.ranking.r_range_cm.0,
        r1 = r.ranking.r_range_cm.1,
        gen = escape(&r.generated),
    );
    ranking_table(&mut h, &r.ranking);
    fits_table(&mut h, r);
    h.push_str("<h2>Figures</h2>\n");
    for (title, svg) in &r.figures {
        let _ = writeln!(
            h,
            "<figure>{svg}<figcaption>{}</figcaption></figure>",
            escape(title)
        );
    }
    h.push_str("</body></html>\n");
    h
}

fn ranking_table(h: &mut String, r: &Ranking) {
    let _ = write!(
        h,
        "<h2>Ranking</h2>\n<p>{}{}</p>\n<table id=\"ranking\"><tr><th>rank</th>\
         <th class=\"l\">grid point</th><th>ṁ (g/s)</th><th>Δṁ (%)</th><th>v_r RMSE (cm/s)</th>\
         <th>χ²/dof</th><th>score</th><th>a0 (cm²/s)</th><th>a1 (cm/s)</th><th>b0</th>\
         <th>b1 (1/cm)</th><th class=\"l\">notes</th></tr>\n",
        escape(&r.procedure),
        if r.complete {
            ""
        } else {
            " (partial: cases still running)"
        }
    );
    for e in &r.entries {
        let mut notes = Vec::new();
        if e.steady == Some(false) {
            notes.push("unsteady ṁ".to_string());
        }
        if e.reentry_blocked == Some(true) {
            notes.push("re-entry blocked".into());
        }
        for s in [&e.field_error, &e.fit_error, &e.error]
            .into_iter()
            .flatten()
        {
            notes.push(s.clone());
        }
        if e.rank.is_none() {
            notes.push(e.state.to_string());
        }
        let _ = writeln!(
            h,
            "<tr{cls}><td>{}</td><td class=\"l\">{}</td><td>{}</td><td>{}</td>\
             <td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>\
             <td class=\"l\">{}</td></tr>",
            e.rank.map_or("–".into(), |k| k.to_string()),
            escape(&params_label(&e.params)),
            num(e.mass_flow_g_s, 1),
            num(e.mass_flow_rel_err.map(|x| 100.0 * x), 1),
            num(e.vr_rmse_cm_s, 2),
            num(e.chi2_per_dof, 2),
            num(e.score, 2),
            num(e.a0, 1),
            num(e.a1, 2),
            num(e.b0, 3),
            num(e.b1, 4),
            escape(&notes.join("; ")),
            cls = if e.within_tolerance == Some(true) {
                " class=\"ok\""
            } else {
                ""
            },
        );
    }
    h.push_str("</table>\n");
}

fn fits_table(h: &mut String, r: &Report) {
    h.push_str(
        "<h2>Fitted constants (eqs 4.2, 4.3)</h2>\n<table id=\"fits\"><tr><th class=\"l\">case</th>\
         <th class=\"l\">state</th><th>ṁ (g/s)</th><th>a0 (cm²/s)</th><th>a1 (cm/s)</th>\
         <th>b0</th><th>b1 (1/cm)</th><th class=\"l\">note</th></tr>\n",
    );
    if let Some([a0, a1, b0, b1]) = r.measured_fit {
        let _ = writeln!(
            h,
            "<tr><td class=\"l\">measured</td><td class=\"l\">–</td><td>{:.1}</td><td>{a0:.1}</td>\
             <td>{a1:.2}</td><td>{b0:.3}</td><td>{b1:.4}</td><td class=\"l\"></td></tr>",
            r.ranking.measured_mass_flow_g_s
        );
    }
    for c in &r.cases {
        let _ = writeln!(
            h,
            "<tr><td class=\"l\" title=\"{id}\">{}</td><td class=\"l\">{}</td><td>{}</td><td>{}</td>\
             <td>{}</td><td>{}</td><td>{}</td><td class=\"l\">{}</td></tr>",
            escape(&params_label(&c.params)),
            escape(&c.state),
            num(c.mass_flow_g_s, 1),
            num(c.a0, 1),
            num(c.a1, 2),
            num(c.b0, 3),
            num(c.b1, 4),
            escape(c.fit_error.as_deref().unwrap_or("")),
            id = escape(&c.case_id),
        );
    }
    h.push_str("</table>\n");
}

/// Seconds since the Unix epoch as `YYYY-MM-DD HH:MM UTC` (the civil-from-days algorithm of
/// H. Hinnant), so a report says when it was made without a date-time dependency.
pub fn utc_time(secs: f64) -> String {
    let s = secs.max(0.0) as i64;
    let (days, rem) = (s.div_euclid(86_400), s.rem_euclid(86_400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02} UTC",
        rem / 3600,
        (rem % 3600) / 60
    )
}

#[cfg(test)]
mod tests {
    #[test]
    fn utc_time_of_known_instants() {
        assert_eq!(super::utc_time(0.0), "1970-01-01 00:00 UTC");
        assert_eq!(super::utc_time(951_782_400.0), "2000-02-29 00:00 UTC");
        assert_eq!(super::utc_time(1_797_199_260.0), "2026-12-13 22:01 UTC");
    }
}
