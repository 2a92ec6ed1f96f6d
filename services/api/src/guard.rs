//! Request guards in front of every route, before the token check (issue 16, item 4):
//!
//! - **JSON only.** A request with a body must say `application/json`. A browser on another
//!   site can send a "simple" cross-origin POST (no preflight) only as `text/plain`, a form
//!   or `multipart/form-data`; refusing those — with or without a body — means no page can
//!   make a visitor's browser create, cancel or diagnose a job.
//! - **Same origin.** A state-changing request whose `Origin` (or `Sec-Fetch-Site`) says it
//!   comes from another site is refused.
//! - **Host.** A server bound to loopback answers only to loopback host names: a page on
//!   `evil.example` whose name is re-pointed at 127.0.0.1 (DNS rebinding) is turned away.
//!
//! Every refusal is a JSON error naming the header.

use axum::extract::{Request, State};
use axum::http::{header, HeaderMap, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use crate::{ApiError, SharedState};

pub async fn guard(State(s): State<SharedState>, req: Request, next: Next) -> Response {
    match check(req.method(), req.headers(), s.config.loopback_hosts_only) {
        Ok(()) => next.run(req).await,
        Err(e) => e.into_response(),
    }
}

fn check(method: &Method, h: &HeaderMap, loopback_only: bool) -> Result<(), ApiError> {
    let host = h.get(header::HOST).and_then(|v| v.to_str().ok());
    if loopback_only {
        if let Some(host) = host {
            if !is_loopback_host(host) {
                return Err(ApiError::new(
                    StatusCode::MISDIRECTED_REQUEST,
                    "bad_host",
                    Some("host".into()),
                    format!(
                        "this server listens on loopback and answers only to localhost, \
                         127.0.0.1 or [::1], not {:?}",
                        crate::bounds::clip(host, 80)
                    ),
                ));
            }
        }
    }
    if matches!(*method, Method::GET | Method::HEAD | Method::OPTIONS) {
        return Ok(());
    }
    if h.get("sec-fetch-site")
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.eq_ignore_ascii_case("cross-site"))
    {
        return Err(cross_origin("sec-fetch-site", "cross-site"));
    }
    if let Some(origin) = h.get(header::ORIGIN).and_then(|v| v.to_str().ok()) {
        let origin_host = origin.split_once("://").map_or(origin, |(_, rest)| rest);
        if host.is_none_or(|host| !origin_host.eq_ignore_ascii_case(host)) {
            return Err(cross_origin("origin", origin));
        }
    }
    let ct = h.get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok());
    let has_body = h
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|n| n.trim() != "0")
        || h.contains_key(header::TRANSFER_ENCODING);
    let media = ct.map(|c| {
        c.split(';')
            .next()
            .unwrap_or("")
            .trim()
            .to_ascii_lowercase()
    });
    let json = media
        .as_deref()
        .is_some_and(|m| m == "application/json" || m.ends_with("+json"));
    let form_like = media.as_deref().is_some_and(|m| {
        m == "text/plain" || m == "application/x-www-form-urlencoded" || m == "multipart/form-data"
    });
    if (has_body && !json) || form_like {
        return Err(ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported_media_type",
            Some("content-type".into()),
            format!(
                "must be application/json, got {}",
                ct.map_or("none".to_string(), |c| format!(
                    "{:?}",
                    crate::bounds::clip(c, 80)
                ))
            ),
        ));
    }
    Ok(())
}

fn cross_origin(header: &str, value: &str) -> ApiError {
    ApiError::new(
        StatusCode::FORBIDDEN,
        "cross_origin",
        Some(header.into()),
        format!(
            "a request from another site ({:?}) may not change anything here",
            crate::bounds::clip(value, 80)
        ),
    )
}

/// `localhost`, `*.localhost`, a loopback IPv4 or `[::1]`, with or without a port.
fn is_loopback_host(host: &str) -> bool {
    let name = if let Some(rest) = host.strip_prefix('[') {
        rest.split(']').next().unwrap_or("")
    } else {
        host.rsplit_once(':').map_or(host, |(n, port)| {
            if port.bytes().all(|b| b.is_ascii_digit()) {
                n
            } else {
                host
            }
        })
    };
    let name = name.trim_end_matches('.').to_ascii_lowercase();
    name == "localhost"
        || name.ends_with(".localhost")
        || name
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_host_names() {
        for ok in [
            "localhost",
            "localhost:8080",
            "127.0.0.1:1",
            "127.3.2.1",
            "[::1]:80",
            "a.localhost",
        ] {
            assert!(is_loopback_host(ok), "{ok}");
        }
        for bad in [
            "evil.example",
            "evil.example:8080",
            "10.0.0.1:80",
            "localhost.evil.example",
            "[::2]",
        ] {
            assert!(!is_loopback_host(bad), "{bad}");
        }
    }
}
