//! Bounds on what a worker's request may store: every string a worker sends ends up in the
//! database and on the dashboard, so each has a length cap and, where the OpenAPI document
//! gives one, a value set. Requests past a bound get a 422 naming the field.

use wire::{HeartbeatRequest, LeaseRequest, Placement};

use crate::ApiError;

/// Largest body of a lease, heartbeat or release request (bytes): they carry a name, a token
/// and a placement, never data.
pub const SMALL_BODY_LIMIT: usize = 16 << 10;
/// Longest worker name, host name and Slurm job id.
pub const MAX_NAME: usize = 128;
/// Longest lease token (ours are 32 hex digits).
pub const MAX_TOKEN: usize = 128;
/// Longest failure message kept; longer ones are cut (with a mark), not refused, so a
/// worker's real failure is never lost to its length.
pub const MAX_ERROR: usize = 4096;
/// The phases a heartbeat may report (the run's own, in order).
pub const PHASES: &[&str] = &["filling", "warmup", "measuring"];

fn string(field: &str, v: &str, max: usize) -> Result<(), ApiError> {
    // Characters, as JSON Schema's maxLength counts them (`openapi.yaml` gives the same
    // number): at most 4 bytes each, so the stored size stays bounded.
    let n = v.chars().count();
    if n > max {
        return Err(ApiError::invalid(
            field,
            format!("must be at most {max} characters, got {n}"),
        ));
    }
    if v.chars().any(char::is_control) {
        return Err(ApiError::invalid(
            field,
            "must not contain control characters",
        ));
    }
    Ok(())
}

pub fn token(v: &str) -> Result<(), ApiError> {
    if v.is_empty() {
        return Err(ApiError::invalid("lease_token", "must not be empty"));
    }
    string("lease_token", v, MAX_TOKEN)
}

pub fn placement(p: Option<&Placement>) -> Result<(), ApiError> {
    let Some(p) = p else { return Ok(()) };
    if let Some(h) = &p.host {
        string("placement.host", h, MAX_NAME)?;
    }
    if let Some(j) = &p.slurm_job_id {
        string("placement.slurm_job_id", j, MAX_NAME)?;
    }
    if let Some(t) = p.slurm_array_task_id {
        if t < 0 {
            return Err(ApiError::invalid(
                "placement.slurm_array_task_id",
                format!("must be ≥ 0, got {t}"),
            ));
        }
    }
    Ok(())
}

pub fn lease(r: &LeaseRequest) -> Result<(), ApiError> {
    if r.worker.is_empty() {
        return Err(ApiError::invalid("worker", "must not be empty"));
    }
    string("worker", &r.worker, MAX_NAME)?;
    if let Some(j) = &r.job_id {
        string("job_id", j, MAX_NAME)?;
    }
    if let Some(t) = r.time_left_s {
        if !t.is_finite() {
            return Err(ApiError::invalid(
                "time_left_s",
                format!("must be a number, got {t}"),
            ));
        }
    }
    placement(r.placement.as_ref())
}

pub fn heartbeat(r: &HeartbeatRequest) -> Result<(), ApiError> {
    token(&r.lease_token)?;
    if let Some(p) = r.progress {
        if !(0.0..=1.0).contains(&p) {
            return Err(ApiError::invalid(
                "progress",
                format!("must be in [0, 1], got {p}"),
            ));
        }
    }
    if let Some(ph) = &r.phase {
        if !PHASES.contains(&ph.as_str()) {
            return Err(ApiError::invalid(
                "phase",
                format!(
                    "must be one of {}, got {:?}",
                    PHASES.join(", "),
                    clip(ph, 40)
                ),
            ));
        }
    }
    placement(r.placement.as_ref())
}

/// A failure's stable key: lowercase letters, digits and `_`, at most 64.
pub fn error_kind(k: &str) -> Result<(), ApiError> {
    let ok = !k.is_empty()
        && k.len() <= 64
        && k.bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_');
    if ok {
        Ok(())
    } else {
        Err(ApiError::invalid(
            "error_kind",
            format!("must be 1–64 of a-z, 0-9 and _, got {:?}", clip(k, 40)),
        ))
    }
}

/// `s` cut to at most `max` bytes at a character boundary, marked when cut.
pub fn clip(s: &str, max: usize) -> String {
    if s.len() <= max {
        return s.to_string();
    }
    let mut end = max;
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}… ({} bytes cut)", &s[..end], s.len() - end)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_keeps_short_strings_and_cuts_at_a_char_boundary() {
        assert_eq!(clip("abc", 3), "abc");
        let cut = clip("ééé", 3);
        assert!(cut.starts_with("é…"), "{cut}");
        assert!(cut.ends_with("(4 bytes cut)"), "{cut}");
    }

    #[test]
    fn error_kinds_are_keys() {
        assert!(error_kind("non_finite").is_ok());
        for bad in ["", "Non", "a b", "<img>", &"x".repeat(65)] {
            assert_eq!(
                error_kind(bad).expect_err(bad).field.as_deref(),
                Some("error_kind")
            );
        }
    }
}
