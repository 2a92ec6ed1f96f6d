//! The dashboard: one HTML shell for `/`, `/jobs/{id}` and `/cases/{id}`, a small script and
//! a stylesheet, compiled into the binary. The pages hold no data and need no token: the
//! script reads everything from the JSON API and the SVG figure routes (with the user's bearer
//! token when one is set), so it follows the same access rules as any other client.

use axum::http::header;
use axum::response::{Html, IntoResponse, Response};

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
        SCRIPT,
    )
        .into_response()
}

pub(crate) async fn style() -> Response {
    ([(header::CONTENT_TYPE, "text/css; charset=utf-8")], STYLE).into_response()
}
