//! The reference's JSON forms: the game state of `Pomme.get_json_info()` (each value a JSON
//! string) and its decoded form, and observations as `PommermanJSONEncoder` writes them for
//! HTTP agents. Output is formatted as Python's `json.dumps` formats it (`", "` and `": "`),
//! so it matches the reference byte for byte. Input is checked and every error names the
//! field that is wrong.

use crate::action::Action;
use crate::board::Board;
use crate::config::{GameType, Rules, MAX_AGENTS, MAX_BOARD_SIZE};
use crate::item::Item;
use crate::observation::{ObsBomb, ObsFlame, Observation};
use crate::position::Position;
use crate::state::{Agent, Bomb, Flame, HiddenItem, State, MAX_BOMBS, MAX_FLAMES};
use serde::ser::{SerializeMap, SerializeSeq};
use serde::{Serialize, Serializer};
use serde_json::{Map, Value};
use std::borrow::Cow;
use std::io;

/// Bad JSON input: the text does not parse, or a field holds a value the game cannot take.
#[derive(Debug, thiserror::Error)]
pub enum JsonError {
    #[error("invalid JSON: {0}")]
    Syntax(#[from] serde_json::Error),
    #[error("{field}: {problem}")]
    Field { field: String, problem: String },
}

fn bad(field: impl Into<String>, problem: impl Into<String>) -> JsonError {
    JsonError::Field {
        field: field.into(),
        problem: problem.into(),
    }
}

/// The formatting of Python's `json.dumps` with default separators.
#[derive(Clone, Copy, Default)]
pub struct PyFormatter;

impl serde_json::ser::Formatter for PyFormatter {
    fn begin_array_value<W: ?Sized + io::Write>(
        &mut self,
        w: &mut W,
        first: bool,
    ) -> io::Result<()> {
        if first {
            Ok(())
        } else {
            w.write_all(b", ")
        }
    }
    fn begin_object_key<W: ?Sized + io::Write>(
        &mut self,
        w: &mut W,
        first: bool,
    ) -> io::Result<()> {
        if first {
            Ok(())
        } else {
            w.write_all(b", ")
        }
    }
    fn begin_object_value<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        w.write_all(b": ")
    }
}

/// `value` as Python's `json.dumps(value)` writes it.
pub fn to_py_string<T: Serialize + ?Sized>(value: &T) -> String {
    let mut out = Vec::with_capacity(256);
    let mut ser = serde_json::Serializer::with_formatter(&mut out, PyFormatter);
    value
        .serialize(&mut ser)
        .expect("serializing to memory cannot fail");
    String::from_utf8(out).expect("serde_json writes UTF-8")
}

// ---------------------------------------------------------------------------------------
// Writing
// ---------------------------------------------------------------------------------------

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

fn pos(p: Position) -> [u8; 2] {
    [p.row, p.col]
}

/// The keys of `get_json_info()`, in the reference's order.
pub const STATE_KEYS: [&str; 8] = [
    "board_size",
    "step_count",
    "board",
    "agents",
    "bombs",
    "flames",
    "items",
    "intended_actions",
];

impl State {
    /// The decoded form of `get_json_info()` (each value parsed), without `intended_actions`:
    /// what the conformance traces record as a state. Keys in the reference's order.
    pub fn to_json_value(&self) -> Value {
        let agents: Vec<Value> = self
            .agents()
            .iter()
            .enumerate()
            .map(|(id, a)| {
                serde_json::json!({
                    "agent_id": id, "is_alive": a.alive, "position": pos(a.position),
                    "ammo": a.ammo, "blast_strength": a.blast_strength, "can_kick": a.can_kick,
                })
            })
            .collect();
        let bombs: Vec<Value> = self
            .bombs
            .iter()
            .map(|b| {
                serde_json::json!({
                    "position": pos(b.position), "bomber_id": b.bomber, "life": b.life,
                    "blast_strength": b.blast_strength, "moving_direction": b.moving.map(Action::id),
                })
            })
            .collect();
        let flames: Vec<Value> = self
            .flames
            .iter()
            .map(|f| serde_json::json!({"position": pos(f.position), "life": f.life}))
            .collect();
        let items: Vec<Value> = self
            .items
            .iter()
            .map(|h| serde_json::json!([pos(h.position), h.item.id()]))
            .collect();
        serde_json::json!({
            "board_size": self.board.size(),
            "step_count": self.step_count,
            "board": self.board.to_rows(),
            "agents": agents,
            "bombs": bombs,
            "flames": flames,
            "items": items,
        })
    }

