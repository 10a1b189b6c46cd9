//! `POST /act` and `POST /act/batch`: one action (or many) from a hosted agent for
//! observations as the reference's HTTP agents send them.
//!
//! `/act` takes `{"agent": NAME, "obs": OBS, "session": ID?, "sample": BOOL?, "seed": N?}`
//! and answers `{"action": 0-5, "agent": NAME, "version": V}`. OBS is the reference's
//! observation dict as a JSON object, or a JSON string of one (what `HttpAgent` sends).
//! With a `session`, an engine agent keeps its state across requests (until it is idle for
//! `--session-idle-s`; a session plays one agent, another on it is a 409); without one,
//! each request gets a fresh agent. `seed` seeds a fresh agent (a session's when it is
//! opened; random when absent). A policy plays through a `policy::Seat`, the decision the
//! trainer plays too: in a session whose layout remembers (`egocentric_memory`: where each
//! enemy was last seen) the seat — its memory and its sampling generator — is kept; without
//! one, or for a stateless layout, each request gets a fresh seat.
//! Concurrent policy requests are batched into one inference (`--batch-window-us`).
//! `sample` draws a policy's action from the softmax of its logits instead of taking the
//! largest (engine agents ignore it).
//!
//! `/act/batch` takes `{"agent": NAME, "obs": [OBS, ...], "sessions": [ID|null, ...]?,
//! "sample": BOOL?, "seed": N?}` (fresh agent `i` seeded `seed + i`) and answers
//! `{"actions": [...], "agent": NAME, "version": V}`; a policy scores all rows in one
//! inference.
//!
//! Bad input is answered 4xx with `{"error": "..."}` naming the field (`obs.board[3]: ...`);
//! an unknown agent (404) lists the hosted ones.

use crate::hosted::{Resolved, SessionError};
use crate::metrics::label;
use crate::AppState;
use axum::body::{Body, Bytes};
use axum::extract::State;
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::post;
use axum::Router;
use policy::{NoAction, Pick};
use rules::json::JsonError;
use rules::Observation;
use serde::Deserialize;
use std::sync::Arc;
use std::time::Instant;

/// Most observations in one `/act/batch` request.
pub const MAX_BATCH_OBS: usize = 4096;

/// The routes of this module.
pub fn routes() -> Router<Arc<AppState>> {
    Router::new()
        .route("/act", post(act))
        .route("/act/batch", post(act_batch))
}

/// An error answer: a status and a message for `{"error": ...}`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ApiError {
    pub status: StatusCode,
    pub message: String,
}

impl ApiError {
    /// A 400 Bad Request.
    pub fn bad(message: impl Into<String>) -> ApiError {
        ApiError {
            status: StatusCode::BAD_REQUEST,
            message: message.into(),
        }
    }

    /// An error with `status`.
    pub fn new(status: StatusCode, message: impl Into<String>) -> ApiError {
        ApiError {
            status,
            message: message.into(),
        }
    }
}

impl From<SessionError> for ApiError {
    fn from(e: SessionError) -> ApiError {
        let status = match e {
            SessionError::WrongAgent { .. } => StatusCode::CONFLICT,
            SessionError::TooMany => StatusCode::SERVICE_UNAVAILABLE,
            SessionError::BadId => StatusCode::BAD_REQUEST,
        };
        ApiError::new(status, e.to_string())
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = serde_json::to_vec(&serde_json::json!({ "error": self.message }))
            .expect("an error serializes");
        json_bytes(self.status, body)
    }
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

/// Reads a whole request body of at most `limit` bytes.
pub async fn read_body(body: Body, limit: usize) -> Result<Bytes, ApiError> {
    axum::body::to_bytes(body, limit).await.map_err(|e| {
        let mut too_large = false;
        let mut cause: Option<&dyn std::error::Error> = Some(&e);
        while let Some(c) = cause {
            too_large |= c.to_string().contains("length limit");
            cause = c.source();
        }
        if too_large {
            ApiError::new(
                StatusCode::PAYLOAD_TOO_LARGE,
                format!("the body is larger than {limit} bytes"),
            )
        } else {
            ApiError::bad(format!("cannot read the body: {e}"))
        }
    })
}

/// What kind of JSON value `raw` holds, for error messages.
pub fn kind_of(raw: &str) -> &'static str {
    match raw.trim_start().as_bytes().first() {
        Some(b'"') => "a string",
        Some(b'{') => "an object",
        Some(b'[') => "a list",
        Some(b't' | b'f') => "a boolean",
        Some(b'n') => "null",
        _ => "a number",
    }
}

