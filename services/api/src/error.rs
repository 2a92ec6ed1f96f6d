//! `ApiError`: every failure of a handler as a status and a JSON body naming the field and the
//! reason. 5xx hide their internals.

use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::json;

#[derive(Debug)]
pub struct ApiError {
    pub status: StatusCode,
    pub error: &'static str,
    pub field: Option<String>,
    pub reason: String,
    /// What a 5xx hides from the client: kept for the log and for errors recorded on a job.
    pub detail: Option<String>,
}

impl std::fmt::Display for ApiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let reason = self.detail.as_deref().unwrap_or(&self.reason);
        match &self.field {
            Some(field) => write!(f, "{}: {field}: {reason}", self.error),
            None => write!(f, "{}: {reason}", self.error),
        }
    }
}

impl ApiError {
    pub fn new(
        status: StatusCode,
        error: &'static str,
        field: Option<String>,
        reason: impl Into<String>,
    ) -> Self {
        Self {
            status,
            error,
            field,
            reason: reason.into(),
            detail: None,
        }
    }
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_request",
            Some(field.into()),
            reason,
        )
    }
    pub fn malformed(reason: impl Into<String>) -> Self {
        Self::new(
            StatusCode::BAD_REQUEST,
            "malformed_json",
            Some("body".into()),
            reason,
        )
    }
    /// A query parameter that cannot be read or is out of range: 400 `invalid_query`.
    pub fn bad_query(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::new(
            StatusCode::BAD_REQUEST,
            "invalid_query",
            Some(field.into()),
            reason,
        )
    }
    pub fn not_found(what: impl Into<String>) -> Self {
        Self::new(StatusCode::NOT_FOUND, "not_found", None, what)
    }
    pub fn too_large(limit: usize) -> Self {
        Self::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            "body_too_large",
            Some("body".into()),
            format!("request body exceeds the limit of {limit} bytes"),
        )
    }
    pub fn internal(e: impl std::fmt::Display) -> Self {
        tracing::error!("internal error: {e}");
        let mut err = Self::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal",
            None,
            "internal server error",
        );
        err.detail = Some(e.to_string());
        err
    }
    /// The database cannot take writes (disk full, read-only file, I/O error): the request is
    /// refused whole, nothing stored before is touched, and `/healthz` says the same.
    pub fn storage_unavailable(e: impl std::fmt::Display) -> Self {
        tracing::error!("storage unavailable: {e}");
        let mut err = Self::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "storage_unavailable",
            None,
            "the database cannot be written now (disk full or read-only); retry later",
        );
        err.detail = Some(e.to_string());
        err
    }
}

impl From<store::Error> for ApiError {
    fn from(e: store::Error) -> Self {
        match e {
            store::Error::NotFound(what) => ApiError::not_found(what),
            store::Error::Conflict(what) => {
                ApiError::new(StatusCode::CONFLICT, "conflict", None, what)
            }
            other if other.is_storage_unavailable() => ApiError::storage_unavailable(other),
            other => ApiError::internal(other),
        }
    }
}

impl From<calib::Invalid> for ApiError {
    fn from(e: calib::Invalid) -> Self {
        ApiError::invalid(e.field, e.reason)
    }
}

