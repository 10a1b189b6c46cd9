//! The messages of the reference's WebSocket match protocol (IonPlayer:
//! `pommerman/network/{client,server}`), read and written byte for byte as its server
//! writes them: JSON in `rapidjson.dumps`' compact form, observation frames and replays
//! gzip-compressed in binary frames, everything else as text frames.

use flate2::write::GzEncoder;
use flate2::{Compress, Compression, Crc, FlushCompress, Status};
use rules::json::ItemNames;
use rules::{Move, Observation};
use serde_json::Value;
use std::io::Write;

/// The reference's `NetworkCommands`.
pub mod intent {
    pub const CHECK: i64 = 0;
    /// Defined by the reference but never answered there; answered `STATUS_OK` here.
    pub const PING: i64 = 1;
    pub const MATCH: i64 = 2;
    pub const ROOM: i64 = 3;
    pub const MATCH_START: i64 = 4;
    pub const MATCH_ACT: i64 = 5;
    pub const MATCH_END: i64 = 6;
    pub const REPLAY: i64 = 7;
    pub const STATUS_OK: i64 = 10;
    pub const STATUS_FAIL: i64 = 11;
    pub const STATUS_FULL: i64 = 12;
    pub const STATUS_REG: i64 = 13;
}

/// One client message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Request {
    /// `{"intent": 0}`: players and matches on the server.
    Check,
    /// `{"intent": 1}`.
    Ping,
    /// `{"intent": 2}`: join the public room.
    Match,
    /// `{"intent": 3, "room": NAME}`: join (or create) a named room.
    Room(String),
    /// `{"intent": 5, "act": A, "turn_id": T, "match_id": M, "player_id": P}`; `A` is an
    /// action id, or `[action, word, word]` in radio games (what the reference's IonPlayer
    /// sends for an agent that talks).
    Act {
        play: Move,
        turn_id: String,
        match_id: Option<String>,
        player_id: Option<String>,
    },
    /// `{"intent": 7, "replay_id": ID}`.
    Replay(String),
}

/// Longest room name accepted (room `vs:` may name three agent servers' URLs).
pub const MAX_ROOM_LEN: usize = 512;

/// Reads one client message (text or the bytes of a binary frame). The error says what is
/// wrong, for a `fail` answer.
pub fn parse_request(bytes: &[u8]) -> Result<Request, String> {
    let v: Value =
        serde_json::from_slice(bytes).map_err(|e| format!("message is not JSON: {e}"))?;
    let Value::Object(m) = &v else {
        return Err("message is not a JSON object".into());
    };
    let intent = match m.get("intent") {
        None => return Err("message has no 'intent'".into()),
        Some(i) => i
            .as_i64()
            .ok_or_else(|| format!("'intent' is not an integer: {i}"))?,
    };
    let string = |key: &str| -> Result<String, String> {
        match m.get(key) {
            Some(Value::String(s)) => Ok(s.clone()),
            Some(other) => Err(format!("'{key}' is not a string: {other}")),
            None => Err(format!("intent {intent} needs '{key}'")),
        }
    };
    let optional = |key: &str| -> Result<Option<String>, String> {
        match m.get(key) {
            None | Some(Value::Null) => Ok(None),
            Some(_) => string(key).map(Some),
        }
    };
    match intent {
        intent::CHECK => Ok(Request::Check),
        intent::PING => Ok(Request::Ping),
        intent::MATCH => Ok(Request::Match),
        intent::ROOM => {
            let room = string("room")?;
            if room.is_empty() || room.len() > MAX_ROOM_LEN {
                return Err(format!("'room' must have 1 to {MAX_ROOM_LEN} bytes"));
            }
            Ok(Request::Room(room))
        }
        intent::MATCH_ACT => {
            let act = m
                .get("act")
                .ok_or_else(|| "intent 5 needs 'act'".to_string())?;
            let play = Move::from_json(act).map_err(|e| format!("'act': {e}"))?;
            Ok(Request::Act {
                play,
                turn_id: string("turn_id")?,
                match_id: optional("match_id")?,
                player_id: optional("player_id")?,
            })
        }
        intent::REPLAY => Ok(Request::Replay(match m.get("replay_id") {
            // The reference formats any value with str(); ids are strings or numbers.
            Some(Value::Number(n)) => n.to_string(),
            _ => string("replay_id")?,
        })),
        other => Err(format!("unknown intent {other}")),
    }
}

/// A JSON string literal (for ids and names, which are ASCII).
fn quoted(s: &str) -> String {
    serde_json::to_string(s).expect("a string serializes")
}

/// `{"intent":10,"players":P,"matches":M}`, the answer to `check`.
pub fn check_reply(players: usize, matches: usize) -> String {
    format!(
        "{{\"intent\":{},\"players\":{players},\"matches\":{matches}}}",
        intent::STATUS_OK
    )
}

/// `{"intent":10}`, the answer to `ping`.
pub fn ok_reply() -> String {
    format!("{{\"intent\":{}}}", intent::STATUS_OK)
}