/// An observation error of the engine's reader, with its field under `prefix`.
pub fn obs_error(e: JsonError, prefix: &str) -> String {
    match e {
        JsonError::Field { field, problem } => {
            if field == "obs" || field.is_empty() {
                format!("{prefix}: {problem}")
            } else {
                format!("{prefix}.{field}: {problem}")
            }
        }
        JsonError::Syntax(e) => format!("{prefix}: invalid JSON: {e}"),
    }
}

/// Reads an observation given as a JSON object or a JSON string of one; errors name the
/// field under `name` (`obs`, `obs[2]`).
pub fn parse_obs(raw: &str, name: &str) -> Result<Observation, String> {
    let text = raw.trim_start();
    match text.as_bytes().first() {
        Some(b'{') => Observation::from_json(text).map_err(|e| obs_error(e, name)),
        Some(b'"') => {
            let inner: std::borrow::Cow<str> =
                serde_json::from_str(text).map_err(|e| format!("{name}: {e}"))?;
            Observation::from_json(&inner).map_err(|e| obs_error(e, name))
        }
        _ => Err(format!(
            "{name}: expected an observation (a JSON object, or a JSON string of one), found {}",
            kind_of(text)
        )),
    }
}

/// The fields of a request body, each kept as raw JSON text to be checked with its name.
struct Fields<'a> {
    agent: Option<&'a str>,
    obs: Option<&'a str>,
    session: Option<&'a str>,
    sessions: Option<&'a str>,
    sample: Option<&'a str>,
    seed: Option<&'a str>,
}

const FIELDS: [&str; 6] = ["agent", "obs", "session", "sessions", "sample", "seed"];

fn body_fields(body: &[u8]) -> Result<Fields<'_>, ApiError> {
    if body.iter().all(u8::is_ascii_whitespace) {
        return Err(ApiError::bad(
            "empty body: expected a JSON object with 'agent' and 'obs'",
        ));
    }
    let text = std::str::from_utf8(body)
        .map_err(|e| ApiError::bad(format!("the body is not UTF-8: {e}")))?;
    if !text.trim_start().starts_with('{') {
        return Err(ApiError::bad(format!(
            "expected a JSON object with 'agent' and 'obs', found {}",
            kind_of(text)
        )));
    }
    let [agent, obs, session, sessions, sample, seed] =
        scan::object_fields(text, FIELDS, true).map_err(ApiError::bad)?;
    Ok(Fields {
        agent,
        obs,
        session,
        sessions,
        sample,
        seed,
    })
}

/// A field's value as `T`; `null` counts as absent.
pub fn typed<'a, T: Deserialize<'a>>(
    raw: Option<&'a str>,
    name: &str,
    expected: &str,
) -> Result<Option<T>, ApiError> {
    match raw {
        None => Ok(None),
        Some("null") => Ok(None),
        Some(r) => serde_json::from_str(r).map(Some).map_err(|_| {
            ApiError::bad(format!("{name}: expected {expected}, found {}", kind_of(r)))
        }),
    }
}

struct Common<'a> {
    agent: std::borrow::Cow<'a, str>,
    resolved: Resolved,
    sample: bool,
    seed: Option<u64>,
}

impl Common<'_> {
    /// How a policy picks for this request.
    fn pick(&self) -> Pick {
        if self.sample {
            Pick::Sample
        } else {
            Pick::Greedy
        }
    }
}

/// The answer when a policy's logits give no action (all NaN).
fn no_action(e: NoAction) -> ApiError {
    ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string())
}

