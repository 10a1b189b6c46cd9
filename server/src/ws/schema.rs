//! JSON Schemas (2020-12) of the WebSocket messages of `docs/protocol.md`, served at
//! `GET /schemas/ws.json` and committed as `docs/schemas/ws.json`: `ClientMessage` (what
//! a player sends), `ServerMessage` (what it is sent: text frames, and the JSON inside the
//! gzip binary frames) and `SpectatorMessage` (the `/spectate/{id}` socket), each under
//! `$defs`.
//!
//! The types below exist for their schemas: [`super::protocol`] reads and writes the
//! messages byte for byte as the reference does, with no serde types to derive from. The
//! tests below tie the two together: every constant of `protocol::intent` is the intent
//! of exactly the variants it names, every client variant's example is what
//! `protocol::parse_request` accepts (and every intent it accepts has a variant), and
//! every message the protocol's writers make matches one server variant, each variant
//! matched by one of them.

use schemars::{json_schema, JsonSchema, Schema, SchemaGenerator};
use serde_json::{json, Value};
use std::borrow::Cow;
use std::sync::OnceLock;

/// An `intent` field that holds `N`.
pub struct Intent<const N: i64>;

impl<const N: i64> JsonSchema for Intent<N> {
    fn inline_schema() -> bool {
        true
    }

    fn schema_name() -> Cow<'static, str> {
        format!("Intent{N}").into()
    }

    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        json_schema!({ "type": "integer", "const": N })
    }
}

/// A `d` field that holds `B`.
pub struct Done<const B: bool>;

impl<const B: bool> JsonSchema for Done<B> {
    fn inline_schema() -> bool {
        true
    }

    fn schema_name() -> Cow<'static, str> {
        format!("Done{B}").into()
    }

    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        json_schema!({ "type": "boolean", "const": B })
    }
}

/// Any message of the protocol.
#[derive(JsonSchema)]
#[serde(untagged)]
pub enum WsMessage {
    Client(ClientMessage),
    Server(ServerMessage),
    Spectator(SpectatorMessage),
}

/// What a player sends: JSON text frames (binary frames of the same JSON are read too).
#[derive(JsonSchema)]
#[serde(untagged)]
pub enum ClientMessage {
    Check(Check),
    Ping(Ping),
    JoinPublic(JoinPublic),
    JoinRoom(JoinRoom),
    MatchAct(MatchAct),
    ReplayRequest(ReplayRequest),
}

/// `check` (0): how many players and matches; answered `StatusOk` with both.
#[derive(JsonSchema)]
pub struct Check {
    pub intent: Intent<0>,
}

/// `ping` (1): answered `StatusOk`.
#[derive(JsonSchema)]
pub struct Ping {
    pub intent: Intent<1>,
}

/// `match` (2): join the public room.
#[derive(JsonSchema)]
pub struct JoinPublic {
    pub intent: Intent<2>,
}

/// `room` (3): join or create a named room (`vs:AGENT`, `vs:A,B,C`, `team:AGENT:TAG`,
/// `match:ID:TOKEN`, `ladder:TOKEN`, or any other name).
#[derive(JsonSchema)]
pub struct JoinRoom {
    pub intent: Intent<3>,
    #[schemars(length(min = 1, max = super::protocol::MAX_ROOM_LEN))]
    pub room: String,
}

/// `match_act` (5): this step's action; never answered.
#[derive(JsonSchema)]
pub struct MatchAct {
    pub intent: Intent<5>,
    pub act: Act,
    /// The `i` of the observation frame answered.
    pub turn_id: String,
    pub match_id: Option<String>,
    pub player_id: Option<String>,
}

/// An action id 0-5 (a whole float is read too), or in radio games `[action, word,
/// word]` with words 0-7.
pub struct Act;

impl JsonSchema for Act {
    fn schema_name() -> Cow<'static, str> {
        "Act".into()
    }

    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        let action = json!({ "type": "number", "multipleOf": 1, "minimum": 0, "maximum": 5 });
        let word = json!({ "type": "number", "multipleOf": 1, "minimum": 0, "maximum": 7 });
        json_schema!({
            "description": "An action id 0-5 (Stop, Up, Down, Left, Right, Bomb), or in radio games [action, word, word] with words 0-7",
            "anyOf": [
                action,
                { "type": "array", "prefixItems": [action, word, word], "items": false, "minItems": 3 }
            ]
        })
    }
}

/// `replay` (7): a finished match's replay, answered `ReplayFound` or `ReplayMissing`.
#[derive(JsonSchema)]
pub struct ReplayRequest {
    pub intent: Intent<7>,
    /// A match id (numbers are read as their text).
    #[schemars(with = "ReplayId")]
    pub replay_id: Value,
}

