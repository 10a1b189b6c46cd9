//! What every HTTP route shares: the error answer, JSON answers, the body reader with its
//! size limit, the count of failed requests, and the reading of request fields and
//! observations.
//!
//! Every route answers an error with its status and `{"error": WHY, "field": NAME}`, the
//! field only where one is to blame (`seats[1]`, `obs.board`); an unknown agent on
//! `POST /matches` also lists the `known` ones. Routes read bodies with [`read_body`], which refuses
//! bodies over the route's limit with a 413 before reading them, and routes that take JSON
//! bodies with [`read_json`], which also refuses (415) any other `Content-Type`.
//!
//! Request bodies of `/act`, `/act/batch` and the agent-protocol routes are split into
//! their fields' raw JSON by [`scan`], a hand-written splitter, rather than deserialized
//! into serde structs of `&RawValue` fields. Serde checks a raw value's syntax while it
//! skips it, so a syntax error inside an observation would be reported at a byte of the
//! body instead of under `obs` (the scanner leaves each value to the reader that names its
//! field); and that check is a second pass over the observation, most of the body, before
//! [`Observation::from_json`] reads it: for a 1.6 KB `/act` body with the observation as an
//! object, the scanner took 1.8 µs and serde's `RawValue` struct 8.2 µs (the same 1.2 µs
//! for the observation as a JSON string, which both skip as one string).

pub mod scan;

use crate::access::quota::OverQuota;
use crate::metrics::{label, Metrics};
use axum::body::Bytes;
use axum::extract::Request;
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use futures_util::StreamExt;
use rules::json::JsonError;
use rules::Observation;
use serde::Serialize;
use std::time::Duration;

/// An error answer: its status, and the message and field of `{"error", "field"}`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, utoipa::ToSchema)]
pub struct ApiError {
    #[serde(skip)]
    pub status: StatusCode,
    #[serde(rename = "error")]
    pub message: String,
    /// The request field to blame, where one is.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
    /// The names a bad agent name could have been.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub known: Option<Vec<String>>,
    /// The quota a 429 is for (`rate`, `sockets`, ...; see [`crate::access::quota`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub quota: Option<&'static str>,
    /// Seconds to wait before trying again, sent as `Retry-After`.
    #[serde(skip)]
    pub retry_after_s: Option<u64>,
}

impl ApiError {
    /// An error with `status`.
    pub fn new(status: StatusCode, message: impl Into<String>) -> ApiError {
        ApiError {
            status,
            message: message.into(),
            field: None,
            known: None,
            quota: None,
            retry_after_s: None,
        }
    }

    /// A 400 Bad Request.
    pub fn bad(message: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::BAD_REQUEST, message)
    }

    /// A 500 Internal Server Error.
    pub fn internal(message: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, message)
    }

    /// This error, blaming request field `field`.
    pub fn at(mut self, field: impl Into<String>) -> ApiError {
        self.field = Some(field.into());
        self
    }

    /// This error, listing the names that would have been known.
    pub fn with_known(mut self, known: Vec<String>) -> ApiError {
        self.known = Some(known);
        self
    }
}

impl From<OverQuota> for ApiError {
    fn from(e: OverQuota) -> ApiError {
        let mut error = ApiError::new(StatusCode::TOO_MANY_REQUESTS, e.to_string());
        error.quota = Some(e.quota);
        error.retry_after_s = Some(e.retry_after_s);
        error
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = serde_json::to_vec(&self).expect("an error serializes");
        let mut response = json_bytes(self.status, body);
        if let Some(s) = self.retry_after_s {
            response
                .headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        response
    }
}

/// The answer to a failed request on `route`, counted in `http_errors_total`.
pub fn error_response(metrics: &Metrics, route: &str, e: ApiError) -> Response {
    metrics.inc(
        "http_errors_total",
        format!(
            "{},{}",
            label("route", route),
            label("status", e.status.as_str())
        ),
    );
    e.into_response()
}

/// The answer of a route: `r`, or its error counted as [`error_response`] counts it.
pub fn answer(metrics: &Metrics, route: &str, r: Result<Response, ApiError>) -> Response {
    r.unwrap_or_else(|e| error_response(metrics, route, e))
}

/// A JSON answer from bytes already serialized.
pub fn json_bytes(status: StatusCode, body: Vec<u8>) -> Response {
    (
        status,
        [(header::CONTENT_TYPE, "application/json")],
        Bytes::from(body),
    )
        .into_response()
}

/// Reads the whole body of `request`, at most `limit` bytes within `time`: a
/// `Content-Length` over the limit is answered 413 before any of the body is read (a client
/// cannot make the server wait for, or hold, what it will refuse); a body without one
/// (chunked) is refused once it passes the limit; a body still coming after `time` is
/// answered 408 (a client trickling its body in cannot hold the connection).
pub async fn read_body(request: Request, limit: usize, time: Duration) -> Result<Bytes, ApiError> {
    if over(&request, limit) {
        return Err(too_large(limit));
    }
    let read = axum::body::to_bytes(request.into_body(), limit);
    let Ok(read) = tokio::time::timeout(time, read).await else {
        return Err(ApiError::new(
            StatusCode::REQUEST_TIMEOUT,
            format!(
                "the body did not arrive within {} ms (--body-read-timeout-ms)",
                time.as_millis()
            ),
        ));
    };
    read.map_err(|e| {
        let mut length_limit = false;
        let mut cause: Option<&dyn std::error::Error> = Some(&e);
        while let Some(c) = cause {
            length_limit |= c.to_string().contains("length limit");
            cause = c.source();
        }
        if length_limit {
            too_large(limit)
        } else {
            ApiError::bad(format!("cannot read the body: {e}"))
        }
    })
}

/// Whether `request` declares a body longer than `limit` bytes.
fn over(request: &Request, limit: usize) -> bool {
    let declared = request
        .headers()
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().parse::<u64>().ok());
    declared.is_some_and(|n| n > limit as u64)
}

