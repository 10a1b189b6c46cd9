//! HTTP seats: a match seat, a ladder entrant's seats or a `vs:` opponent played by an
//! agent server at a URL that serves the reference's docker-agent protocol (its
//! `DockerAgentRunner`: the 2018 and 2019 competition images), with this server in the
//! role of the reference's `DockerAgent`, request for request:
//!
//! - before the first step, `GET /ping` until it answers (any answer: the reference checks
//!   none), waiting 0.5 s, then twice as long each time up to 16 s, for at most
//!   `--http-seat-wait-s` (32 s: `DockerAgent`'s `_timeout`); then `POST /init_agent`
//!   `{"id": "SEAT", "game_type": "GT"}` (0.5 s, as the reference; an answer that does not
//!   come is not waited for). A seat that never answers plays Stop throughout (as a
//!   WebSocket player that left at step 0).
//! - each step its agent lives, `POST /action` `{"obs": "<observation JSON>",
//!   "action_space": "6"}` (`"[6, 8, 8]"` in radio games), answered `{"action": N}` or, in
//!   radio games, `{"action": [N, WORD, WORD]}`; the answer must come within the match's
//!   per-move deadline (150 ms unless the match asks for another: the reference's
//!   `timeout=0.15`), else the seat plays Stop, as does a failed or malformed answer
//!   (at once: the step goes on without waiting out the deadline).
//!   Dead seats are not asked (the reference plays Stop for them without a request).
//! - after the last step, `POST /episode_end` `{"reward": "R"}`, then `POST /shutdown`
//!   `{}` (the reference's `env.close()`), 0.5 s each.
//!
//! The bodies are byte for byte what the reference's `requests.post(json=...)` sends:
//! Python's `json.dumps` of a dict whose values are themselves `json.dumps` strings (the
//! observation as [`rules::Observation::to_json`] writes it). One kept-alive connection per
//! seat ([`client::Conn`]).
//!
//! Who may name one, and where it may go (`docs/security.md`): only the operator (the
//! admin token) or an API key given the [`PERMISSION`]; only hosts listed with
//! `--http-seat-hosts` ([`hosts`]), with every address the host resolves to checked before
//! connecting to exactly those addresses. Every refusal is a [`Refusal`], answered as a
//! 4xx naming the reason.

pub mod client;
pub mod hosts;

use crate::access::Client;
use crate::arena::{Dialer, Event, Remote, Reply};
use crate::db::Db;
use crate::metrics::{label, Metrics};
use axum::body::Bytes;
use axum::http::{Method, StatusCode};
use client::{CallError, Conn};
use hosts::HostList;
use rules::config::{RADIO_NUM_WORDS, RADIO_VOCAB_SIZE};
use rules::{Config, GameType, Move};
use std::future::Future;
use std::net::{IpAddr, SocketAddr};
use std::pin::Pin;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::mpsc;
use tokio::time::Instant;

/// The key permission that lets an API key's holder name HTTP seats.
pub use crate::access::keys::HTTP_SEATS as PERMISSION;
/// The per-move deadline of a match with HTTP seats that asks for none: the reference's
/// `DockerAgent.act` waits `timeout=0.15` s.
pub const DEFAULT_DEADLINE: Duration = Duration::from_millis(150);
/// How long `init_agent`, `episode_end` and `shutdown` may take (the reference's 0.5 s).
pub const CALL_TIMEOUT: Duration = Duration::from_millis(500);
/// The longest URL accepted.
pub const MAX_URL: usize = 2048;

/// A seat's URL, checked for form: `http://HOST[:PORT][/PATH]`, no user, query or fragment.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Target {
    /// The URL as answers show it: `http://host:port` and the path, if any.
    url: String,
    /// Lowercase; an IPv6 address without brackets.
    host: String,
    port: u16,
    /// The path the routes are under (`""` for the root), without a trailing `/`.
    base: String,
}

