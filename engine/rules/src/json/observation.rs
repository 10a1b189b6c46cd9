//! Observations in the reference's JSON: written as `PommermanJSONEncoder` writes them for
//! HTTP agents, and read — from text or from a parsed value, by one reader — as the
//! reference's agents receive them.

use super::capture::{self, At, Capture, Grid, List, Scalar, Seed};
use super::scan::{Bail, Scan, Scanner};
use super::{bad, pos, to_py_string, JsonError};
use crate::action::Action;
use crate::board::Board;
use crate::config::{
    GameType, GAME_ENV_V0, MAX_AGENTS, MAX_BOARD_SIZE, MAX_CELLS, RADIO_NUM_WORDS,
};
use crate::item::Item;
use crate::observation::{ObsBomb, ObsFlame, Observation};
use crate::state::Message;
use serde::de::{IgnoredAny, MapAccess};
use serde::ser::{SerializeMap, SerializeSeq};
use serde::{Serialize, Serializer};
use serde_json::Value;
use std::borrow::Cow;

/// How an observation names items in `teammate` and `enemies`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ItemNames {
    /// Item ids, as `PommermanJSONEncoder` writes them for HTTP agents.
    Ids,
    /// Item names (`"Agent1"`), as the reference's network server writes them.
    Names,
}

/// A `size`×`size` grid written as a list of rows, cell `i` (row-major) given by `cell`.
struct Rows<'a, T, F: Fn(usize) -> T> {
    size: usize,
    cell: &'a F,
}

impl<T: Serialize, F: Fn(usize) -> T> Serialize for Rows<'_, T, F> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut rows = s.serialize_seq(Some(self.size))?;
        for r in 0..self.size {
            rows.serialize_element(&Row {
                start: r * self.size,
                size: self.size,
                cell: self.cell,
            })?;
        }
        rows.end()
    }
}

struct Row<'a, T, F: Fn(usize) -> T> {
    start: usize,
    size: usize,
    cell: &'a F,
}

impl<T: Serialize, F: Fn(usize) -> T> Serialize for Row<'_, T, F> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut row = s.serialize_seq(Some(self.size))?;
        for c in 0..self.size {
            row.serialize_element(&(self.cell)(self.start + c))?;
        }
        row.end()
    }
}

/// An observation as `PommermanJSONEncoder` writes it, items named as asked.
struct ObsJson<'a>(&'a Observation, ItemNames);

impl Serialize for ObsJson<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let o = self.0;
        let d = o.to_dense();
        let size = o.board.size() as usize;
        let cells = o.board.cells();
        fn float<T: Copy + Into<f64>>(a: &[T; MAX_CELLS]) -> impl Fn(usize) -> f64 + '_ {
            move |i: usize| a[i].into()
        }
        let item = |i: Item| match self.1 {
            ItemNames::Ids => Value::from(i.id()),
            ItemNames::Names => Value::from(i.name()),
        };
        let mut m = s.serialize_map(Some(15 + o.message.is_some() as usize))?;
        m.serialize_entry("alive", &o.alive.iter().map(|i| i.id()).collect::<Vec<_>>())?;
        m.serialize_entry(
            "board",
            &Rows {
                size,
                cell: &|i| cells[i],
            },
        )?;
        m.serialize_entry(
            "bomb_blast_strength",
            &Rows {
                size,
                cell: &float(&d.bomb_blast_strength),
            },
        )?;
        m.serialize_entry(
            "bomb_life",
            &Rows {
                size,
                cell: &float(&d.bomb_life),
            },
        )?;
        m.serialize_entry(
            "bomb_moving_direction",
            &Rows {
                size,
                cell: &float(&d.bomb_moving_direction),
            },
        )?;
        m.serialize_entry(
            "flame_life",
            &Rows {
                size,
                cell: &float(&d.flame_life),
            },
        )?;
        m.serialize_entry("game_type", &o.game_type.id())?;
        m.serialize_entry("game_env", &o.game_env)?;
        m.serialize_entry("position", &pos(o.position))?;
        m.serialize_entry("blast_strength", &o.blast_strength)?;
        m.serialize_entry("can_kick", &o.can_kick)?;
        m.serialize_entry("teammate", &item(o.teammate))?;
        m.serialize_entry("ammo", &o.ammo)?;
        m.serialize_entry(
            "enemies",
            &o.enemies.iter().map(|&e| item(e)).collect::<Vec<_>>(),
        )?;
        m.serialize_entry("step_count", &o.step_count)?;
        if let Some(message) = &o.message {
            m.serialize_entry("message", message)?;
        }
        m.end()
    }
}

