//! A client of the reference's WebSocket match protocol, as its
//! `pommerman.network.client.network.Network` speaks it: JSON text messages out, gzip
//! frames (observations, replays) and JSON text frames (replies, `match_end`) in.

use flate2::read::GzDecoder;
use futures_util::{SinkExt, StreamExt};
use serde_json::{json, Value};
use std::io::Read;
use std::time::{Duration, Instant};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

/// The stream of one connection.
pub type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

/// How long any one receive waits before the test fails.
pub const TIMEOUT: Duration = Duration::from_secs(30);

/// One message from the server.
#[derive(Debug, Clone, PartialEq)]
pub enum Frame {
    /// A text frame.
    Text(String),
    /// A binary frame, gunzipped.
    Gz(String),
    /// A binary frame that is not gzip.
    Binary(Vec<u8>),
    /// The connection closed.
    Closed,
}

/// `bytes` gunzipped, if they are gzip.
pub fn gunzip(bytes: &[u8]) -> Option<String> {
    let mut s = String::new();
    GzDecoder::new(bytes).read_to_string(&mut s).ok()?;
    Some(s)
}

/// A connected client.
pub struct Client {
    pub ws: Ws,
    pub player_id: Option<String>,
    pub mode: Option<String>,
    pub match_id: Option<String>,
}

/// One observation frame as the client got it.
pub struct Turn<'a> {
    /// The whole frame, gunzipped: `{"o":OBS,"i":TURN,"d":false}`.
    pub raw: &'a str,
    /// The frame parsed (keys in their order).
    pub frame: &'a Value,
    /// The observation text (`o`, compact).
    pub obs_text: &'a str,
    pub turn_id: &'a str,
    /// Observation frames this client got before this one in this match.
    pub index: usize,
}

impl Turn<'_> {
    /// The observation.
    pub fn obs(&self) -> &Value {
        &self.frame["o"]
    }

    /// The observer's seat: the agent that is neither teammate nor enemy.
    pub fn seat(&self) -> usize {
        seat_of(self.obs())
    }
}

/// The seat an observation belongs to.
pub fn seat_of(obs: &Value) -> usize {
    let n = if obs["game_type"] == 4 { 2 } else { 4 };
    let others: Vec<&str> = obs["enemies"]
        .as_array()
        .into_iter()
        .flatten()
        .chain(std::iter::once(&obs["teammate"]))
        .filter_map(Value::as_str)
        .collect();
    (0..n)
        .find(|s| !others.contains(&format!("Agent{s}").as_str()))
        .expect("one seat is neither teammate nor enemy")
}

/// What a client does with one observation.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Move {
    /// Answers with this action and the frame's turn id.
    Act(u8),
    /// Answers `[action, word, word]` (a radio action, as the reference's IonPlayer sends
    /// what an agent that talks returns) with the frame's turn id.
    Talk(u8, [u8; 2]),
    /// Answers with this action and another turn id.
    ActWithTurn(u8, String),
    /// Does not answer.
    Silent,
    /// Closes the connection.
    Disconnect,
}

/// How a match went for one client.
#[derive(Debug, Clone, Default)]
pub struct MatchEnd {
    /// From `match_end` (absent when the client disconnected).
    pub reward: Option<i64>,
    pub agent: Option<i64>,
    /// The `match_end` text exactly.
    pub end_text: Option<String>,
    pub obs_frames: usize,
    pub dead_frames: usize,
    /// Text frames other than `match_end` during the match.
    pub unexpected: Vec<String>,
    pub disconnected: bool,
    /// Time spent from receiving each observation to sending the answer.
    pub think: Duration,
    /// The first observation frame, gunzipped.
    pub first_frame: Option<String>,
    /// Turn ids in order.
    pub turn_ids: Vec<String>,
}

impl Client {
    /// Connects to `url` (`ws://ADDR/`), with TCP_NODELAY as the reference's client
    /// (websocket-client) sets it.
    pub async fn connect(url: &str) -> Client {
        let (ws, _) = tokio_tungstenite::connect_async_with_config(url, None, true)
            .await
            .unwrap_or_else(|e| panic!("connect {url}: {e}"));
        Client {
            ws,
            player_id: None,
            mode: None,
            match_id: None,
        }
    }

    /// Sends a text frame.
    pub async fn send_text(&mut self, s: &str) {
        self.ws
            .send(Message::text(s.to_string()))
            .await
            .expect("send");
    }

    /// Sends a binary frame.
    pub async fn send_binary(&mut self, b: Vec<u8>) {
        self.ws.send(Message::binary(b)).await.expect("send");
    }

    /// Sends `v` as compact JSON text (as `rapidjson.dumps` writes it).
    pub async fn send_json(&mut self, v: &Value) {
        self.send_text(&v.to_string()).await;
    }

    /// The next message; panics after [`TIMEOUT`].
    pub async fn recv(&mut self) -> Frame {
        match self.recv_within(TIMEOUT).await {
            Some(f) => f,
            None => panic!("no message from the server in {TIMEOUT:?}"),
        }
    }

    /// The next message, or `None` if none comes within `d`.
    pub async fn recv_within(&mut self, d: Duration) -> Option<Frame> {
        loop {
            let msg = match tokio::time::timeout(d, self.ws.next()).await {
                Err(_) => return None,
                Ok(None) | Ok(Some(Err(_))) => return Some(Frame::Closed),
                Ok(Some(Ok(m))) => m,
            };
            return Some(match msg {
                Message::Text(t) => Frame::Text(t.as_str().to_string()),
                Message::Binary(b) => match gunzip(&b) {
                    Some(s) => Frame::Gz(s),
                    None => Frame::Binary(b.to_vec()),
                },
                Message::Close(_) => Frame::Closed,
                _ => continue,
            });
        }
    }