impl Target {
    /// Reads a seat's URL; the error says what is wrong.
    pub fn parse(s: &str) -> Result<Target, String> {
        if s.len() > MAX_URL {
            return Err(format!("the URL is over {MAX_URL} characters"));
        }
        let lower = s.to_ascii_lowercase();
        if lower.starts_with("https://") {
            return Err(format!(
                "'{s}': https is not supported (agent servers serve plain http, as the \
                 reference's DockerAgentRunner)"
            ));
        }
        if !lower.starts_with("http://") {
            return Err(format!("'{s}' is not an http:// URL"));
        }
        let rest = &s["http://".len()..];
        let (authority, path) = match rest.find('/') {
            Some(i) => rest.split_at(i),
            None => (rest, ""),
        };
        if authority.contains('@') {
            return Err(format!("'{s}': a URL with a user or password is not taken"));
        }
        if path.contains(['?', '#']) || authority.contains(['?', '#']) {
            return Err(format!(
                "'{s}': a URL with a query or fragment is not taken"
            ));
        }
        let path_ok = path
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"-._~/%".contains(&b));
        if !path_ok {
            return Err(format!(
                "'{s}': the path may hold only letters, digits and - . _ ~ / %"
            ));
        }
        let (host, port) = hosts::split_host_port(authority).map_err(|e| format!("'{s}': {e}"))?;
        let port = port.unwrap_or(80);
        let base = path.trim_end_matches('/').to_string();
        let shown = if host.contains(':') {
            format!("[{host}]")
        } else {
            host.clone()
        };
        Ok(Target {
            url: format!("http://{shown}:{port}{base}"),
            host,
            port,
            base,
        })
    }

    /// The URL as answers show it.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// The `Host` header: as `requests` writes it, the port only when not 80.
    fn authority(&self) -> String {
        let host = if self.host.contains(':') {
            format!("[{}]", self.host)
        } else {
            self.host.clone()
        };
        if self.port == 80 {
            host
        } else {
            format!("{host}:{}", self.port)
        }
    }
}

/// Why an HTTP seat is refused: answered with `status` and `why`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refusal {
    pub status: StatusCode,
    pub why: String,
}

impl Refusal {
    fn new(status: StatusCode, why: impl Into<String>) -> Refusal {
        Refusal {
            status,
            why: why.into(),
        }
    }
}

/// The server's HTTP seats: where they may go, and the seating of each.
pub struct HttpSeats {
    hosts: HostList,
    /// The longest wait for a seat's first `GET /ping` answer (`--http-seat-wait-s`).
    wait: Duration,
    metrics: Arc<Metrics>,
}

impl HttpSeats {
    /// Seats that may call `hosts`, waiting at most `wait` for each to answer its ping.
    pub fn new(hosts: HostList, wait: Duration, metrics: Arc<Metrics>) -> HttpSeats {
        HttpSeats {
            hosts,
            wait,
            metrics,
        }
    }

    /// `url` as a seat's target, if its form is right (400) and its host is listed (403).
    pub fn target(&self, url: &str) -> Result<Target, Refusal> {
        let t = Target::parse(url).map_err(|e| Refusal::new(StatusCode::BAD_REQUEST, e))?;
        if self.hosts.is_empty() {
            return Err(Refusal::new(
                StatusCode::FORBIDDEN,
                "HTTP seats are off on this server: it calls only the hosts its operator \
                 lists with --http-seat-hosts, and none are listed",
            ));
        }
        if !self.hosts.lists(&t.host, t.port) {
            return Err(Refusal::new(
                StatusCode::FORBIDDEN,
                format!(
                    "host {} is not listed in --http-seat-hosts: the server calls only the \
                     hosts its operator lists",
                    t.authority_with_port()
                ),
            ));
        }
        Ok(t)
    }