/// `{"intent":13,"player_id":ID,"mode":ENV}`: registered for a match.
pub fn reg_reply(player_id: &str, mode: &str) -> String {
    format!(
        "{{\"intent\":{},\"player_id\":{},\"mode\":{}}}",
        intent::STATUS_REG,
        quoted(player_id),
        quoted(mode)
    )
}

/// `{"intent":12}`: the server (or the room) is full.
pub fn full_reply() -> String {
    format!("{{\"intent\":{}}}", intent::STATUS_FULL)
}

/// `{"intent":11,"error":WHY}`: the message was refused (the `error` field is ours).
pub fn fail_reply(error: &str) -> String {
    format!(
        "{{\"intent\":{},\"error\":{}}}",
        intent::STATUS_FAIL,
        quoted(error)
    )
}

/// `{"intent":4,"match_id":ID}`: the match starts.
pub fn match_start(match_id: &str) -> String {
    format!(
        "{{\"intent\":{},\"match_id\":{}}}",
        intent::MATCH_START,
        quoted(match_id)
    )
}

/// `{"intent":6,"reward":R,"agent":10+seat}`: the match is over (a text frame, not gzipped).
pub fn match_end(reward: i8, seat: usize) -> String {
    format!(
        "{{\"intent\":{},\"reward\":{reward},\"agent\":{}}}",
        intent::MATCH_END,
        10 + seat
    )
}

/// The uncompressed observation frame `{"o":OBS,"i":TURN,"d":false}` of a living seat, the
/// observation as the reference server's `resolve_classes` leaves it (items by name,
/// arrays as nested lists) in `rapidjson.dumps`' compact form.
pub fn obs_frame_json(obs: &Observation, turn_id: &str) -> String {
    let py = obs.to_json_with(ItemNames::Names);
    let mut out = String::with_capacity(py.len() + 32);
    out.push_str("{\"o\":");
    compact_into(&py, &mut out);
    out.push_str(",\"i\":");
    out.push_str(&quoted(turn_id));
    out.push_str(",\"d\":false}");
    out
}

/// `{"d":true}`, the frame of a dead seat (uncompressed).
pub const DEAD_FRAME_JSON: &str = "{\"d\":true}";

/// The gzip-compressed observation frame of a living seat.
pub fn obs_frame(obs: &Observation, turn_id: &str) -> Vec<u8> {
    gzip(obs_frame_json(obs, turn_id).as_bytes())
}

/// The gzip-compressed frame of a dead seat.
pub fn dead_frame() -> Vec<u8> {
    gzip(DEAD_FRAME_JSON.as_bytes())
}

/// The gzip-compressed answer to `replay`: `[10,REPLAY]`, or `[11]` when there is none.
pub fn replay_frame(replay_json: Option<&str>) -> Vec<u8> {
    match replay_json {
        Some(r) => {
            let mut s = String::with_capacity(r.len() + 8);
            s.push_str(&format!("[{},", intent::STATUS_OK));
            s.push_str(r);
            s.push(']');
            gzip(s.as_bytes())
        }
        None => gzip(format!("[{}]", intent::STATUS_FAIL).as_bytes()),
    }
}

/// `bytes` gzip-compressed (the reference uses `gzip.compress`; any level decompresses the
/// same).
pub fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut enc = GzEncoder::new(
        Vec::with_capacity(bytes.len() / 4 + 64),
        Compression::fast(),
    );
    enc.write_all(bytes).expect("writing to memory");
    enc.finish().expect("writing to memory")
}

/// A gzip writer that keeps its compressor between frames (a new one allocates and clears
/// its tables each time, which costs more than compressing a frame).
pub struct Gzip {
    deflate: Compress,
}

impl Default for Gzip {
    fn default() -> Self {
        Gzip {
            deflate: Compress::new(Compression::fast(), false),
        }
    }
}

/// The gzip member header: deflate, no name, no time, unknown OS.
const GZIP_HEADER: [u8; 10] = [0x1f, 0x8b, 8, 0, 0, 0, 0, 0, 0, 0xff];

impl Gzip {
    /// `bytes` as one gzip member.
    pub fn compress(&mut self, bytes: &[u8]) -> Vec<u8> {
        self.deflate.reset();
        let mut out = Vec::with_capacity(bytes.len() / 3 + 64);
        out.extend_from_slice(&GZIP_HEADER);
        loop {
            let consumed = self.deflate.total_in() as usize;
            if out.capacity() - out.len() < 64 {
                out.reserve(out.capacity());
            }
            let status = self
                .deflate
                .compress_vec(&bytes[consumed..], &mut out, FlushCompress::Finish)
                .expect("deflate into memory");
            if status == Status::StreamEnd {
                break;
            }
        }
        let mut crc = Crc::new();
        crc.update(bytes);
        out.extend_from_slice(&crc.sum().to_le_bytes());
        out.extend_from_slice(&(bytes.len() as u32).to_le_bytes());
        out
    }