    /// The decoded form as text, formatted as Python's `json.dumps` formats it.
    pub fn to_json_string(&self) -> String {
        to_py_string(&self.to_json_value())
    }

    /// The reference's `get_json_info()`: an object whose values are JSON strings, each
    /// written as the reference writes it. `intended_actions` are the actions of the step
    /// that led here (the reference's `_intended_actions`; empty before the first step).
    pub fn to_json_info(&self, intended_actions: &[Action]) -> Map<String, Value> {
        let Value::Object(decoded) = self.to_json_value() else {
            unreachable!("an object")
        };
        let mut m: Map<String, Value> = decoded
            .into_iter()
            .map(|(k, v)| (k, Value::String(to_py_string(&v))))
            .collect();
        let actions: Vec<u8> = intended_actions.iter().map(|a| a.id()).collect();
        m.insert(
            "intended_actions".into(),
            Value::String(to_py_string(&actions)),
        );
        m
    }

    /// [`State::to_json_info`] as one JSON text.
    pub fn to_json_info_string(&self, intended_actions: &[Action]) -> String {
        to_py_string(&self.to_json_info(intended_actions))
    }
}

// ---------------------------------------------------------------------------------------
// Reading
// ---------------------------------------------------------------------------------------

fn field<'a>(obj: &'a Map<String, Value>, key: &str, path: &str) -> Result<&'a Value, JsonError> {
    obj.get(key).ok_or_else(|| bad(join(path, key), "missing"))
}

fn join(path: &str, key: &str) -> String {
    if path.is_empty() {
        key.to_string()
    } else {
        format!("{path}.{key}")
    }
}

/// A whole number (the reference writes some as floats, e.g. `9.0`).
fn int(v: &Value, path: &str) -> Result<i64, JsonError> {
    if let Some(i) = v.as_i64() {
        return Ok(i);
    }
    match v.as_f64() {
        Some(f) if f.fract() == 0.0 && f.abs() < 1e15 => Ok(f as i64),
        Some(f) => Err(bad(path, format!("{f} is not a whole number"))),
        None => Err(bad(path, format!("expected a number, found {}", kind(v)))),
    }
}

fn int_in(v: &Value, path: &str, lo: i64, hi: i64) -> Result<i64, JsonError> {
    let i = int(v, path)?;
    if i < lo || i > hi {
        return Err(bad(path, format!("{i} is outside {lo}..={hi}")));
    }
    Ok(i)
}

fn boolean(v: &Value, path: &str) -> Result<bool, JsonError> {
    match v {
        Value::Bool(b) => Ok(*b),
        // numpy bools and 0/1 ints both mean a flag.
        Value::Number(_) => Ok(int_in(v, path, 0, 1)? == 1),
        _ => Err(bad(
            path,
            format!("expected true or false, found {}", kind(v)),
        )),
    }
}

fn array<'a>(v: &'a Value, path: &str) -> Result<&'a Vec<Value>, JsonError> {
    v.as_array()
        .ok_or_else(|| bad(path, format!("expected a list, found {}", kind(v))))
}

fn object<'a>(v: &'a Value, path: &str) -> Result<&'a Map<String, Value>, JsonError> {
    v.as_object()
        .ok_or_else(|| bad(path, format!("expected an object, found {}", kind(v))))
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "a list",
        Value::Object(_) => "an object",
    }
}

fn position(v: &Value, path: &str, size: u8) -> Result<Position, JsonError> {
    let a = array(v, path)?;
    if a.len() != 2 {
        return Err(bad(
            path,
            format!("a position has 2 coordinates, found {}", a.len()),
        ));
    }
    let r = int(&a[0], &format!("{path}[0]"))?;
    let c = int(&a[1], &format!("{path}[1]"))?;
    if r < 0 || c < 0 || r >= size as i64 || c >= size as i64 {
        return Err(bad(
            path,
            format!("[{r}, {c}] is off the {size}x{size} board"),
        ));
    }
    Ok(Position::new(r as u8, c as u8))
}