    /// The addresses `t` may be called at: every address its host resolves to, each
    /// allowed by the list (403 naming the first that is not; 400 when it resolves to
    /// none). Connections go to exactly these, so the name is not looked up again.
    pub async fn addresses(&self, t: &Target) -> Result<Vec<SocketAddr>, Refusal> {
        let addrs: Vec<SocketAddr> = match t.host.parse::<IpAddr>() {
            Ok(ip) => vec![SocketAddr::new(ip, t.port)],
            Err(_) => {
                let found = tokio::time::timeout(
                    Duration::from_secs(5),
                    tokio::net::lookup_host((t.host.as_str(), t.port)),
                )
                .await;
                match found {
                    Ok(Ok(a)) => a.collect(),
                    Ok(Err(e)) => {
                        return Err(Refusal::new(
                            StatusCode::BAD_REQUEST,
                            format!("host {} does not resolve: {e}", t.host),
                        ))
                    }
                    Err(_) => {
                        return Err(Refusal::new(
                            StatusCode::BAD_REQUEST,
                            format!("host {} did not resolve within 5 s", t.host),
                        ))
                    }
                }
            }
        };
        if addrs.is_empty() {
            return Err(Refusal::new(
                StatusCode::BAD_REQUEST,
                format!("host {} resolves to no address", t.host),
            ));
        }
        for a in &addrs {
            if let Some(why) = self.hosts.refuses(a.ip(), a.port()) {
                return Err(Refusal::new(
                    StatusCode::FORBIDDEN,
                    format!("{} resolves to {why}", t.host),
                ));
            }
        }
        Ok(addrs)
    }

    /// Whether `client` may name HTTP seats: the operator, or an API key with the
    /// [`PERMISSION`] (403 otherwise, naming what is missing).
    pub async fn permitted(db: &Db, client: &Client) -> Result<(), Refusal> {
        let name = match client {
            Client::Admin => return Ok(()),
            Client::Anonymous(_) => {
                return Err(Refusal::new(
                    StatusCode::FORBIDDEN,
                    format!(
                        "HTTP seats need the admin token or an API key with the \
                         '{PERMISSION}' permission; this request sent neither"
                    ),
                ))
            }
            Client::Key(name) => name,
        };
        let rights = db.key_permissions(name).await.map_err(|e| {
            Refusal::new(
                StatusCode::SERVICE_UNAVAILABLE,
                format!("the database: {e:#}"),
            )
        })?;
        if rights.iter().any(|p| p == PERMISSION) {
            Ok(())
        } else {
            Err(Refusal::new(
                StatusCode::FORBIDDEN,
                format!(
                    "API key '{name}' may not name HTTP seats: the operator gives that \
                     right with the '{PERMISSION}' permission"
                ),
            ))
        }
    }

    /// Everything checked before a request that names `url` is taken: `client`'s right,
    /// the URL's form, its host's listing and the addresses it resolves to.
    pub async fn check(&self, db: &Db, client: &Client, url: &str) -> Result<Target, Refusal> {
        HttpSeats::permitted(db, client).await?;
        let t = self.target(url)?;
        self.addresses(&t).await?;
        Ok(t)
    }

    /// The player of `seat` at `url` in a match of `config`: pinged and told `init_agent`
    /// (or, when it cannot be reached, a player that leaves at once).
    async fn seat(&self, url: String, seat: usize, config: Config) -> Remote {
        let (events, inbox) = mpsc::unbounded_channel();
        let agent = match self.reach(&url, seat, config.rules.game_type).await {
            Ok(agent) => Some(agent),
            Err(why) => {
                tracing::warn!(seat, url = %url, "HTTP seat plays Stop: {why}");
                self.metrics
                    .inc("http_seat_calls_total", label("outcome", "unreachable"));
                None
            }
        };
        tokio::spawn(serve(agent, seat, inbox, self.metrics.clone()));
        Remote {
            player_id: url,
            events,
        }
    }