fn common<'a>(s: &AppState, f: &Fields<'a>) -> Result<Common<'a>, ApiError> {
    let agent: std::borrow::Cow<'a, str> = typed(f.agent, "agent", "a string (an agent name)")?
        .ok_or_else(|| ApiError::bad("agent: missing (an agent name, see GET /agents)"))?;
    let resolved = s
        .agents
        .resolve(&agent)
        .map_err(|e| ApiError::new(StatusCode::NOT_FOUND, e))?;
    // A `+sample` name samples unless the request says otherwise.
    let sample = typed(f.sample, "sample", "true or false")?
        .unwrap_or(matches!(resolved, Resolved::Policy(_, Pick::Sample)));
    let seed = typed(f.seed, "seed", "a whole number 0..2^64")?;
    Ok(Common {
        agent,
        resolved,
        sample,
        seed,
    })
}

fn finish(
    s: &AppState,
    route: &'static str,
    started: Instant,
    r: Result<(Vec<u8>, String), ApiError>,
) -> Response {
    match r {
        Ok((body, agent)) => {
            s.metrics.observe(
                "act_latency_seconds",
                label("agent", &agent),
                started.elapsed(),
            );
            json_bytes(StatusCode::OK, body)
        }
        Err(e) => error_response(s, route, e),
    }
}

/// The answer to a failed request on `route`, counted in `http_errors_total`.
pub fn error_response(s: &AppState, route: &str, e: ApiError) -> Response {
    s.metrics.inc(
        "http_errors_total",
        format!(
            "{},{}",
            label("route", route),
            label("status", e.status.as_str())
        ),
    );
    e.into_response()
}

#[derive(serde::Serialize)]
struct ActReply<'a> {
    action: u8,
    agent: &'a str,
    version: &'a str,
}

async fn act(State(s): State<Arc<AppState>>, body: Body) -> Response {
    let started = Instant::now();
    s.metrics.inc("http_requests_total", label("route", "/act"));
    let r = match read_body(body, s.config.max_frame_bytes).await {
        Ok(b) => act_one(&s, &b).await,
        Err(e) => Err(e),
    };
    finish(&s, "/act", started, r)
}

async fn act_one(s: &AppState, body: &[u8]) -> Result<(Vec<u8>, String), ApiError> {
    let f = body_fields(body)?;
    if f.sessions.is_some() {
        return Err(ApiError::bad(
            "sessions: only for /act/batch; /act takes one 'session'",
        ));
    }
    let c = common(s, &f)?;
    let raw_obs = f.obs.ok_or_else(|| {
        ApiError::bad("obs: missing (the observation, a JSON object or a JSON string of one)")
    })?;
    let session: Option<std::borrow::Cow<str>> = typed(f.session, "session", "a string")?;
    let action = match &c.resolved {
        Resolved::Builtin(name) => {
            let obs = parse_obs(raw_obs, "obs").map_err(ApiError::bad)?;
            let seed = || c.seed.unwrap_or_else(rand::random);
            match &session {
                Some(id) => s.agents.act_in_session(id, name, seed, &obs)?.id(),
                None => {
                    let mut a = agents::registry::create(name, seed())
                        .expect("a resolved name creates an agent");
                    a.act(&obs).id()
                }
            }
        }
        Resolved::Policy(h, _) => {
            // Tell the batcher early that a row is coming, so it waits for it.
            let ticket = h.announce();
            let obs = parse_obs(raw_obs, "obs").map_err(ApiError::bad)?;
            let seed = c.seed.unwrap_or_else(rand::random);
            let mut seat = s.agents.policy_seat(session.as_deref(), &c.agent, || {
                h.policy.seat(c.pick(), seed)
            })?;
            let mut row = vec![0.0; h.policy.layout().row_len()].into_boxed_slice();
            seat.with(|seat| seat.featurize(&obs, &mut row));
            let logits = h
                .logits(ticket, row)
                .await
                .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e))?;
            seat.with(|seat| seat.choose(&obs, logits))
                .map_err(no_action)?
                .action
                .id()
        }
    };
    let version = c.resolved.version();
    let body = serde_json::to_vec(&ActReply {
        action,
        agent: &c.agent,
        version,
    })
    .expect("a reply serializes");
    Ok((body, c.agent.into_owned()))
}

#[derive(serde::Serialize)]
struct BatchReply<'a> {
    actions: Vec<u8>,
    agent: &'a str,
    version: &'a str,
}