    /// The next message, which must be a JSON text frame.
    pub async fn recv_json(&mut self) -> Value {
        match self.recv().await {
            Frame::Text(t) => {
                serde_json::from_str(&t).unwrap_or_else(|e| panic!("text frame {t:?}: {e}"))
            }
            other => panic!("expected a text frame, got {other:?}"),
        }
    }

    /// `check`: `{"intent":10,"players":P,"matches":M}`.
    pub async fn check(&mut self) -> Value {
        self.send_json(&json!({"intent": 0})).await;
        self.recv_json().await
    }

    /// Joins the public room (`None`) or a room; the reply (registration sets
    /// `player_id` and `mode`).
    pub async fn join(&mut self, room: Option<&str>) -> Value {
        match room {
            None => self.send_json(&json!({"intent": 2})).await,
            Some(r) => self.send_json(&json!({"intent": 3, "room": r})).await,
        }
        let reply = self.recv_json().await;
        if reply["intent"] == 13 {
            self.player_id = reply["player_id"].as_str().map(str::to_string);
            self.mode = reply["mode"].as_str().map(str::to_string);
        }
        reply
    }

    /// Waits for `match_start`; its match id.
    pub async fn wait_start(&mut self) -> String {
        let v = self.recv_json().await;
        assert_eq!(v["intent"], 4, "expected match_start, got {v}");
        let id = v["match_id"].as_str().expect("match_id").to_string();
        self.match_id = Some(id.clone());
        id
    }

    /// Plays until `match_end` (or until `policy` disconnects).
    pub async fn play(&mut self, mut policy: impl FnMut(&Turn) -> Move) -> MatchEnd {
        let mut end = MatchEnd::default();
        loop {
            match self.recv().await {
                Frame::Gz(raw) => {
                    let received = Instant::now();
                    let frame: Value = serde_json::from_str(&raw)
                        .unwrap_or_else(|e| panic!("frame is not JSON: {e}: {raw}"));
                    if frame["d"] == true {
                        assert_eq!(raw, r#"{"d":true}"#);
                        end.dead_frames += 1;
                        continue;
                    }
                    let obs_text = frame["o"].to_string();
                    let turn_id = frame["i"].as_str().expect("turn id").to_string();
                    if end.first_frame.is_none() {
                        end.first_frame = Some(raw.clone());
                    }
                    let turn = Turn {
                        raw: &raw,
                        frame: &frame,
                        obs_text: &obs_text,
                        turn_id: &turn_id,
                        index: end.obs_frames,
                    };
                    let mv = policy(&turn);
                    end.obs_frames += 1;
                    end.turn_ids.push(turn_id.clone());
                    let (act, turn) = match mv {
                        Move::Act(a) => (json!(a), turn_id),
                        Move::Talk(a, [w1, w2]) => (json!([a, w1, w2]), turn_id),
                        Move::ActWithTurn(a, t) => (json!(a), t),
                        Move::Silent => continue,
                        Move::Disconnect => {
                            let _ = self.ws.close(None).await;
                            end.disconnected = true;
                            return end;
                        }
                    };
                    self.send_json(&json!({
                        "intent": 5,
                        "player_id": self.player_id,
                        "act": act,
                        "match_id": self.match_id,
                        "turn_id": turn,
                    }))
                    .await;
                    end.think += received.elapsed();
                }
                Frame::Text(t) => {
                    let v: Value = serde_json::from_str(&t).expect("text frames are JSON");
                    if v["intent"] == 6 {
                        end.reward = v["reward"].as_i64();
                        end.agent = v["agent"].as_i64();
                        end.end_text = Some(t);
                        return end;
                    }
                    end.unexpected.push(t);
                }
                Frame::Binary(b) => panic!("a binary frame that is not gzip: {b:?}"),
                Frame::Closed => panic!("the server closed the connection during the match"),
            }
        }
    }

    /// `replay`: the gunzipped answer, `[10, REPLAY]` or `[11]`.
    pub async fn replay(&mut self, id: &str) -> Value {
        self.send_json(&json!({"intent": 7, "replay_id": id})).await;
        match self.recv().await {
            Frame::Gz(s) => serde_json::from_str(&s).expect("replay JSON"),
            other => panic!("expected a gzip frame, got {other:?}"),
        }
    }
}

/// Lays a bomb where it stands and stays (asks for Bomb every turn, so that a late
/// answer only delays it): dies in its own blast about ten steps later.
pub fn suicide(_: &Turn) -> Move {
    Move::Act(5)
}

/// Always Stop.
pub fn stop(_: &Turn) -> Move {
    Move::Act(0)
}

/// Team 1 (seats 1 and 3) bombs itself; team 0 stays, so team 0 wins in about ten steps.
pub fn team1_suicides(t: &Turn) -> Move {
    if t.seat() % 2 == 1 {
        suicide(t)
    } else {
        Move::Act(0)
    }
}

/// A policy that plays an engine agent on the observations it gets.
pub fn engine_policy(mut agent: Box<dyn agents::Agent>) -> impl FnMut(&Turn) -> Move {
    move |t: &Turn| {
        let obs = rules::Observation::from_json(t.obs_text)
            .unwrap_or_else(|e| panic!("observation does not parse: {e}"));
        Move::Act(agent.act(&obs).id())
    }
}