/// Longest a refused request's body is read on after its answer.
const DISCARD_TIME: Duration = Duration::from_secs(10);

/// Drops the body of `request`, refused before it was read, as it comes: at most `limit`
/// bytes, for at most `DISCARD_TIME` (10 s), off the route's task, so the answer goes out at
/// once. Most clients send their whole body before they read the answer; one whose body is
/// left unread fails on a broken pipe instead of reading why it was refused. Nothing is
/// kept, and a body declared over `limit` is not read at all.
pub fn discard_body(request: Request, limit: usize) {
    if over(&request, limit) {
        return;
    }
    let mut data = request.into_body().into_data_stream();
    tokio::spawn(tokio::time::timeout(DISCARD_TIME, async move {
        let mut left = limit;
        while let Some(Ok(chunk)) = data.next().await {
            let Some(rest) = left.checked_sub(chunk.len()) else {
                break;
            };
            left = rest;
        }
    }));
}

fn too_large(limit: usize) -> ApiError {
    ApiError::new(
        StatusCode::PAYLOAD_TOO_LARGE,
        format!("the body is larger than {limit} bytes"),
    )
}

/// [`read_body`] for routes whose body is JSON: any `Content-Type` but `application/json`
/// (with parameters, such as `; charset=utf-8`) is answered 415 before the body is read.
/// A web page may send `text/plain` and form bodies to any site without asking (no CORS
/// preflight); `application/json` it may send only where the server's CORS answer allows.
pub async fn read_json(request: Request, limit: usize, time: Duration) -> Result<Bytes, ApiError> {
    let given = request.headers().get(header::CONTENT_TYPE);
    if !given.is_some_and(is_json) {
        let found = match given {
            Some(v) => format!("'{}'", String::from_utf8_lossy(v.as_bytes())),
            None => "none".to_string(),
        };
        return Err(ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            format!("Content-Type: expected application/json, found {found}"),
        ));
    }
    read_body(request, limit, time).await
}

/// Reads a body that is `{"name": NAME}` and nothing else (a ladder entrant's, a key's);
/// `what` names the thing in the error for a missing name ("the key's name").
pub fn name_body(body: &[u8], what: &str) -> Result<String, ApiError> {
    let v: serde_json::Value = serde_json::from_slice(body)
        .map_err(|e| ApiError::bad(format!("the body is not JSON: {e}")))?;
    let serde_json::Value::Object(m) = v else {
        return Err(ApiError::bad("the body must be a JSON object"));
    };
    if let Some(key) = m.keys().find(|k| k.as_str() != "name") {
        return Err(
            ApiError::bad(format!("unknown field '{key}' (the one field is name)")).at(key),
        );
    }
    match m.get("name") {
        Some(serde_json::Value::String(s)) => Ok(s.clone()),
        Some(other) => Err(ApiError::bad(format!("expected a string, found {other}")).at("name")),
        None => Err(ApiError::bad(format!("missing: {what}")).at("name")),
    }
}

/// Whether a `Content-Type` value is JSON (`application/json`, maybe with parameters).
pub fn is_json(content_type: &HeaderValue) -> bool {
    let essence = content_type.as_bytes().split(|&b| b == b';').next();
    essence.is_some_and(|e| e.trim_ascii().eq_ignore_ascii_case(b"application/json"))
}

/// An observation error of the engine's reader, with its field under `prefix`.
fn obs_error(e: JsonError, prefix: &str) -> ApiError {
    match e {
        JsonError::Field { field, problem } => {
            if field == "obs" || field.is_empty() {
                ApiError::bad(format!("{prefix}: {problem}")).at(prefix)
            } else {
                let field = format!("{prefix}.{field}");
                ApiError::bad(format!("{field}: {problem}")).at(field)
            }
        }
        JsonError::Syntax(e) => ApiError::bad(format!("{prefix}: invalid JSON: {e}")).at(prefix),
    }
}

/// Reads an observation given as a JSON object or a JSON string of one; errors name the
/// field under `name` (`obs`, `obs[2]`).
pub fn parse_obs(raw: &str, name: &str) -> Result<Observation, ApiError> {
    let text = raw.trim_start();
    match text.as_bytes().first() {
        Some(b'{') => Observation::from_json(text).map_err(|e| obs_error(e, name)),
        Some(b'"') => {
            let inner: std::borrow::Cow<str> = serde_json::from_str(text)
                .map_err(|e| ApiError::bad(format!("{name}: {e}")).at(name))?;
            Observation::from_json(&inner).map_err(|e| obs_error(e, name))
        }
        _ => Err(ApiError::bad(format!(
            "{name}: expected an observation (a JSON object, or a JSON string of one), found {}",
            scan::kind_of(text)
        ))
        .at(name)),
    }
}