/// Visits each cell of `v`, a list of `size` rows of `size` cells, with its row, column and
/// path; `whose` names where the size comes from in error messages.
fn each_cell(
    v: &Value,
    path: &str,
    size: u8,
    whose: &str,
    mut visit: impl FnMut(usize, usize, &Value, &dyn Fn() -> String) -> Result<(), JsonError>,
) -> Result<(), JsonError> {
    let rows = array(v, path)?;
    if rows.len() != size as usize {
        return Err(bad(
            path,
            format!("has {} rows, {whose} {size}", rows.len()),
        ));
    }
    for (r, row) in rows.iter().enumerate() {
        let rp = format!("{path}[{r}]");
        let cells = array(row, &rp)?;
        if cells.len() != size as usize {
            return Err(bad(
                rp,
                format!("has {} cells, {whose} {size}", cells.len()),
            ));
        }
        for (c, cell) in cells.iter().enumerate() {
            visit(r, c, cell, &|| format!("{path}[{r}][{c}]"))?;
        }
    }
    Ok(())
}

/// A board of item ids; `size` rows of `size` cells.
fn board(v: &Value, path: &str, size: u8) -> Result<Board, JsonError> {
    let mut b = Board::new(size);
    each_cell(v, path, size, "board_size says", |r, c, cell, cp| {
        let id = int(cell, &cp())?;
        let item = u8::try_from(id)
            .ok()
            .and_then(Item::from_id)
            .ok_or_else(|| bad(cp(), format!("unknown item id {id} (ids are 0..=13)")))?;
        b.set(Position::new(r as u8, c as u8), item);
        Ok(())
    })?;
    Ok(b)
}

/// Parses `text` as JSON, and each value of an object that is itself a JSON string (the
/// `get_json_info()` form) as JSON too.
fn decode_object(text: &str) -> Result<Map<String, Value>, JsonError> {
    let v: Value = serde_json::from_str(text)?;
    decode_value(v)
}

fn decode_value(v: Value) -> Result<Map<String, Value>, JsonError> {
    let Value::Object(mut m) = v else {
        return Err(bad(
            "state",
            format!("expected an object, found {}", kind(&v)),
        ));
    };
    for (k, v) in m.iter_mut() {
        if let Value::String(s) = v {
            if k != "game_env" {
                *v = serde_json::from_str(s).map_err(|e| {
                    bad(k.as_str(), format!("holds a string that is not JSON: {e}"))
                })?;
            }
        }
    }
    Ok(m)
}

impl State {
    /// Reads a state in either the `get_json_info()` form or its decoded form. The state
    /// JSON does not say which game it belongs to; `rules` does.
    pub fn from_json(text: &str, rules: Rules) -> Result<State, JsonError> {
        State::from_json_map(&decode_object(text)?, rules)
    }

    /// [`State::from_json`] from an already parsed value.
    pub fn from_json_value(value: Value, rules: Rules) -> Result<State, JsonError> {
        State::from_json_map(&decode_value(value)?, rules)
    }