impl Observation {
    /// The observation as the reference's `PommermanJSONEncoder` writes it for its HTTP
    /// agents (`HttpAgent.act`), byte for byte.
    pub fn to_json(&self) -> String {
        self.to_json_with(ItemNames::Ids)
    }

    /// The observation JSON with teammate and enemies written as ids or names.
    pub fn to_json_with(&self, names: ItemNames) -> String {
        to_py_string(&ObsJson(self, names))
    }

    /// The observation as a JSON value (as [`Observation::to_json`] writes it).
    pub fn to_json_value(&self) -> Value {
        serde_json::from_str(&self.to_json()).expect("own JSON parses")
    }

    /// Reads an observation dict as the reference's agents receive it: arrays as nested
    /// lists (ints or floats), teammate and enemies as ids or names. The text is read
    /// straight into the observation's fields (no `serde_json::Value` is built): by the
    /// byte scanner of `scan.rs` where it can, else through serde, to the same values and
    /// errors.
    pub fn from_json(text: &str) -> Result<Observation, JsonError> {
        let mut w = Wire::default();
        match scanned(text, &mut w) {
            Ok(()) => w.read(),
            Err(Bail) => from_json_serde(text),
        }
    }

    /// [`Observation::from_json`] from a parsed value: the same reader, the same errors.
    pub fn from_json_value(value: &Value) -> Result<Observation, JsonError> {
        capture::from_value::<Fields>(value).read()
    }
}

// ---------------------------------------------------------------------------------------
// Reading
// ---------------------------------------------------------------------------------------

/// [`Observation::from_json`] through serde alone.
fn from_json_serde(text: &str) -> Result<Observation, JsonError> {
    capture::from_text::<Fields>(text)?.read()
}

/// The fields of the observation dict `text`, scanned into `w`.
fn scanned<'a>(text: &'a str, w: &mut Wire<'a>) -> Result<(), Bail> {
    let mut s = Scanner::new(text);
    s.object(|s, key| w.set(key, s))?;
    s.end()
}

/// Where the values of an observation dict's fields come from: serde's map of the text or
/// of a parsed value, or the scanner.
trait Values<'de> {
    type Error;
    /// The next field's value as capture `T`.
    fn value<T: Capture<'de> + Scan<'de>>(&mut self) -> Result<T, Self::Error>;
    /// Skips the next field's value.
    fn skip(&mut self) -> Result<(), Self::Error>;
}

impl<'de, A: MapAccess<'de>> Values<'de> for A {
    type Error = A::Error;
    fn value<T: Capture<'de> + Scan<'de>>(&mut self) -> Result<T, A::Error> {
        self.next_value_seed(Seed::new())
    }
    fn skip(&mut self) -> Result<(), A::Error> {
        self.next_value::<IgnoredAny>().map(drop)
    }
}

impl<'de> Values<'de> for Scanner<'de> {
    type Error = Bail;
    fn value<T: Capture<'de> + Scan<'de>>(&mut self) -> Result<T, Bail> {
        T::scan(self)
    }
    fn skip(&mut self) -> Result<(), Bail> {
        self.skip(0)
    }
}

/// An observation dict as captured; or, for anything but an object, its kind.
enum Fields<'a> {
    Object(Box<Wire<'a>>),
    Not(&'static str),
}

/// The captured fields, each `None` until seen (a key given twice keeps its last value, as
/// a parsed `Value` does).
#[derive(Default)]
struct Wire<'a> {
    alive: Option<List<'a, MAX_AGENTS>>,
    board: Option<Grid>,
    bomb_blast_strength: Option<Grid>,
    bomb_life: Option<Grid>,
    bomb_moving_direction: Option<Grid>,
    flame_life: Option<Grid>,
    game_type: Option<Scalar<'a>>,
    game_env: Option<Scalar<'a>>,
    position: Option<List<'a, 2>>,
    blast_strength: Option<Scalar<'a>>,
    can_kick: Option<Scalar<'a>>,
    teammate: Option<Scalar<'a>>,
    ammo: Option<Scalar<'a>>,
    enemies: Option<List<'a, 3>>,
    step_count: Option<Scalar<'a>>,
    message: Option<List<'a, RADIO_NUM_WORDS>>,
}

impl<'de> Capture<'de> for Fields<'de> {
    fn scalar(value: Scalar<'de>) -> Self {
        Fields::Not(value.kind())
    }
    fn object<A: MapAccess<'de>>(mut map: A) -> Result<Self, A::Error> {
        let mut w = Box::<Wire>::default();
        while let Some(key) = map.next_key_seed(Seed::<Scalar>::new())? {
            // JSON keys are strings.
            let key = match &key {
                Scalar::Str(name) => name.as_ref(),
                _ => "",
            };
            w.set(key, &mut map)?;
        }
        Ok(Fields::Object(w))
    }
}