async fn act_batch(State(s): State<Arc<AppState>>, body: Body) -> Response {
    let started = Instant::now();
    s.metrics
        .inc("http_requests_total", label("route", "/act/batch"));
    let r = match read_body(body, s.config.max_frame_bytes).await {
        Ok(b) => act_many(&s, b).await,
        Err(e) => Err(e),
    };
    finish(&s, "/act/batch", started, r)
}

async fn act_many(s: &Arc<AppState>, body: Bytes) -> Result<(Vec<u8>, String), ApiError> {
    let f = body_fields(&body)?;
    if f.session.is_some() {
        return Err(ApiError::bad(
            "session: /act/batch takes 'sessions', a list with one id (or null) per observation",
        ));
    }
    let c = common(s, &f)?;
    let raw = f
        .obs
        .ok_or_else(|| ApiError::bad("obs: missing (a list of observations)"))?;
    if !raw.starts_with('[') {
        return Err(ApiError::bad(format!(
            "obs: expected a list of observations, found {}",
            kind_of(raw)
        )));
    }
    let raws: Vec<&str> = scan::array_items(raw).map_err(|e| ApiError::bad(format!("obs: {e}")))?;
    if raws.is_empty() {
        return Err(ApiError::bad("obs: the list is empty"));
    }
    if raws.len() > MAX_BATCH_OBS {
        return Err(ApiError::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            format!("obs: {} observations, at most {MAX_BATCH_OBS}", raws.len()),
        ));
    }
    let sessions: Option<Vec<Option<String>>> = typed(
        f.sessions,
        "sessions",
        "a list of session ids (strings or null)",
    )?;
    if let Some(ids) = &sessions {
        if ids.len() != raws.len() {
            return Err(ApiError::bad(format!(
                "sessions: {} ids for {} observations",
                ids.len(),
                raws.len()
            )));
        }
    }
    let obs: Vec<Observation> = raws
        .iter()
        .enumerate()
        .map(|(i, r)| parse_obs(r, &format!("obs[{i}]")))
        .collect::<Result<_, _>>()
        .map_err(ApiError::bad)?;
    let base_seed = c.seed.unwrap_or_else(rand::random);
    let actions: Vec<u8> = match c.resolved.clone() {
        Resolved::Builtin(name) => {
            let state = s.clone();
            let run = move || -> Result<Vec<u8>, ApiError> {
                let mut out = Vec::with_capacity(obs.len());
                for (i, o) in obs.iter().enumerate() {
                    let seed = base_seed.wrapping_add(i as u64);
                    let id = sessions.as_ref().and_then(|v| v[i].as_deref());
                    let a = match id {
                        Some(id) => state.agents.act_in_session(id, name, || seed, o)?,
                        None => agents::registry::create(name, seed)
                            .expect("a resolved name creates an agent")
                            .act(o),
                    };
                    out.push(a.id());
                }
                Ok(out)
            };
            if obs_len_small(&body) {
                run()?
            } else {
                tokio::task::spawn_blocking(run).await.map_err(|e| {
                    ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string())
                })??
            }
        }
        Resolved::Policy(h, _) => {
            let layout = h.policy.layout();
            let mut rows = vec![0.0f32; obs.len() * layout.row_len()];
            let mut seats = Vec::with_capacity(obs.len());
            for (i, (o, row)) in obs
                .iter()
                .zip(rows.chunks_exact_mut(layout.row_len()))
                .enumerate()
            {
                let session = sessions.as_ref().and_then(|v| v[i].as_deref());
                let seed = base_seed.wrapping_add(i as u64);
                let mut seat = s
                    .agents
                    .policy_seat(session, &c.agent, || h.policy.seat(c.pick(), seed))?;
                seat.with(|seat| seat.featurize(o, row));
                seats.push(seat);
            }
            let p = h.policy.clone();
            let logits = tokio::task::spawn_blocking(move || p.logits(&rows))
                .await
                .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?
                .map_err(|e| {
                    ApiError::new(
                        StatusCode::INTERNAL_SERVER_ERROR,
                        format!("inference failed: {e:#}"),
                    )
                })?;
            logits
                .into_iter()
                .zip(&obs)
                .zip(&mut seats)
                .map(|((l, o), seat)| {
                    seat.with(|seat| seat.choose(o, l))
                        .map(|c| c.action.id())
                        .map_err(no_action)
                })
                .collect::<Result<_, _>>()?
        }
    };
    let version = c.resolved.version();
    let body = serde_json::to_vec(&BatchReply {
        actions,
        agent: &c.agent,
        version,
    })
    .expect("a reply serializes");
    Ok((body, c.agent.into_owned()))
}