/// A match id: a string, or a number read as its text.
#[derive(JsonSchema)]
#[serde(untagged)]
pub enum ReplayId {
    Text(String),
    Number(f64),
}

/// What a player is sent: text frames, and the JSON of the gzip-compressed binary frames
/// (`ObservationFrame`, `DeadFrame`, `ReplayFound`, `ReplayMissing`).
#[derive(JsonSchema)]
#[serde(untagged)]
pub enum ServerMessage {
    StatusOk(StatusOk),
    StatusFail(StatusFail),
    StatusFull(StatusFull),
    Registered(Registered),
    MatchStart(MatchStart),
    MatchEnd(MatchEnd),
    ObservationFrame(Box<ObservationFrame>),
    DeadFrame(DeadFrame),
    ReplayFound(ReplayFound),
    ReplayMissing(ReplayMissing),
}

/// `status ok` (10): to `check` with `players` and `matches`, to `ping` without.
#[derive(JsonSchema)]
pub struct StatusOk {
    pub intent: Intent<10>,
    /// Players registered (waiting or playing).
    pub players: Option<u64>,
    /// Matches running.
    pub matches: Option<u64>,
}

/// `status fail` (11): a message refused, a match expired, a quota reached; the
/// `error` (ours) says why.
#[derive(JsonSchema)]
pub struct StatusFail {
    pub intent: Intent<11>,
    pub error: Option<String>,
}

/// `status full` (12): no place for another player or match.
#[derive(JsonSchema)]
pub struct StatusFull {
    pub intent: Intent<12>,
}

/// `status reg` (13): registered for a match to come.
#[derive(JsonSchema)]
pub struct Registered {
    pub intent: Intent<13>,
    /// A uuid4.
    pub player_id: String,
    /// The env id of the match to come, e.g. `PommeTeamCompetition-v0`.
    pub mode: String,
}

/// `match_start` (4).
#[derive(JsonSchema)]
pub struct MatchStart {
    pub intent: Intent<4>,
    /// 10 characters of a uuid4.
    pub match_id: String,
}

/// `match_end` (6): a text frame after the last step.
#[derive(JsonSchema)]
pub struct MatchEnd {
    pub intent: Intent<6>,
    /// The seat's final reward: 1, -1 or 0.
    #[schemars(range(min = -1, max = 1))]
    pub reward: i8,
    /// The seat's agent item id, 10 + seat.
    #[schemars(range(min = 10, max = 13))]
    pub agent: u8,
}

/// Every step, to a living seat (a gzip binary frame).
#[derive(JsonSchema)]
pub struct ObservationFrame {
    pub o: WsObservation,
    /// The turn id, five hex digits; the `match_act` answering it carries it.
    #[schemars(regex(pattern = r"^[0-9a-f]{5}$"))]
    pub i: String,
    pub d: Done<false>,
}

/// Every step, to a dead seat (a gzip binary frame).
#[derive(JsonSchema)]
#[schemars(deny_unknown_fields)]
pub struct DeadFrame {
    pub d: Done<true>,
}

/// The observation as the reference server's `resolve_classes` leaves it: item ids as the
/// reference numbers them (0 passage, 1 rigid, 2 wood, 3 bomb, 4 flames, 5 fog, 6-8
/// power-ups, 10-13 agents), the teammate and enemies by name.
#[derive(JsonSchema)]
pub struct WsObservation {
    /// The ids (10-13) of the living agents.
    pub alive: Vec<u8>,
    pub board: Vec<Vec<u8>>,
    pub bomb_blast_strength: Vec<Vec<f64>>,
    pub bomb_life: Vec<Vec<f64>>,
    pub bomb_moving_direction: Vec<Vec<f64>>,
    pub flame_life: Vec<Vec<f64>>,
    pub game_type: u8,
    pub game_env: String,
    /// `[row, col]`.
    pub position: [u8; 2],
    pub blast_strength: u8,
    pub can_kick: bool,
    /// An item name: `Agent0`-`Agent3` or `AgentDummy`.
    pub teammate: String,
    pub ammo: u8,
    pub enemies: Vec<String>,
    pub step_count: u32,
    /// Radio games: the two words (0-7) the teammate sent with its last action.
    #[serde(default)]
    pub message: Option<[u8; 2]>,
}

/// `[10, REPLAY]`: the replay (a gzip binary frame; REPLAY as `GET /replays/{id}`).
pub struct ReplayFound;

impl JsonSchema for ReplayFound {
    fn schema_name() -> Cow<'static, str> {
        "ReplayFound".into()
    }

    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        json_schema!({
            "description": "[10, REPLAY]: the replay (a gzip binary frame; REPLAY as GET /replays/{id} answers it)",
            "type": "array",
            "prefixItems": [{ "const": 10 }, { "type": "object", "required": ["board", "actions", "mode", "reward"] }],
            "items": false,
            "minItems": 2
        })
    }
}

