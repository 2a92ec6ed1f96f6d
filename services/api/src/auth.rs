//! Who may call which routes: the user token (jobs, results, figures) and the worker token
//! (lease, heartbeat, result). Closed by default where it matters: a server that listens
//! beyond loopback needs both tokens unless it was started with an explicit, logged
//! `insecure_no_auth`; and a server with one token never leaves the other family open.
//!
//! | configured tokens | user routes | worker routes |
//! |---|---|---|
//! | none (loopback, or `insecure_no_auth`) | open | open |
//! | user only | user token | user token (the server's own workers get a fresh worker token) |
//! | worker only | closed (403) | worker token |
//! | both | user token | worker or user token |
//!
//! Tokens are compared as SHA-256 digests in constant time (`subtle`), so neither the
//! comparison's time nor an early exit tells a caller how much of a guess was right.

use std::net::SocketAddr;

use axum::http::{header, HeaderMap, StatusCode};
use sha2::{Digest, Sha256};
use subtle::ConstantTimeEq;

use crate::{ApiError, Config};

/// Why a server refuses to start with its address and tokens.
#[derive(Debug, thiserror::Error)]
pub enum ExposureError {
    #[error(
        "refusing to listen on {addr} without {missing}: anyone who can reach it could create, \
         delete and forge jobs. Set HOPPER_USER_TOKEN and HOPPER_WORKER_TOKEN (or --user-token \
         and --worker-token), bind 127.0.0.1, or pass --insecure-no-auth on a network you trust"
    )]
    MissingTokens { addr: SocketAddr, missing: String },
}

/// Checks that a server bound to `addr` is not open to the network: a non-loopback address
/// needs both tokens, unless `insecure_no_auth` is set (and then it is logged loudly).
pub fn check_exposure(addr: SocketAddr, config: &Config) -> Result<(), ExposureError> {
    if addr.ip().is_loopback() {
        return Ok(());
    }
    let missing: Vec<&str> = [
        ("a user token", config.user_token.is_none()),
        ("a worker token", config.worker_token.is_none()),
    ]
    .into_iter()
    .filter_map(|(what, absent)| absent.then_some(what))
    .collect();
    if missing.is_empty() {
        return Ok(());
    }
    if config.insecure_no_auth {
        tracing::warn!(
            %addr,
            missing = %missing.join(" and "),
            "INSECURE: listening beyond loopback without tokens (--insecure-no-auth): anyone \
             who reaches this address can create, delete and forge jobs"
        );
        return Ok(());
    }
    Err(ExposureError::MissingTokens {
        addr,
        missing: missing.join(" and "),
    })
}

/// A fresh random token (256 bits, hex) for the server's own workers.
pub fn fresh_token() -> String {
    use rand::RngCore;
    let mut bytes = [0u8; 32];
    rand::rngs::OsRng.fill_bytes(&mut bytes);
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn digest(s: &str) -> [u8; 32] {
    Sha256::digest(s.as_bytes()).into()
}

/// Whether `presented` equals `expected`, in time that does not depend on where they differ.
fn same(presented: &str, expected: &str) -> bool {
    digest(presented).ct_eq(&digest(expected)).into()
}

/// The token of an `Authorization: Bearer …` header; the scheme is case-insensitive
/// (RFC 7235 §2.1).
fn bearer(headers: &HeaderMap) -> Option<&str> {
    let value = headers.get(header::AUTHORIZATION)?.to_str().ok()?.trim();
    let (scheme, token) = value.split_once(char::is_whitespace)?;
    scheme
        .eq_ignore_ascii_case("bearer")
        .then(|| token.trim())
        .filter(|t| !t.is_empty())
}

fn unauthorized() -> ApiError {
    ApiError::new(
        StatusCode::UNAUTHORIZED,
        "unauthorized",
        Some("authorization".into()),
        "a bearer token is required",
    )
}

fn forbidden(reason: &str) -> ApiError {
    ApiError::new(
        StatusCode::FORBIDDEN,
        "forbidden",
        Some("authorization".into()),
        reason,
    )
}

/// The user routes: the user token, or nothing when the server has no token at all.
pub fn check_user(headers: &HeaderMap, config: &Config) -> Result<(), ApiError> {
    match (&config.user_token, &config.worker_token) {
        (None, None) => Ok(()),
        (None, Some(_)) => Err(forbidden(
            "user routes are closed: this server has a worker token but no user token \
             (set HOPPER_USER_TOKEN)",
        )),
        (Some(user), _) => match bearer(headers) {
            None => Err(unauthorized()),
            Some(t) if same(t, user) => Ok(()),
            Some(_) => Err(forbidden("this token may not use this route")),
        },
    }
}

/// The worker routes: the worker token or the user token, or nothing when the server has no
/// token at all.
pub fn check_worker(headers: &HeaderMap, config: &Config) -> Result<(), ApiError> {
    let accepted: Vec<&String> = [&config.worker_token, &config.user_token]
        .into_iter()
        .flatten()
        .collect();
    if accepted.is_empty() {
        return Ok(());
    }
    match bearer(headers) {
        None => Err(unauthorized()),
        // Every accepted token is compared, so the time does not say which one matched.
        Some(t) if accepted.iter().fold(false, |any, a| any | same(t, a)) => Ok(()),
        Some(_) => Err(forbidden("this token may not use this route")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn headers(auth: &str) -> HeaderMap {
        let mut h = HeaderMap::new();
        h.insert(header::AUTHORIZATION, auth.parse().expect("header"));
        h
    }

    #[test]
    fn bearer_scheme_is_case_insensitive_and_needs_a_token() {
        for (value, token) in [
            ("Bearer abc", Some("abc")),
            ("bearer abc", Some("abc")),
            ("BEARER  abc ", Some("abc")),
            ("Basic abc", None),
            ("Bearer", None),
            ("Bearerabc", None),
        ] {
            assert_eq!(bearer(&headers(value)), token, "{value:?}");
        }
    }

    #[test]
    fn loopback_may_be_open_the_network_may_not() {
        let open = Config::default();
        let lan: SocketAddr = "0.0.0.0:8080".parse().expect("addr");
        let local: SocketAddr = "127.0.0.1:8080".parse().expect("addr");
        assert!(check_exposure(local, &open).is_ok());
        let e = check_exposure(lan, &open).expect_err("open on the network");
        assert!(
            e.to_string().contains("a user token and a worker token"),
            "{e}"
        );
        let one = Config {
            user_token: Some("u".into()),
            ..Default::default()
        };
        let e = check_exposure(lan, &one).expect_err("one token only");
        assert!(e.to_string().contains("without a worker token"), "{e}");
        let both = Config {
            user_token: Some("u".into()),
            worker_token: Some("w".into()),
            ..Default::default()
        };
        assert!(check_exposure(lan, &both).is_ok());
        let insecure = Config {
            insecure_no_auth: true,
            ..Default::default()
        };
        assert!(check_exposure(lan, &insecure).is_ok());
    }

    #[test]
    fn fresh_tokens_are_long_and_differ() {
        let (a, b) = (fresh_token(), fresh_token());
        assert_eq!(a.len(), 64);
        assert_ne!(a, b);
    }
}