/// Small batches of engine agents run right on the async worker; larger ones on the
/// blocking pool (a SmartSimple decision takes tens of microseconds).
fn obs_len_small(body: &[u8]) -> bool {
    body.len() <= 64 * 1024
}

/// A fast split of JSON text into the raw text of an object's members or an array's items,
/// without parsing the values (each is parsed, strictly, by whoever reads it). An
/// observation is most of a request; skipping it with serde costs as much as reading it.
pub mod scan {
    /// Bytes that open or close a nested value or a string.
    static SPECIAL: [bool; 256] = {
        let mut t = [false; 256];
        t[b'"' as usize] = true;
        t[b'{' as usize] = true;
        t[b'}' as usize] = true;
        t[b'[' as usize] = true;
        t[b']' as usize] = true;
        t
    };

    fn ws(b: &[u8], mut i: usize) -> usize {
        while i < b.len() && matches!(b[i], b' ' | b'\t' | b'\n' | b'\r') {
            i += 1;
        }
        i
    }

    const EOF: &str = "invalid JSON body: it ends too early";

    /// The index just past the string starting at `b[i] == '"'`.
    fn string_end(b: &[u8], mut i: usize) -> Result<usize, String> {
        i += 1;
        while i < b.len() {
            match b[i] {
                b'"' => return Ok(i + 1),
                b'\\' => i += 2,
                _ => i += 1,
            }
        }
        Err(EOF.into())
    }

    /// The index just past the value starting at `b[i]`.
    fn value_end(b: &[u8], i: usize) -> Result<usize, String> {
        match b.get(i) {
            None => Err(EOF.into()),
            Some(b'"') => string_end(b, i),
            Some(b'{' | b'[') => {
                let mut depth = 0usize;
                let mut j = i;
                while j < b.len() {
                    let c = b[j];
                    if !SPECIAL[c as usize] {
                        j += 1;
                        continue;
                    }
                    match c {
                        b'"' => {
                            j = string_end(b, j)?;
                            continue;
                        }
                        b'{' | b'[' => depth += 1,
                        _ => {
                            depth -= 1;
                            if depth == 0 {
                                return Ok(j + 1);
                            }
                        }
                    }
                    j += 1;
                }
                Err(EOF.into())
            }
            Some(_) => {
                let mut j = i;
                while j < b.len()
                    && !matches!(b[j], b',' | b'}' | b']' | b' ' | b'\t' | b'\n' | b'\r')
                {
                    j += 1;
                }
                Ok(j)
            }
        }
    }

    fn unexpected(b: &[u8], i: usize, wanted: &str) -> String {
        match b.get(i) {
            Some(&c) => format!(
                "invalid JSON body: expected {wanted} at byte {i}, found '{}'",
                c.escape_ascii()
            ),
            None => EOF.into(),
        }
    }