impl<'a> Wire<'a> {
    /// Captures the value of field `key` from `values` (skips it for a key the observation
    /// does not use).
    fn set<V: Values<'a>>(&mut self, key: &str, values: &mut V) -> Result<(), V::Error> {
        match key {
            "alive" => self.alive = Some(values.value()?),
            "board" => self.board = Some(values.value()?),
            "bomb_blast_strength" => self.bomb_blast_strength = Some(values.value()?),
            "bomb_life" => self.bomb_life = Some(values.value()?),
            "bomb_moving_direction" => self.bomb_moving_direction = Some(values.value()?),
            "flame_life" => self.flame_life = Some(values.value()?),
            "game_type" => self.game_type = Some(values.value()?),
            "game_env" => self.game_env = Some(values.value()?),
            "position" => self.position = Some(values.value()?),
            "blast_strength" => self.blast_strength = Some(values.value()?),
            "can_kick" => self.can_kick = Some(values.value()?),
            "teammate" => self.teammate = Some(values.value()?),
            "ammo" => self.ammo = Some(values.value()?),
            "enemies" => self.enemies = Some(values.value()?),
            "step_count" => self.step_count = Some(values.value()?),
            "message" => self.message = Some(values.value()?),
            _ => values.skip()?,
        }
        Ok(())
    }
}

/// The captured field `key`, which the observation must have.
fn required<'w, T>(field: &'w Option<T>, key: &str) -> Result<&'w T, JsonError> {
    field.as_ref().ok_or_else(|| bad(key, "missing"))
}

impl Fields<'_> {
    /// The observation the fields describe, checked field by field.
    fn read(self) -> Result<Observation, JsonError> {
        match self {
            Fields::Object(w) => w.read(),
            Fields::Not(kind) => Err(bad("obs", format!("expected an object, found {kind}"))),
        }
    }
}