    /// The agent at `url`, checked, pinged and initialised for `seat`.
    async fn reach(&self, url: &str, seat: usize, game_type: GameType) -> Result<Agent, String> {
        let t = self.target(url).map_err(|r| r.why)?;
        let addrs = self.addresses(&t).await.map_err(|r| r.why)?;
        let mut agent = Agent {
            conn: Conn::new(addrs, t.authority(), self.metrics.clone()),
            action_space: action_space(game_type),
            target: t,
        };
        agent.wait_for_ping(self.wait).await?;
        let body = init_body(seat, game_type);
        if let Err(e) = agent.post("/init_agent", body, CALL_TIMEOUT).await {
            // As the reference: a slow init_agent is not waited for; the match goes on.
            tracing::debug!(seat, url, "init_agent: {e}");
        }
        Ok(agent)
    }
}

impl Target {
    /// `host:port` as the list would name it.
    fn authority_with_port(&self) -> String {
        let host = if self.host.contains(':') {
            format!("[{}]", self.host)
        } else {
            self.host.clone()
        };
        format!("{host}:{}", self.port)
    }
}

impl Dialer for HttpSeats {
    fn dial(
        &self,
        url: &str,
        seat: usize,
        config: &Config,
    ) -> Pin<Box<dyn Future<Output = Remote> + Send + '_>> {
        Box::pin(self.seat(url.to_string(), seat, config.clone()))
    }
}

/// `json.dumps(s)` of a string: serde_json escapes as Python does for the ASCII our
/// bodies hold (`"`, `\` and control characters).
fn py_str(s: &str) -> String {
    serde_json::to_string(s).expect("a string serializes")
}

/// The `/init_agent` body: `{"id": "SEAT", "game_type": "GT"}`.
fn init_body(seat: usize, game_type: GameType) -> String {
    format!(
        "{{\"id\": {}, \"game_type\": {}}}",
        py_str(&seat.to_string()),
        py_str(&game_type.id().to_string())
    )
}

/// The `/action` body: `{"obs": "<observation JSON>", "action_space": "6"}`.
pub fn action_body(obs_json: &str, action_space: &str) -> String {
    format!(
        "{{\"obs\": {}, \"action_space\": {}}}",
        py_str(obs_json),
        py_str(action_space)
    )
}

/// The `/episode_end` body: `{"reward": "R"}`.
fn episode_end_body(reward: i8) -> String {
    format!("{{\"reward\": {}}}", py_str(&reward.to_string()))
}

/// The action space as the reference's `PommermanJSONEncoder` writes it: `Discrete(6)`
/// as `6`, the radio game's `Tuple` as the list of its sizes.
fn action_space(game_type: GameType) -> &'static str {
    const _: () = assert!(RADIO_NUM_WORDS == 2 && RADIO_VOCAB_SIZE == 8);
    match game_type {
        GameType::TeamRadio => "[6, 8, 8]",
        _ => "6",
    }
}

/// Reads an `/action` answer, `{"action": A}`, where A is an action id or, in radio
/// games, `[action, word, word]` ([`rules::Move::from_json`]): the one reader of HTTP
/// seats' answers.
pub fn read_action(body: &[u8]) -> Result<Move, String> {
    let v: serde_json::Value = serde_json::from_slice(body).map_err(|e| {
        let shown: String = String::from_utf8_lossy(body).chars().take(80).collect();
        format!("the answer is not JSON ({e}): {shown:?}")
    })?;
    let action = v
        .get("action")
        .ok_or_else(|| "the answer has no \"action\"".to_string())?;
    Move::from_json(action).map_err(|e| format!("\"action\": {e}"))
}

/// One seat's agent server, reached.
struct Agent {
    conn: Conn,
    target: Target,
    action_space: &'static str,
}