    fn from_json_map(m: &Map<String, Value>, rules: Rules) -> Result<State, JsonError> {
        let size = int_in(
            field(m, "board_size", "")?,
            "board_size",
            2,
            MAX_BOARD_SIZE as i64,
        )? as u8;
        let step_count = int_in(
            field(m, "step_count", "")?,
            "step_count",
            0,
            u32::MAX as i64,
        )? as u32;
        let mut state = State::blank(rules, size);
        state.step_count = step_count;
        state.board = board(field(m, "board", "")?, "board", size)?;

        let n = rules.game_type.num_agents();
        let agents = array(field(m, "agents", "")?, "agents")?;
        if agents.len() != n {
            return Err(bad(
                "agents",
                format!(
                    "{} agents listed, a {:?} game has {n}",
                    agents.len(),
                    rules.game_type
                ),
            ));
        }
        let mut seen = [false; MAX_AGENTS];
        for (i, a) in agents.iter().enumerate() {
            let p = format!("agents[{i}]");
            let o = object(a, &p)?;
            let id = int_in(
                field(o, "agent_id", &p)?,
                &join(&p, "agent_id"),
                0,
                n as i64 - 1,
            )? as usize;
            if std::mem::replace(&mut seen[id], true) {
                return Err(bad(
                    join(&p, "agent_id"),
                    format!("agent {id} is listed twice"),
                ));
            }
            state.agents[id] = Agent {
                position: position(field(o, "position", &p)?, &join(&p, "position"), size)?,
                alive: boolean(field(o, "is_alive", &p)?, &join(&p, "is_alive"))?,
                ammo: int_in(field(o, "ammo", &p)?, &join(&p, "ammo"), 0, 255)? as u8,
                blast_strength: int_in(
                    field(o, "blast_strength", &p)?,
                    &join(&p, "blast_strength"),
                    0,
                    255,
                )? as u8,
                can_kick: boolean(field(o, "can_kick", &p)?, &join(&p, "can_kick"))?,
            };
        }

        let bombs = array(field(m, "bombs", "")?, "bombs")?;
        if bombs.len() > MAX_BOMBS {
            return Err(bad(
                "bombs",
                format!("{} bombs, at most {MAX_BOMBS}", bombs.len()),
            ));
        }
        for (i, b) in bombs.iter().enumerate() {
            let p = format!("bombs[{i}]");
            let o = object(b, &p)?;
            let position = position(field(o, "position", &p)?, &join(&p, "position"), size)?;
            if state.bomb_at(position) {
                return Err(bad(
                    join(&p, "position"),
                    format!("a second bomb at {position}"),
                ));
            }
            let moving = match field(o, "moving_direction", &p)? {
                Value::Null => None,
                v => Some(
                    Action::from_id(int_in(v, &join(&p, "moving_direction"), 1, 4)? as u8)
                        .expect("1..=4"),
                ),
            };
            state.bombs.push(Bomb {
                position,
                bomber: int_in(
                    field(o, "bomber_id", &p)?,
                    &join(&p, "bomber_id"),
                    0,
                    n as i64 - 1,
                )? as u8,
                life: int_in(field(o, "life", &p)?, &join(&p, "life"), 1, 255)? as u8,
                blast_strength: int_in(
                    field(o, "blast_strength", &p)?,
                    &join(&p, "blast_strength"),
                    0,
                    255,
                )? as u8,
                moving,
            });
        }

        let flames = array(field(m, "flames", "")?, "flames")?;
        if flames.len() > MAX_FLAMES {
            return Err(bad(
                "flames",
                format!("{} flames, at most {MAX_FLAMES}", flames.len()),
            ));
        }
        for (i, f) in flames.iter().enumerate() {
            let p = format!("flames[{i}]");
            let o = object(f, &p)?;
            let flame = Flame {
                position: position(field(o, "position", &p)?, &join(&p, "position"), size)?,
                // A flame lives 2, 1, 0; one step lights a cell once.
                life: int_in(field(o, "life", &p)?, &join(&p, "life"), 0, 2)? as u8,
                owners: 0,
            };
            if state.flames.contains(&flame) {
                return Err(bad(
                    &p,
                    format!(
                        "a second flame at {} with life {}",
                        flame.position, flame.life
                    ),
                ));
            }
            state.flames.push(flame);
        }

        let items = array(field(m, "items", "")?, "items")?;
        for (i, it) in items.iter().enumerate() {
            let p = format!("items[{i}]");
            let pair = array(it, &p)?;
            if pair.len() != 2 {
                return Err(bad(&p, "expected [[row, col], item id]"));
            }
            let position = position(&pair[0], &format!("{p}[0]"), size)?;
            let id = int(&pair[1], &format!("{p}[1]"))?;
            let item = u8::try_from(id)
                .ok()
                .and_then(Item::from_id)
                .filter(|i| i.is_powerup())
                .ok_or_else(|| {
                    bad(
                        format!("{p}[1]"),
                        format!("{id} is not a power-up id (6, 7 or 8)"),
                    )
                })?;
            if state.hidden_item_at(position).is_some() {
                return Err(bad(&p, format!("a second item at {position}")));
            }
            state.items.push(HiddenItem { position, item });
        }
        check_board_agrees(&state)?;
        Ok(state)
    }
}