impl Wire<'_> {
    /// The observation the fields describe, checked field by field.
    fn read(&self) -> Result<Observation, JsonError> {
        let board = self.board()?;
        let mut obs = Observation::empty(board.size());
        obs.board = board;
        self.read_scalars(&mut obs)?;
        self.read_agents(&mut obs)?;
        self.read_bombs_and_flames(&mut obs)?;
        obs.message = self.message()?;
        Ok(obs)
    }

    /// The board, whose number of rows gives the observation's board size.
    fn board(&self) -> Result<Board, JsonError> {
        let grid = required(&self.board, "board")?;
        let size = grid.rows("board")?;
        if !(2..=MAX_BOARD_SIZE).contains(&size) {
            return Err(bad(
                "board",
                format!("has {size} rows, boards have 2..={MAX_BOARD_SIZE}"),
            ));
        }
        capture::board(grid, "board", size as u8, "the board has")
    }

    /// The game type, the env, the step and the observer's own stats.
    fn read_scalars(&self, obs: &mut Observation) -> Result<(), JsonError> {
        let size = obs.board.size();
        let game_type_id =
            capture::int(required(&self.game_type, "game_type")?.num(), "game_type")?;
        obs.game_type = u8::try_from(game_type_id)
            .ok()
            .and_then(GameType::from_id)
            .ok_or_else(|| {
                bad(
                    "game_type",
                    format!(
                        "unknown game type {game_type_id} (1 FFA, 2 Team, 3 TeamRadio, 4 OneVsOne)"
                    ),
                )
            })?;
        obs.game_env = match &self.game_env {
            Some(Scalar::Str(s)) if s == GAME_ENV_V0 => Cow::Borrowed(GAME_ENV_V0),
            Some(Scalar::Str(s)) => Cow::Owned(s.to_string()),
            Some(other) => {
                return Err(bad(
                    "game_env",
                    format!("expected a string, found {}", other.kind()),
                ))
            }
            None => Cow::Borrowed(GAME_ENV_V0),
        };
        obs.step_count = match &self.step_count {
            Some(v) => capture::int_in(v, "step_count", 0, u32::MAX as i64)? as u32,
            None => 0,
        };
        obs.position = capture::position(required(&self.position, "position")?, "position", size)?;
        obs.ammo = capture::int_in(required(&self.ammo, "ammo")?, "ammo", 0, 255)? as u8;
        obs.blast_strength = capture::int_in(
            required(&self.blast_strength, "blast_strength")?,
            "blast_strength",
            0,
            255,
        )? as u8;
        obs.can_kick = capture::boolean(required(&self.can_kick, "can_kick")?, "can_kick")?;
        Ok(())
    }

    /// The teammate, the enemies and the agents alive.
    fn read_agents(&self, obs: &mut Observation) -> Result<(), JsonError> {
        obs.teammate = capture::item(required(&self.teammate, "teammate")?, "teammate")?;
        let (len, enemies) = required(&self.enemies, "enemies")?.items("enemies")?;
        if len > 3 {
            return Err(bad("enemies", format!("{len} enemies, at most 3")));
        }
        for (i, e) in enemies.iter().enumerate() {
            obs.enemies.push(capture::item(e, At("enemies", i))?);
        }
        let (len, alive) = required(&self.alive, "alive")?.items("alive")?;
        if len > MAX_AGENTS {
            return Err(bad("alive", format!("{len} agents, at most {MAX_AGENTS}")));
        }
        for (i, a) in alive.iter().enumerate() {
            let item = capture::item(a, At("alive", i))?;
            if item.agent_seat().is_none() {
                return Err(bad(
                    format!("alive[{i}]"),
                    format!("{item} is not an agent"),
                ));
            }
            obs.alive.push(item);
        }
        Ok(())
    }

    /// The radio message, in radio games' observations.
    fn message(&self) -> Result<Option<Message>, JsonError> {
        let Some(list) = &self.message else {
            return Ok(None);
        };
        let (len, words) = list.items("message")?;
        if len != RADIO_NUM_WORDS {
            return Err(bad(
                "message",
                format!("{len} words, a radio message has {RADIO_NUM_WORDS}"),
            ));
        }
        let mut out = [0; RADIO_NUM_WORDS];
        for (i, (o, w)) in out.iter_mut().zip(words).enumerate() {
            *o = capture::int_in(w, At("message", i), 0, 255)? as u8;
        }
        Ok(Some(out))
    }

    /// The bombs and flames in view, from the per-cell arrays. A bomb's blast strength is
    /// at least 1, so a cell holds one where its strength or its life is not 0 (a loaded
    /// bomb's life may be 0 or below); a flame where its life is not 0, or where the board
    /// shows flames (a loaded flame of life -1 shows 0).
    fn read_bombs_and_flames(&self, obs: &mut Observation) -> Result<(), JsonError> {
        let size = obs.board.size();
        let (byte, life) = ((0, 255), (i16::MIN.into(), i16::MAX.into()));
        let blast = grid(&self.bomb_blast_strength, "bomb_blast_strength", size, byte)?;
        let bomb_life = grid(&self.bomb_life, "bomb_life", size, life)?;
        let moving = grid(
            &self.bomb_moving_direction,
            "bomb_moving_direction",
            size,
            byte,
        )?;
        let flame = grid(&self.flame_life, "flame_life", size, life)?;
        for i in 0..size as usize * size as usize {
            let p = obs.board.position(i);
            if blast[i] > 0 || bomb_life[i] != 0 {
                let moving = match moving[i] {
                    0 => None,
                    dir @ 1..=4 => Action::from_id(dir as u8),
                    dir => {
                        return Err(bad(
                            format!("bomb_moving_direction[{}][{}]", p.row, p.col),
                            format!("{dir} is not a direction (0 none, 1-4)"),
                        ))
                    }
                };
                obs.bombs.push(ObsBomb {
                    position: p,
                    blast_strength: blast[i] as u8,
                    life: bomb_life[i],
                    moving,
                });
            }
            if flame[i] != 0 || obs.board.get(p) == Item::Flames {
                obs.flames.push(ObsFlame {
                    position: p,
                    life: flame[i],
                });
            }
        }
        Ok(())
    }
}