/// What a failed `/action` means for the seat.
enum Failure {
    /// No answer before the deadline: Stop this step (the deadline has passed already).
    Late,
    /// A failed or malformed answer (its outcome label, and why): Stop this step, told at
    /// once so that the step need not wait out the deadline.
    Stop(&'static str, String),
    /// The agent server cannot be reached any more: Stop from now on.
    Gone(String),
}

impl Agent {
    /// `POST route` with `body`, within `timeout`.
    async fn post(
        &mut self,
        route: &str,
        body: String,
        timeout: Duration,
    ) -> Result<(StatusCode, Bytes), CallError> {
        let path = format!("{}{route}", self.target.base);
        let deadline = Instant::now() + timeout;
        self.conn
            .call(Method::POST, &path, Some(Bytes::from(body)), deadline)
            .await
    }

    /// `GET /ping` until it answers, backing off as the reference's `_wait_for_docker`
    /// (0.5 s, doubling, at most 16 s between tries) for at most `wait`.
    async fn wait_for_ping(&mut self, wait: Duration) -> Result<(), String> {
        let until = Instant::now() + wait;
        let path = format!("{}/ping", self.target.base);
        let mut backoff = Duration::from_millis(250);
        loop {
            let try_until = until.min(Instant::now() + Duration::from_secs(5));
            match self.conn.call(Method::GET, &path, None, try_until).await {
                Ok(_) => return Ok(()),
                Err(e) => {
                    backoff = (backoff * 2).min(Duration::from_secs(16));
                    if Instant::now() + backoff >= until {
                        return Err(format!(
                            "GET {}/ping got no answer within {:?}: {e}",
                            self.target.url, wait
                        ));
                    }
                    tokio::time::sleep(backoff).await;
                }
            }
        }
    }