/// `[11]`: no such finished match (a gzip binary frame).
pub struct ReplayMissing;

impl JsonSchema for ReplayMissing {
    fn schema_name() -> Cow<'static, str> {
        "ReplayMissing".into()
    }

    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        json_schema!({
            "description": "[11]: no such finished match, or an id not ^[a-z0-9-]+$ (a gzip binary frame)",
            "type": "array",
            "prefixItems": [{ "const": 11 }],
            "items": false,
            "minItems": 1
        })
    }
}

/// What a spectator of `/spectate/{id}` is sent (text frames).
#[derive(JsonSchema)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum SpectatorMessage {
    /// First: the match's record (as `GET /matches/{id}`).
    Match {
        #[schemars(with = "serde_json::Map<String, Value>")]
        r#match: Value,
    },
    /// Each step: the whole board (the `View` of `/openapi.json`).
    State {
        #[schemars(with = "serde_json::Map<String, Value>")]
        state: Value,
    },
    /// Last, once the result is stored: the record again.
    End {
        #[schemars(with = "serde_json::Map<String, Value>")]
        r#match: Value,
    },
    /// No such match.
    Error { error: String },
}

/// The schemas' document: `WsMessage` at the root, every message under `$defs`.
pub fn document() -> &'static Value {
    static DOC: OnceLock<Value> = OnceLock::new();
    DOC.get_or_init(|| {
        let generator = schemars::generate::SchemaSettings::draft2020_12().into_generator();
        let mut doc = generator.into_root_schema_for::<WsMessage>().to_value();
        doc["$id"] = json!("/schemas/ws.json");
        doc["title"] = json!("Pommerman WebSocket messages (docs/protocol.md)");
        doc
    })
}

