//! The dashboard: one HTML shell for `/`, `/jobs/{id}` and `/cases/{id}`, a small script and
//! a stylesheet, compiled into the binary. The pages hold no data and need no token: the
//! script reads everything from the JSON API and the SVG figure routes (with the user's bearer
//! token when one is set), so it follows the same access rules as any other client.

use axum::http::header;
use axum::response::{Html, IntoResponse, Response};
use std::sync::OnceLock;

const PAGE: &str = include_str!("../assets/dashboard.html");
const SCRIPT: &str = include_str!("../assets/dashboard.js");
const STYLE: &str = include_str!("../assets/dashboard.css");

/// The same shell for every page: the script picks the view from the path.
pub(crate) async fn page() -> Html<&'static str> {
    Html(PAGE)
}

pub(crate) async fn script() -> Response {
    (
        [(header::CONTENT_TYPE, "text/javascript; charset=utf-8")],
        script_text(),
    )
        .into_response()
}

/// The script with the figure registry written in: `[key, title]` pairs of
/// `report::JOB_FIGURES` and `report::CASE_FIGURES`, so the dashboard lists exactly the
/// figures the API draws.
fn script_text() -> &'static str {
    static TEXT: OnceLock<String> = OnceLock::new();
    TEXT.get_or_init(|| {
        let list = |figures: &[report::FigureInfo]| {
            let pairs: Vec<[&str; 2]> = figures.iter().map(|f| [f.key, f.title]).collect();
            serde_json::to_string(&pairs).expect("string pairs serialise")
        };
        SCRIPT
            .replacen("/*JOB_FIGURES*/[]", &list(&report::JOB_FIGURES), 1)
            .replacen("/*CASE_FIGURES*/[]", &list(&report::CASE_FIGURES), 1)
    })
}

pub(crate) async fn style() -> Response {
    ([(header::CONTENT_TYPE, "text/css; charset=utf-8")], STYLE).into_response()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The served script lists every registered figure, and no placeholder is left.
    #[test]
    fn the_script_lists_the_registered_figures() {
        let text = script_text();
        assert!(!text.contains("/*JOB_FIGURES*/") && !text.contains("/*CASE_FIGURES*/"));
        for f in report::JOB_FIGURES.iter().chain(&report::CASE_FIGURES) {
            assert!(
                text.contains(&format!("[\"{}\",", f.key)),
                "{} missing",
                f.key
            );
        }
    }
}