    /// The seat's move for the observation `obs_json`, answered before `deadline`.
    async fn act(&mut self, obs_json: &str, deadline: Instant) -> Result<Move, Failure> {
        let path = format!("{}/action", self.target.base);
        let body = Bytes::from(action_body(obs_json, self.action_space));
        match self
            .conn
            .call(Method::POST, &path, Some(body), deadline)
            .await
        {
            Ok((status, body)) if status.is_success() => {
                read_action(&body).map_err(|e| Failure::Stop("malformed", e))
            }
            Ok((status, _)) => Err(Failure::Stop("status", format!("answered {status}"))),
            Err(CallError::Timeout) => Err(Failure::Late),
            Err(e @ CallError::Connect(_)) => Err(Failure::Gone(e.to_string())),
            Err(e @ CallError::Failed(_)) => Err(Failure::Stop("failed", e.to_string())),
        }
    }
}

/// Plays one HTTP seat for its match: an `/action` for each observation the match sends
/// it, the answer passed on as the seat's reply; `episode_end` and `shutdown` at the end.
async fn serve(
    mut agent: Option<Agent>,
    seat: usize,
    mut inbox: mpsc::UnboundedReceiver<Event>,
    metrics: Arc<Metrics>,
) {
    let mut replies = None;
    while let Some(event) = inbox.recv().await {
        match event {
            Event::Start { replies: r, .. } => {
                if agent.is_none() {
                    let _ = r.send(Reply::Left { seat });
                }
                replies = Some(r);
            }
            Event::Observation {
                turn_id,
                json,
                deadline,
            } => {
                let (Some(a), Some(r)) = (agent.as_mut(), replies.as_ref()) else {
                    continue;
                };
                match a.act(&json, deadline.into()).await {
                    Ok(play) => {
                        metrics.inc("http_seat_calls_total", label("outcome", "answered"));
                        let _ = r.send(Reply::Act {
                            seat,
                            turn_id,
                            play,
                        });
                    }
                    Err(Failure::Late) => {
                        metrics.inc("http_seat_calls_total", label("outcome", "late"));
                        tracing::debug!(seat, "HTTP seat plays Stop this step: no answer in time");
                    }
                    Err(Failure::Stop(outcome, why)) => {
                        metrics.inc("http_seat_calls_total", label("outcome", outcome));
                        tracing::debug!(seat, "HTTP seat plays Stop this step: {why}");
                        let _ = r.send(Reply::Failed { seat, turn_id });
                    }
                    Err(Failure::Gone(why)) => {
                        metrics.inc("http_seat_calls_total", label("outcome", "gone"));
                        tracing::warn!(seat, "HTTP seat plays Stop from now on: {why}");
                        let _ = r.send(Reply::Left { seat });
                        agent = None;
                    }
                }
            }
            Event::End { reward, .. } => {
                if let Some(a) = agent.as_mut() {
                    for (route, body) in [
                        ("/episode_end", episode_end_body(reward)),
                        ("/shutdown", "{}".to_string()),
                    ] {
                        if let Err(e) = a.post(route, body, CALL_TIMEOUT).await {
                            tracing::debug!(seat, "{route}: {e}");
                        }
                    }
                }
                return;
            }
            // Sent to WebSocket players only.
            Event::Frame(_) | Event::Expired { .. } => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rules::Action;

    #[test]
    fn urls_are_plain_http_with_a_host_and_maybe_a_port_and_path() {
        let t = Target::parse("http://127.0.0.1:10080").unwrap();
        assert_eq!(
            (t.url(), t.port, t.base.as_str()),
            ("http://127.0.0.1:10080", 10080, "")
        );
        assert_eq!(t.authority(), "127.0.0.1:10080");
        let t = Target::parse("HTTP://Agents.Example.org/agents/simple/").unwrap();
        assert_eq!(t.url(), "http://agents.example.org:80/agents/simple");
        assert_eq!(t.authority(), "agents.example.org");
        let t = Target::parse("http://[::1]:9").unwrap();
        assert_eq!((t.host.as_str(), t.url()), ("::1", "http://[::1]:9"));
        for (bad, says) in [
            ("https://a:1", "https is not supported"),
            ("ftp://a", "not an http:// URL"),
            ("http://u:p@a:1", "user or password"),
            ("http://a:1/x?y=1", "query or fragment"),
            ("http://a:1/x#y", "query or fragment"),
            ("http://a:1/x y", "the path may hold"),
            ("http://:1", "not a host"),
            ("http://a:0", "not a port"),
        ] {
            let e = Target::parse(bad).unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }

    #[test]
    fn bodies_are_what_the_reference_sends() {
        assert_eq!(
            init_body(2, GameType::Team),
            r#"{"id": "2", "game_type": "2"}"#
        );
        assert_eq!(
            init_body(0, GameType::TeamRadio),
            r#"{"id": "0", "game_type": "3"}"#
        );
        assert_eq!(
            action_body(r#"{"alive": [10, 11], "x": "a\b"}"#, "6"),
            r#"{"obs": "{\"alive\": [10, 11], \"x\": \"a\\b\"}", "action_space": "6"}"#
        );
        assert_eq!(action_space(GameType::TeamRadio), "[6, 8, 8]");
        assert_eq!(action_space(GameType::Ffa), "6");
        assert_eq!(episode_end_body(-1), r#"{"reward": "-1"}"#);
        assert_eq!(episode_end_body(1), r#"{"reward": "1"}"#);
    }

    #[test]
    fn answers_are_an_action_id_or_a_radio_list() {
        assert_eq!(
            read_action(b"{\"action\":3}\n"),
            Ok(Move::silent(Action::Left))
        );
        assert_eq!(
            read_action(br#"{"action": 5.0}"#),
            Ok(Move::silent(Action::Bomb))
        );
        let talk = read_action(br#"{"action": [1, 7, 2]}"#).unwrap();
        assert_eq!((talk.action, talk.message), (Action::Up, Some([7, 2])));
        for (bad, says) in [
            (&b"<html>500</html>"[..], "not JSON"),
            (br#"{"act": 1}"#, "no \"action\""),
            (br#"{"action": 6}"#, "not an action id"),
            (br#"{"action": [1, 9, 0]}"#, "not a word"),
        ] {
            let e = read_action(bad).unwrap_err();
            assert!(e.contains(says), "{e}");
        }
    }
}