    /// The raw values of the members `names` of the JSON object `text` (`None` where
    /// absent). With `strict`, another member is an error; a repeated one always is.
    pub fn object_fields<'a, const N: usize>(
        text: &'a str,
        names: [&str; N],
        strict: bool,
    ) -> Result<[Option<&'a str>; N], String> {
        let b = text.as_bytes();
        let mut out = [None; N];
        let mut i = ws(b, 0);
        if b.get(i) != Some(&b'{') {
            return Err(unexpected(b, i, "'{'"));
        }
        i = ws(b, i + 1);
        if b.get(i) == Some(&b'}') {
            i += 1;
        } else {
            loop {
                if b.get(i) != Some(&b'"') {
                    return Err(unexpected(b, i, "a member name"));
                }
                let end = string_end(b, i)?;
                let raw_key = &text[i..end];
                let key: std::borrow::Cow<str> = if raw_key.contains('\\') {
                    serde_json::from_str(raw_key).map_err(|e| format!("invalid JSON body: {e}"))?
                } else {
                    raw_key[1..raw_key.len() - 1].into()
                };
                i = ws(b, end);
                if b.get(i) != Some(&b':') {
                    return Err(unexpected(b, i, "':'"));
                }
                i = ws(b, i + 1);
                let vend = value_end(b, i)?;
                if vend == i {
                    return Err(unexpected(b, i, "a value"));
                }
                match names.iter().position(|n| *n == key) {
                    Some(k) if out[k].is_some() => {
                        return Err(format!("duplicate field `{key}`"));
                    }
                    Some(k) => out[k] = Some(&text[i..vend]),
                    None if strict => {
                        let all: Vec<String> = names.iter().map(|n| format!("`{n}`")).collect();
                        return Err(format!(
                            "unknown field `{key}`, expected one of {}",
                            all.join(", ")
                        ));
                    }
                    None => {}
                }
                i = ws(b, vend);
                match b.get(i) {
                    Some(b',') => i = ws(b, i + 1),
                    Some(b'}') => {
                        i += 1;
                        break;
                    }
                    _ => return Err(unexpected(b, i, "',' or '}'")),
                }
            }
        }
        i = ws(b, i);
        if i != b.len() {
            return Err(unexpected(b, i, "the end of the body"));
        }
        Ok(out)
    }

    /// The raw items of the JSON array `text`.
    pub fn array_items(text: &str) -> Result<Vec<&str>, String> {
        let b = text.as_bytes();
        let mut out = Vec::new();
        let mut i = ws(b, 0);
        if b.get(i) != Some(&b'[') {
            return Err(unexpected(b, i, "'['"));
        }
        i = ws(b, i + 1);
        if b.get(i) == Some(&b']') {
            return Ok(out);
        }
        loop {
            let end = value_end(b, i)?;
            if end == i {
                return Err(unexpected(b, i, "a value"));
            }
            out.push(&text[i..end]);
            i = ws(b, end);
            match b.get(i) {
                Some(b',') => i = ws(b, i + 1),
                Some(b']') => return Ok(out),
                _ => return Err(unexpected(b, i, "',' or ']'")),
            }
        }
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        #[test]
        fn members_and_items_are_split_raw() {
            let t = r#" { "agent" : "a\"b", "obs": {"x": [1, {"y": "}]"}], "z": null},
                "n\u0061me": 3 } "#;
            let [agent, obs, name, none] =
                object_fields(t, ["agent", "obs", "name", "none"], true).unwrap();
            assert_eq!(agent, Some(r#""a\"b""#));
            assert_eq!(obs, Some(r#"{"x": [1, {"y": "}]"}], "z": null}"#));
            assert_eq!(name, Some("3"));
            assert_eq!(none, None);
            assert_eq!(object_fields("{}", ["a"], true).unwrap(), [None]);
            assert_eq!(
                array_items(r#"[1, "a,]", [2, 3], {"b": []}]"#).unwrap(),
                ["1", r#""a,]""#, "[2, 3]", r#"{"b": []}"#]
            );
            assert!(array_items("[]").unwrap().is_empty());
        }

        #[test]
        fn broken_text_is_refused() {
            for t in [
                "{",
                "{\"a\"",
                "{\"a\": }",
                "{\"a\" 1}",
                "{\"a\": 1,}",
                "{\"a\": 1} x",
                "{\"a\": [1, 2}",
                "{\"a\": \"x}",
                "{a: 1}",
            ] {
                assert!(object_fields(t, ["a"], true).is_err(), "{t}");
            }
            assert_eq!(
                object_fields("{\"a\": 1, \"a\": 2}", ["a"], true).unwrap_err(),
                "duplicate field `a`"
            );
            assert!(object_fields("{\"b\": 1}", ["a"], true)
                .unwrap_err()
                .starts_with("unknown field `b`"));
            assert_eq!(object_fields("{\"b\": 1}", ["a"], false).unwrap(), [None]);
            for t in ["[", "[1,", "[1 2]", "[,]"] {
                assert!(array_items(t).is_err(), "{t}");
            }
        }
    }
}