    /// The compressed observation frame of a living seat.
    pub fn obs_frame(&mut self, obs: &Observation, turn_id: &str) -> Vec<u8> {
        self.compress(obs_frame_json(obs, turn_id).as_bytes())
    }
}

/// Appends `json` (as serde_json or Python's `json.dumps` writes it) without the spaces
/// outside strings: the compact form `rapidjson.dumps` writes.
pub fn compact_into(json: &str, out: &mut String) {
    let mut in_string = false;
    let mut escaped = false;
    for c in json.chars() {
        if in_string {
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == '"' {
                in_string = false;
            }
        } else if c == '"' {
            in_string = true;
        } else if c == ' ' || c == '\n' {
            continue;
        }
        out.push(c);
    }
}

/// A replay id as the reference accepts it (`^[a-z0-9-]*$`, non-empty here).
pub fn valid_replay_id(id: &str) -> bool {
    !id.is_empty()
        && id.len() <= 64
        && id
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-')
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_parse_and_bad_ones_say_why() {
        assert_eq!(parse_request(br#"{"intent":0}"#), Ok(Request::Check));
        assert_eq!(
            parse_request(br#"{"intent": 3, "room": "abc"}"#),
            Ok(Request::Room("abc".into()))
        );
        assert_eq!(
            parse_request(br#"{"intent":5,"player_id":"p","act":5,"match_id":"m","turn_id":"t"}"#),
            Ok(Request::Act {
                play: Move::silent(rules::Action::Bomb),
                turn_id: "t".into(),
                match_id: Some("m".into()),
                player_id: Some("p".into())
            })
        );
        // IonPlayer sends what its agent returns: a list for an agent that talks.
        assert_eq!(
            parse_request(br#"{"intent":5,"act":[1,3,7],"turn_id":"t"}"#),
            Ok(Request::Act {
                play: Move {
                    action: rules::Action::Up,
                    message: Some([3, 7])
                },
                turn_id: "t".into(),
                match_id: None,
                player_id: None
            })
        );
        assert!(
            parse_request(br#"{"intent":5,"act":[1,3,8],"turn_id":"t"}"#)
                .unwrap_err()
                .contains("'act': 8 is not a word 0..=7")
        );
        assert!(parse_request(b"nope").unwrap_err().contains("not JSON"));
        assert!(parse_request(b"[1]").unwrap_err().contains("object"));
        assert!(parse_request(br#"{"intent":"0"}"#)
            .unwrap_err()
            .contains("integer"));
        assert_eq!(
            parse_request(br#"{"intent":42}"#).unwrap_err(),
            "unknown intent 42"
        );
        assert!(parse_request(br#"{"intent":5,"act":6,"turn_id":"t"}"#)
            .unwrap_err()
            .contains("act"));
        assert!(parse_request(br#"{"intent":3}"#)
            .unwrap_err()
            .contains("room"));
    }

    #[test]
    fn room_names_are_bounded() {
        let room = |n: usize| format!(r#"{{"intent":3,"room":"{}"}}"#, "r".repeat(n));
        assert_eq!(
            parse_request(room(MAX_ROOM_LEN).as_bytes()),
            Ok(Request::Room("r".repeat(MAX_ROOM_LEN)))
        );
        for n in [0, MAX_ROOM_LEN + 1] {
            assert_eq!(
                parse_request(room(n).as_bytes()).unwrap_err(),
                format!("'room' must have 1 to {MAX_ROOM_LEN} bytes")
            );
        }
    }

    #[test]
    fn the_kept_compressor_writes_gzip_that_decompresses() {
        use std::io::Read;
        let mut gz = Gzip::default();
        for text in ["", "{\"d\":true}", &"abc".repeat(5000)] {
            for _ in 0..2 {
                let bytes = gz.compress(text.as_bytes());
                let mut back = String::new();
                flate2::read::GzDecoder::new(&bytes[..])
                    .read_to_string(&mut back)
                    .unwrap();
                assert_eq!(back, text);
            }
        }
    }

    #[test]
    fn replies_are_compact_as_rapidjson_writes_them() {
        assert_eq!(
            check_reply(3, 1),
            r#"{"intent":10,"players":3,"matches":1}"#
        );
        assert_eq!(
            reg_reply("ab-1", "PommeTeamCompetition-v0"),
            r#"{"intent":13,"player_id":"ab-1","mode":"PommeTeamCompetition-v0"}"#
        );
        assert_eq!(match_end(-1, 2), r#"{"intent":6,"reward":-1,"agent":12}"#);
        assert_eq!(full_reply(), r#"{"intent":12}"#);
        let mut s = String::new();
        compact_into(r#"{"a": [1, 2.0], "b": "x: y, z\" ", "c": true}"#, &mut s);
        assert_eq!(s, r#"{"a":[1,2.0],"b":"x: y, z\" ","c":true}"#);
    }
}