/// The board must show what the lists say, as it always does in the reference between
/// steps: each flame's cell shows flames, each bomb's cell a bomb or the living agent that
/// laid it, and each living agent its own cell. (The forward model relies on it.)
fn check_board_agrees(state: &State) -> Result<(), JsonError> {
    let cell = |p: Position| state.board.get(p);
    for (i, f) in state.flames.iter().enumerate() {
        if cell(f.position) != Item::Flames {
            return Err(bad(
                format!("flames[{i}]"),
                format!(
                    "the board shows {} at {}, not Flames",
                    cell(f.position),
                    f.position
                ),
            ));
        }
    }
    for (seat, a) in state.agents().iter().enumerate() {
        if a.alive && cell(a.position) != Item::agent(seat) {
            return Err(bad(
                format!("agents[{seat}]"),
                format!(
                    "alive at {}, but the board shows {} there",
                    a.position,
                    cell(a.position)
                ),
            ));
        }
    }
    for (i, b) in state.bombs.iter().enumerate() {
        let shown = cell(b.position);
        if shown != Item::Bomb && shown.agent_seat().is_none() {
            return Err(bad(
                format!("bombs[{i}]"),
                format!("the board shows {shown} at {}, not Bomb", b.position),
            ));
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Observations
// ---------------------------------------------------------------------------------------

/// How an observation names items in `teammate` and `enemies`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ItemNames {
    /// Item ids, as `PommermanJSONEncoder` writes them for HTTP agents.
    Ids,
    /// Item names (`"Agent1"`), as the reference's network server writes them.
    Names,
}

struct ObsJson<'a>(&'a Observation, ItemNames);

impl Serialize for ObsJson<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let o = self.0;
        let d = o.to_dense();
        let size = o.board.size() as usize;
        let cells = o.board.cells();
        let float = |a: &'_ [u8; crate::config::MAX_CELLS]| {
            let a = *a;
            move |i: usize| a[i] as f64
        };
        let item = |i: Item| match self.1 {
            ItemNames::Ids => Value::from(i.id()),
            ItemNames::Names => Value::from(i.name()),
        };
        let mut m = s.serialize_map(Some(15))?;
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
        m.end()
    }
}

fn item_ref(v: &Value, path: &str) -> Result<Item, JsonError> {
    match v {
        Value::String(s) => {
            let name = s.strip_prefix("Item.").unwrap_or(s);
            Item::from_name(name).ok_or_else(|| bad(path, format!("unknown item name '{s}'")))
        }
        _ => {
            let id = int(v, path)?;
            u8::try_from(id)
                .ok()
                .and_then(Item::from_id)
                .ok_or_else(|| bad(path, format!("unknown item id {id}")))
        }
    }
}