/// [`document`] as `GET /schemas/ws.json` answers it (and `docs/schemas/ws.json` holds).
pub fn document_json() -> &'static str {
    static JSON: OnceLock<String> = OnceLock::new();
    JSON.get_or_init(|| {
        let mut text = serde_json::to_string_pretty(document()).expect("a schema serializes");
        text.push('\n');
        text
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ws::protocol::{self, parse_request};

    /// A validator of `$defs/NAME`.
    fn validator(name: &str) -> jsonschema::Validator {
        let mut root = document().clone();
        root["$ref"] = json!(format!("#/$defs/{name}"));
        jsonschema::validator_for(&root).expect("the schema compiles")
    }

    /// The variants of `$defs/NAME` (its `anyOf` or `oneOf`), each resolved.
    fn variants(name: &str) -> Vec<Value> {
        let doc = document();
        let def = &doc["$defs"][name];
        let list = def["anyOf"].as_array().or(def["oneOf"].as_array()).unwrap();
        list.iter()
            .map(|v| match v["$ref"].as_str() {
                Some(r) => doc["$defs"][r.trim_start_matches("#/$defs/")].clone(),
                None => v.clone(),
            })
            .collect()
    }

    /// The intent a variant holds, if it is an object with one.
    fn intent_of(variant: &Value) -> Option<i64> {
        variant["properties"]["intent"]["const"].as_i64()
    }

    /// The constants of `protocol::intent`, read from its source so that a new one
    /// cannot be missed.
    fn intent_constants() -> Vec<(String, i64)> {
        let src = include_str!("protocol.rs");
        let start = src.find("pub mod intent {").expect("the intent module");
        let body = &src[start..start + src[start..].find("\n}").unwrap()];
        let out: Vec<(String, i64)> = body
            .lines()
            .filter_map(|l| {
                let l = l.trim().strip_prefix("pub const ")?;
                let (name, rest) = l.split_once(": i64 = ")?;
                Some((name.to_string(), rest.trim_end_matches(';').parse().ok()?))
            })
            .collect();
        assert!(out.len() >= 12, "read {out:?}");
        out
    }

    /// Every intent constant is some variant's, and every variant's intent a constant.
    #[test]
    fn intents_match_the_protocol() {
        let consts = intent_constants();
        let client: Vec<i64> = variants("ClientMessage")
            .iter()
            .filter_map(intent_of)
            .collect();
        let server: Vec<i64> = variants("ServerMessage")
            .iter()
            .filter_map(intent_of)
            .collect();
        for (name, n) in &consts {
            assert!(
                client.contains(n) || server.contains(n),
                "intent {name} = {n} has no schema"
            );
        }
        for n in client.iter().chain(&server) {
            assert!(
                consts.iter().any(|(_, c)| c == n),
                "a schema's intent {n} is no constant of protocol::intent"
            );
        }
        // Sent by the client or by the server, never both.
        assert!(client.iter().all(|n| !server.contains(n)));
    }

    /// One valid example per client variant, each read by `parse_request`; every intent
    /// that `parse_request` reads has a variant.
    #[test]
    fn client_schema_is_what_the_server_reads() {
        let examples = [
            json!({"intent": 0}),
            json!({"intent": 1}),
            json!({"intent": 2}),
            json!({"intent": 3, "room": "vs:simple"}),
            json!({"intent": 5, "act": 3, "turn_id": "0a1b2", "match_id": "m", "player_id": "p"}),
            json!({"intent": 5, "act": [1, 3, 7], "turn_id": "0a1b2"}),
            json!({"intent": 7, "replay_id": "abc-123"}),
        ];
        let client = validator("ClientMessage");
        let mut covered = Vec::new();
        for e in &examples {
            assert!(client.is_valid(e), "{e} does not validate");
            let text = e.to_string();
            assert!(parse_request(text.as_bytes()).is_ok(), "{e} is not read");
            covered.push(e["intent"].as_i64().unwrap());
        }
        let schema_intents: Vec<i64> = variants("ClientMessage")
            .iter()
            .filter_map(intent_of)
            .collect();
        for n in &schema_intents {
            assert!(covered.contains(n), "no example of client intent {n}");
        }
        // Any intent the server reads (whatever else it needs) has a variant.
        for n in -1..64 {
            let full =
                json!({"intent": n, "room": "r", "act": 0, "turn_id": "t", "replay_id": "x"});
            if parse_request(full.to_string().as_bytes()).is_ok() {
                assert!(
                    schema_intents.contains(&n),
                    "intent {n} is read but has no schema"
                );
            }
        }
        for bad in [
            json!({"intent": 3}),
            json!({"intent": 5, "act": 6, "turn_id": "t"}),
            json!({"intent": 5, "act": [1, 8, 0], "turn_id": "t"}),
            json!({"intent": 9}),
        ] {
            assert!(!client.is_valid(&bad), "{bad} validates");
            assert!(
                parse_request(bad.to_string().as_bytes()).is_err(),
                "{bad} is read"
            );
        }
    }

    /// Every message the protocol's writers make matches exactly one server variant, and
    /// every variant is matched by one of them.
    #[test]
    fn server_schema_is_what_the_server_writes() {
        let game = rules::Game::new(rules::Config::team()).unwrap();
        let state = game.new_initial_state(7);
        let mut obs = rules::Observation::empty(state.board.size());
        state.observe_into(0, &mut obs);
        let gunzip = |bytes: Vec<u8>| {
            let mut text = String::new();
            std::io::Read::read_to_string(&mut flate2::read::GzDecoder::new(&bytes[..]), &mut text)
                .unwrap();
            text
        };
        let replay = json!({"board": [[0]], "actions": [], "mode": "PommeTeamCompetition-v0", "reward": [1, -1, 1, -1]});
        let written: Vec<String> = vec![
            protocol::check_reply(3, 1),
            protocol::ok_reply(),
            protocol::fail_reply("why"),
            protocol::full_reply(),
            protocol::reg_reply("5f0c", "PommeTeamCompetition-v0"),
            protocol::match_start("abcdef0123"),
            protocol::match_end(-1, 2),
            protocol::obs_frame_json(&obs, "0a1b2"),
            gunzip(protocol::dead_frame()),
            gunzip(protocol::replay_frame(Some(&replay.to_string()))),
            gunzip(protocol::replay_frame(None)),
        ];
        let all = variants("ServerMessage");
        let each: Vec<jsonschema::Validator> = all
            .iter()
            .map(|v| {
                let mut root = document().clone();
                root.as_object_mut().unwrap().remove("anyOf");
                for (k, x) in v.as_object().unwrap() {
                    root[k] = x.clone();
                }
                jsonschema::validator_for(&root).unwrap()
            })
            .collect();
        let mut matched = vec![false; all.len()];
        for w in &written {
            let v: Value = serde_json::from_str(w).unwrap_or_else(|e| panic!("{w}: {e}"));
            let hits: Vec<usize> = (0..all.len()).filter(|&i| each[i].is_valid(&v)).collect();
            assert_eq!(hits.len(), 1, "{w} matches variants {hits:?}");
            matched[hits[0]] = true;
        }
        for (i, m) in matched.iter().enumerate() {
            assert!(m, "no written message is variant {}", all[i]);
        }
    }

    /// `docs/schemas/ws.json` is the served document.
    #[test]
    fn committed_copy_is_current() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/schemas/ws.json");
        let committed = std::fs::read_to_string(path).unwrap_or_default();
        if std::env::var_os("POMMER_WRITE_SCHEMAS").is_some() {
            std::fs::write(path, document_json()).unwrap();
            return;
        }
        assert!(
            committed == document_json(),
            "docs/schemas/ws.json is out of date: run POMMER_WRITE_SCHEMAS=1 cargo test --release --workspace --lib -- committed_copy_is_current"
        );
    }
}