/// The one place a scheduler failure becomes a status code.
impl From<scheduler::Error> for ApiError {
    fn from(e: scheduler::Error) -> Self {
        use scheduler::Error as E;
        match e {
            E::Invalid { field, reason } => ApiError::invalid(field, reason),
            E::QueueFull { reason } => ApiError::new(
                StatusCode::TOO_MANY_REQUESTS,
                "queue_full",
                Some("grid".into()),
                reason,
            ),
            E::NotFound(what) => ApiError::not_found(what),
            E::NotReady(reason) => ApiError::new(
                StatusCode::CONFLICT,
                "not_ready",
                Some("job".into()),
                reason,
            ),
            E::Undiagnosable { field, reason } => {
                ApiError::new(StatusCode::CONFLICT, "not_diagnosable", Some(field), reason)
            }
            E::DiagnosisFailed(reason) => ApiError::new(
                StatusCode::INTERNAL_SERVER_ERROR,
                "diagnosis_failed",
                None,
                reason,
            ),
            E::Store(e) => e.into(),
            e @ (E::Draw(_) | E::Internal(_)) => ApiError::internal(e),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = json!({"error": self.error, "field": self.field, "reason": self.reason});
        (self.status, Json(body)).into_response()
    }
}

/// Parses a JSON body; errors name the field (a dotted path) and the reason.
pub fn parse_json<T: serde::de::DeserializeOwned>(body: &[u8]) -> Result<T, ApiError> {
    // A valid JSON value that is not an object: say so, rather than serde's "expected struct".
    let first = body.iter().find(|b| !b.is_ascii_whitespace());
    let not_object = first.is_some_and(|b| *b != b'{');
    if not_object && serde_json::from_slice::<serde::de::IgnoredAny>(body).is_ok() {
        return Err(ApiError::invalid("body", "must be a JSON object"));
    }
    let de = &mut serde_json::Deserializer::from_slice(body);
    match serde_path_to_error::deserialize::<_, T>(de) {
        Ok(v) => Ok(v),
        Err(e) => {
            let inner = e.inner();
            match inner.classify() {
                serde_json::error::Category::Syntax
                | serde_json::error::Category::Eof
                | serde_json::error::Category::Io => {
                    Err(ApiError::malformed(format!("malformed JSON: {inner}")))
                }
                serde_json::error::Category::Data => {
                    let mut path = e.path().to_string();
                    let msg = inner.to_string();
                    if path == "." {
                        path = "body".into();
                    }
                    Err(ApiError::invalid(path, msg))
                }
            }
        }
    }
}

/// `axum::extract::Query` whose rejection is the JSON error (400 `invalid_query`, field
/// `query`) rather than axum's plain-text body, so every error of the API has one shape.
pub struct Query<T>(pub T);

impl<T, S> axum::extract::FromRequestParts<S> for Query<T>
where
    T: serde::de::DeserializeOwned,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut axum::http::request::Parts,
        state: &S,
    ) -> Result<Self, Self::Rejection> {
        match axum::extract::Query::<T>::from_request_parts(parts, state).await {
            Ok(axum::extract::Query(v)) => Ok(Query(v)),
            Err(e) => Err(ApiError::bad_query("query", e.body_text())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use scheduler::Error as E;

    /// Every scheduler failure has one status, code and field, and a 5xx hides its detail.
    #[test]
    fn scheduler_errors_map_to_one_status_each() {
        let table: Vec<(E, u16, &str, Option<&str>)> = vec![
            (
                E::invalid("grid.mu_p", "empty"),
                422,
                "invalid_request",
                Some("grid.mu_p"),
            ),
            (
                E::QueueFull {
                    reason: "full".into(),
                },
                429,
                "queue_full",
                Some("grid"),
            ),
            (E::NotFound("job x".into()), 404, "not_found", None),
            (E::NotReady("running".into()), 409, "not_ready", Some("job")),
            (
                E::undiagnosable("measured.profile_csv", "no se"),
                409,
                "not_diagnosable",
                Some("measured.profile_csv"),
            ),
            (
                E::DiagnosisFailed("no probe".into()),
                500,
                "diagnosis_failed",
                None,
            ),
            (
                E::Store(store::Error::Conflict("twice".into())),
                409,
                "conflict",
                None,
            ),
            (
                E::Store(store::Error::NotFound("case y".into())),
                404,
                "not_found",
                None,
            ),
            (E::Internal("secret path".into()), 500, "internal", None),
        ];
        for (e, status, code, field) in table {
            let what = e.to_string();
            let a = ApiError::from(e);
            assert_eq!(a.status.as_u16(), status, "{what}");
            assert_eq!(a.error, code, "{what}");
            assert_eq!(a.field.as_deref(), field, "{what}");
            if status == 500 && code == "internal" {
                assert!(
                    !a.reason.contains("secret"),
                    "{what}: a 5xx hides its detail"
                );
            }
        }
    }
}