/// The per-cell array `key`: `size`×`size` whole numbers in `lo..=hi`, row-major.
fn grid(
    field: &Option<Grid>,
    key: &str,
    size: u8,
    (lo, hi): (i64, i64),
) -> Result<[i16; MAX_CELLS], JsonError> {
    let grid = required(field, key)?;
    if let Some(out) = grid.plain_cells(size, lo, hi) {
        return Ok(out);
    }
    let mut out = [0i16; MAX_CELLS];
    grid.each_cell(key, size, "the board has", |r, c, v, path| {
        out[r * size as usize + c] = capture::in_range(v, path, lo, hi)? as i16;
        Ok(())
    })?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    /// The recorded reference games (`tests/fixtures/conformance`).
    fn recorded_games() -> Vec<PathBuf> {
        let dir =
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/conformance");
        let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
            .expect("fixtures directory")
            .map(|e| e.expect("entry").path())
            .filter(|p| p.to_string_lossy().ends_with(".jsonl.gz"))
            .collect();
        files.sort();
        files
    }

    /// Calls `f` with each observation recorded in one game file, a game at a time (all
    /// of a file's games as parsed values take gigabytes).
    fn each_observation(file: &std::path::Path, mut f: impl FnMut(&Value)) {
        use std::io::BufRead;
        let gz = flate2::read::MultiGzDecoder::new(std::fs::File::open(file).unwrap());
        for line in std::io::BufReader::new(gz).lines() {
            let game: crate::conform::Trace = serde_json::from_str(&line.unwrap()).unwrap();
            game.steps
                .iter()
                .flat_map(|s| s.obs.iter().flatten())
                .for_each(&mut f);
        }
    }

    /// The reader's answer for `text`, and serde's alone: the same observation, or the same
    /// error.
    fn same(text: &str) {
        match (Observation::from_json(text), from_json_serde(text)) {
            (Ok(a), Ok(b)) => assert_eq!(a, b, "{text}"),
            (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string(), "{text}"),
            (a, b) => panic!("{text}\nscanned: {a:?}\nserde: {b:?}"),
        }
    }

    #[test]
    fn the_scanner_reads_every_recorded_observation_as_serde_does() {
        let mut read = 0;
        for file in recorded_games() {
            each_observation(&file, |value| {
                let obs = Observation::from_json_value(value).expect("a recorded observation");
                // As recorded, as the reference's HTTP agents get it (ids or names), pretty.
                for text in [
                    value.to_string(),
                    obs.to_json(),
                    obs.to_json_with(ItemNames::Names),
                    serde_json::to_string_pretty(value).unwrap(),
                ] {
                    assert!(scanned(&text, &mut Wire::default()).is_ok(), "{text}");
                    assert_eq!(Observation::from_json(&text).unwrap(), obs, "{text}");
                }
                read += 1;
            });
        }
        assert!(read > 10_000, "{read} observations");
    }

    #[test]
    fn the_scanner_accepts_and_refuses_what_serde_does_with_the_same_errors() {
        // A free-for-all, a team and a radio game's observation (with a message), some 100
        // steps into the first game.
        let picks: Vec<Value> = ["ffa_simple", "team_simple", "radio_simple"]
            .iter()
            .map(|game| {
                let dir = recorded_games();
                let file = dir.iter().find(|f| f.to_string_lossy().contains(game));
                let mut all = Vec::new();
                each_observation(file.expect("a recorded game"), |o| {
                    if all.len() < 400 {
                        all.push(o.clone())
                    }
                });
                all.pop().expect("observations")
            })
            .collect();
        let edits = [
            "",
            " ",
            "-",
            "0",
            "1",
            "7",
            ".",
            ".5",
            ".0",
            "e1",
            "E-2",
            "\"",
            "\\",
            "\\n",
            ",",
            "]",
            "[",
            "}",
            "{",
            ":",
            "null",
            "true",
            "fals",
            "99999",
            "1e400",
            "1.0",
            "-0",
            "\u{1}",
            "é",
            "[1]",
            "{\"a\":1}",
            "12345678901234567890",
            // The bounds of a grid cell (i16) and of its five-digit loop.
            "32767",
            "32768",
            "-32768",
            "-32769",
            "100000",
            "-0.0",
            "2.00",
            "2.01",
        ];
        // As the reference writes them and as serde does (no spaces): rows are read in
        // both forms at a stride (`Scanner::uniform_row`).
        let texts = picks.iter().flat_map(|value| {
            let text = Observation::from_json_value(value).unwrap().to_json();
            let compact = serde_json::from_str::<Value>(&text).unwrap().to_string();
            [text, compact]
        });
        for text in texts {
            same(&text);
            for at in (0..text.len()).filter(|&at| text.is_char_boundary(at)) {
                let next = (at + 1..=text.len()).find(|&e| text.is_char_boundary(e));
                // Each edit at every fourth place, each place with a quarter of the edits.
                for edit in edits.iter().skip(at % 4).step_by(4) {
                    same(&format!("{}{edit}{}", &text[..at], &text[at..]));
                    if let Some(next) = next {
                        same(&format!("{}{edit}{}", &text[..at], &text[next..]));
                    }
                }
            }
        }
        for text in [
            "",
            "{}",
            "[]",
            "1",
            "{\"board\": []}",
            "{\"extra\": [[[{}]]]}",
        ] {
            same(text);
        }
    }
}