/// A `size`×`size` grid of whole numbers 0..=255, row-major.
fn grid(v: &Value, path: &str, size: u8) -> Result<[u8; crate::config::MAX_CELLS], JsonError> {
    let mut out = [0u8; crate::config::MAX_CELLS];
    each_cell(v, path, size, "the board has", |r, c, cell, cp| {
        out[r * size as usize + c] = int_in(cell, &cp(), 0, 255)? as u8;
        Ok(())
    })?;
    Ok(out)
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
    /// lists (ints or floats), teammate and enemies as ids or names.
    pub fn from_json(text: &str) -> Result<Observation, JsonError> {
        match crate::obs_wire::parse(text) {
            Some(obs) => Ok(obs),
            // Not a well-formed observation: the checked reader says what is wrong.
            None => Observation::from_json_value(&serde_json::from_str(text)?),
        }
    }

    /// [`Observation::from_json`] from a parsed value.
    pub fn from_json_value(v: &Value) -> Result<Observation, JsonError> {
        let m = object(v, "obs")?;
        let rows = array(field(m, "board", "")?, "board")?;
        let size = rows.len();
        if !(2..=MAX_BOARD_SIZE).contains(&size) {
            return Err(bad(
                "board",
                format!("has {size} rows, boards have 2..={MAX_BOARD_SIZE}"),
            ));
        }
        let size = size as u8;
        let board = board(&m["board"], "board", size)?;
        let game_type_id = int(field(m, "game_type", "")?, "game_type")?;
        let game_type = u8::try_from(game_type_id)
            .ok()
            .and_then(GameType::from_id)
            .ok_or_else(|| {
                bad(
                    "game_type",
                    format!("unknown game type {game_type_id} (1 FFA, 2 Team, 4 OneVsOne)"),
                )
            })?;
        let mut obs = Observation::empty(size);
        obs.game_type = game_type;
        obs.board = board;
        obs.game_env = match m.get("game_env") {
            Some(Value::String(s)) if s == crate::config::GAME_ENV_V0 => {
                Cow::Borrowed(crate::config::GAME_ENV_V0)
            }
            Some(Value::String(s)) => Cow::Owned(s.clone()),
            Some(other) => {
                return Err(bad(
                    "game_env",
                    format!("expected a string, found {}", kind(other)),
                ))
            }
            None => Cow::Borrowed(crate::config::GAME_ENV_V0),
        };
        obs.step_count = match m.get("step_count") {
            Some(v) => int_in(v, "step_count", 0, u32::MAX as i64)? as u32,
            None => 0,
        };
        obs.position = position(field(m, "position", "")?, "position", size)?;
        obs.ammo = int_in(field(m, "ammo", "")?, "ammo", 0, 255)? as u8;
        obs.blast_strength =
            int_in(field(m, "blast_strength", "")?, "blast_strength", 0, 255)? as u8;
        obs.can_kick = boolean(field(m, "can_kick", "")?, "can_kick")?;
        obs.teammate = item_ref(field(m, "teammate", "")?, "teammate")?;
        let enemies = array(field(m, "enemies", "")?, "enemies")?;
        if enemies.len() > 3 {
            return Err(bad(
                "enemies",
                format!("{} enemies, at most 3", enemies.len()),
            ));
        }
        for (i, e) in enemies.iter().enumerate() {
            obs.enemies.push(item_ref(e, &format!("enemies[{i}]"))?);
        }
        let alive = array(field(m, "alive", "")?, "alive")?;
        if alive.len() > MAX_AGENTS {
            return Err(bad(
                "alive",
                format!("{} agents, at most {MAX_AGENTS}", alive.len()),
            ));
        }
        for (i, a) in alive.iter().enumerate() {
            let item = item_ref(a, &format!("alive[{i}]"))?;
            if item.agent_seat().is_none() {
                return Err(bad(
                    format!("alive[{i}]"),
                    format!("{item} is not an agent"),
                ));
            }
            obs.alive.push(item);
        }
        let blast = grid(
            field(m, "bomb_blast_strength", "")?,
            "bomb_blast_strength",
            size,
        )?;
        let life = grid(field(m, "bomb_life", "")?, "bomb_life", size)?;
        let moving = grid(
            field(m, "bomb_moving_direction", "")?,
            "bomb_moving_direction",
            size,
        )?;
        let flame = grid(field(m, "flame_life", "")?, "flame_life", size)?;
        for i in 0..size as usize * size as usize {
            let p = obs.board.position(i);
            if blast[i] > 0 || life[i] > 0 {
                let dir = moving[i];
                let moving = match dir {
                    0 => None,
                    1..=4 => Action::from_id(dir),
                    _ => {
                        return Err(bad(
                            format!("bomb_moving_direction[{}][{}]", p.row, p.col),
                            format!("{dir} is not a direction (0 none, 1-4)"),
                        ))
                    }
                };
                obs.bombs.push(ObsBomb {
                    position: p,
                    blast_strength: blast[i],
                    life: life[i],
                    moving,
                });
            }
            if flame[i] > 0 {
                obs.flames.push(ObsFlame {
                    position: p,
                    life: flame[i],
                });
            }
        }
        Ok(obs)
    }
}
