//! The game state in the reference's JSON: `Pomme.get_json_info()` (each value a JSON
//! string) and its decoded form, written as the reference writes them and read back in
//! either form.

use super::capture::{self, Grid, List, Num, Scalar};
use super::{bad, pos, to_py_string, JsonError};
use crate::action::Action;
use crate::config::{
    Rules, DEFAULT_BLAST_STRENGTH, MAX_AGENTS, MAX_BOARD_SIZE, RADIO_NUM_WORDS, RADIO_VOCAB_SIZE,
};
use crate::item::Item;
use crate::position::Position;
use crate::state::{Agent, Bomb, Flame, HiddenItem, State, MAX_BOMBS, MAX_FLAMES};
use serde_json::{Map, Value};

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
        let mut state = serde_json::json!({
            "board_size": self.board.size(),
            "step_count": self.step_count,
            "board": self.board.to_rows(),
            "agents": agents,
            "bombs": bombs,
            "flames": flames,
            "items": items,
        });
        if let Value::Object(m) = &mut state {
            m.extend(self.radio_json());
        }
        state
    }

    /// In radio games, the radio's keys as the reference's v2 env adds them after its
    /// others: `radio_vocab_size`, `radio_num_words`, `radio_from_agent` (what each agent
    /// sent, by agent name); nothing in the other games.
    fn radio_json(&self) -> Vec<(String, Value)> {
        if !self.rules.game_type.has_radio() {
            return Vec::new();
        }
        let from: Map<String, Value> = (0..self.num_agents as usize)
            .map(|s| {
                (
                    Item::agent(s).name().to_string(),
                    Value::from(self.radio[s].to_vec()),
                )
            })
            .collect();
        vec![
            ("radio_vocab_size".into(), Value::from(RADIO_VOCAB_SIZE)),
            ("radio_num_words".into(), Value::from(RADIO_NUM_WORDS)),
            ("radio_from_agent".into(), Value::Object(from)),
        ]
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
        let as_string = |(k, v): (String, Value)| (k, Value::String(to_py_string(&v)));
        // The reference's order: its v0 keys, `intended_actions`, then the radio's.
        let mut m: Map<String, Value> = decoded
            .into_iter()
            .filter(|(k, _)| STATE_KEYS.contains(&k.as_str()))
            .map(as_string)
            .collect();
        let actions: Vec<u8> = intended_actions.iter().map(|a| a.id()).collect();
        m.insert(
            "intended_actions".into(),
            Value::String(to_py_string(&actions)),
        );
        m.extend(self.radio_json().into_iter().map(as_string));
        m
    }

    /// [`State::to_json_info`] as one JSON text.
    pub fn to_json_info_string(&self, intended_actions: &[Action]) -> String {
        to_py_string(&self.to_json_info(intended_actions))
    }

    /// Reads a state in either the `get_json_info()` form or its decoded form. The state
    /// JSON does not say which game it belongs to; `rules` does.
    ///
    /// It loads what the reference's `set_json_info` loads, the way it does (a blast
    /// strength of 0 becomes the default 2; bombs of any life, flames of any life), except
    /// what the engine cannot hold, refused with the field and the bound named: boards above
    /// [`MAX_BOARD_SIZE`], stats outside 0..=255, lives outside `i16`, more flames than the
    /// flame list can take while they burn. Beyond the reference, it also wants the board
    /// to show what the lists say (as the reference's boards always do between steps), at
    /// most one bomb a cell and one item a cell.
    pub fn from_json(text: &str, rules: Rules) -> Result<State, JsonError> {
        State::from_json_value(serde_json::from_str(text)?, rules)
    }

    /// [`State::from_json`] from an already parsed value.
    pub fn from_json_value(value: Value, rules: Rules) -> Result<State, JsonError> {
        let m = decode(value)?;
        let top = Fields {
            map: &m,
            path: String::new(),
        };
        let size = top.int_in("board_size", 2, i64::MAX)?;
        // The reference plays any size; the engine's arrays hold up to MAX_BOARD_SIZE.
        if size > MAX_BOARD_SIZE as i64 {
            return Err(bad(
                "board_size",
                format!("{size} is above {MAX_BOARD_SIZE}, the largest board the engine holds"),
            ));
        }
        let size = size as u8;
        let mut state = State::blank(rules, size);
        state.step_count = top.int_in("step_count", 0, u32::MAX as i64)? as u32;
        let board = capture::from_value::<Grid>(top.get("board")?);
        state.board = capture::board(&board, "board", size, "board_size says")?;
        read_agents(&mut state, top.list("agents")?)?;
        read_bombs(&mut state, top.list("bombs")?)?;
        read_flames(&mut state, top.list("flames")?)?;
        read_items(&mut state, top.list("items")?)?;
        if rules.game_type.has_radio() {
            read_radio(&mut state, top.get("radio_from_agent")?)?;
        }
        check_board_agrees(&state)?;
        Ok(state)
    }
}

// ---------------------------------------------------------------------------------------
// Reading
// ---------------------------------------------------------------------------------------

/// The object `v`, with each value that is itself a JSON string (the `get_json_info()`
/// form) parsed as JSON too.
fn decode(v: Value) -> Result<Map<String, Value>, JsonError> {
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

/// What `v` is, in the words the errors use.
fn kind(v: &Value) -> &'static str {
    match capture::from_value::<Num>(v) {
        Num::Not(kind) => kind,
        Num::Int(_) | Num::Float(_) => "a number",
    }
}

/// The list `v`, found at `path`.
fn list<'a>(v: &'a Value, path: &str) -> Result<&'a [Value], JsonError> {
    v.as_array()
        .map(Vec::as_slice)
        .ok_or_else(|| bad(path, format!("expected a list, found {}", kind(v))))
}

/// The cell `v` of a `size`×`size` board, found at `path`.
fn position(v: &Value, path: &str, size: u8) -> Result<Position, JsonError> {
    capture::position(&capture::from_value::<List<2>>(v), path, size)
}

/// An object of the state and where it is (`agents[1]`), for reading its fields.
struct Fields<'a> {
    map: &'a Map<String, Value>,
    path: String,
}

impl<'a> Fields<'a> {
    /// The object `v`, found at `path`.
    fn of(v: &'a Value, path: String) -> Result<Fields<'a>, JsonError> {
        match v.as_object() {
            Some(map) => Ok(Fields { map, path }),
            None => Err(bad(path, format!("expected an object, found {}", kind(v)))),
        }
    }

    /// The path of the field `key`.
    fn path(&self, key: &str) -> String {
        if self.path.is_empty() {
            key.to_string()
        } else {
            format!("{}.{key}", self.path)
        }
    }

    /// The field `key`, which the object must have.
    fn get(&self, key: &str) -> Result<&'a Value, JsonError> {
        self.map
            .get(key)
            .ok_or_else(|| bad(self.path(key), "missing"))
    }

    /// The list `key`.
    fn list(&self, key: &str) -> Result<&'a [Value], JsonError> {
        list(self.get(key)?, &self.path(key))
    }

    /// The whole number `key`, in `lo..=hi`.
    fn int_in(&self, key: &str, lo: i64, hi: i64) -> Result<i64, JsonError> {
        let v = capture::from_value::<Scalar>(self.get(key)?);
        capture::int_in(&v, &self.path(key), lo, hi)
    }

    /// The whole number `key`, in 0..=255.
    fn byte(&self, key: &str) -> Result<u8, JsonError> {
        Ok(self.int_in(key, 0, 255)? as u8)
    }

    /// The flag `key`.
    fn flag(&self, key: &str) -> Result<bool, JsonError> {
        let v = capture::from_value::<Scalar>(self.get(key)?);
        capture::boolean(&v, &self.path(key))
    }

    /// The cell `key` of a `size`×`size` board.
    fn position(&self, key: &str, size: u8) -> Result<Position, JsonError> {
        position(self.get(key)?, &self.path(key), size)
    }
}

/// The `agents` list: one entry per seat of the game, by `agent_id`.
/// `radio_from_agent`: each agent's last message by agent name (`"Agent0": [w1, w2]`).
fn read_radio(state: &mut State, from: &Value) -> Result<(), JsonError> {
    let Value::Object(m) = from else {
        return Err(bad(
            "radio_from_agent",
            format!("expected an object, found {}", kind(from)),
        ));
    };
    for seat in 0..state.num_agents as usize {
        let name = Item::agent(seat).name();
        let path = format!("radio_from_agent.{name}");
        let words = m
            .get(name)
            .and_then(Value::as_array)
            .ok_or_else(|| bad(&path, "missing, or not a list of words"))?;
        if words.len() != RADIO_NUM_WORDS {
            return Err(bad(
                &path,
                format!(
                    "{} words, a radio message has {RADIO_NUM_WORDS}",
                    words.len()
                ),
            ));
        }
        for (w, v) in state.radio[seat].iter_mut().zip(words) {
            *w = v
                .as_u64()
                .and_then(|v| u8::try_from(v).ok())
                .ok_or_else(|| bad(&path, format!("{v} is not a word 0..=255")))?;
        }
    }
    Ok(())
}

fn read_agents(state: &mut State, agents: &[Value]) -> Result<(), JsonError> {
    let (n, size) = (state.rules.game_type.num_agents(), state.board.size());
    if agents.len() != n {
        return Err(bad(
            "agents",
            format!(
                "{} agents listed, a {:?} game has {n}",
                agents.len(),
                state.rules.game_type
            ),
        ));
    }
    let mut seen = [false; MAX_AGENTS];
    for (i, a) in agents.iter().enumerate() {
        let o = Fields::of(a, format!("agents[{i}]"))?;
        let id = o.int_in("agent_id", 0, n as i64 - 1)? as usize;
        if std::mem::replace(&mut seen[id], true) {
            return Err(bad(
                o.path("agent_id"),
                format!("agent {id} is listed twice"),
            ));
        }
        state.agents[id] = Agent {
            position: o.position("position", size)?,
            alive: o.flag("is_alive")?,
            ammo: o.byte("ammo")?,
            // The reference's `Bomber.reset`: `blast_strength or DEFAULT_BLAST_STRENGTH`.
            blast_strength: match o.byte("blast_strength")? {
                0 => DEFAULT_BLAST_STRENGTH,
                b => b,
            },
            can_kick: o.flag("can_kick")?,
        };
    }
    Ok(())
}

/// The `bombs` list, one bomb a cell.
fn read_bombs(state: &mut State, bombs: &[Value]) -> Result<(), JsonError> {
    let (n, size) = (state.rules.game_type.num_agents(), state.board.size());
    if bombs.len() > MAX_BOMBS {
        return Err(bad(
            "bombs",
            format!("{} bombs, at most {MAX_BOMBS}", bombs.len()),
        ));
    }
    for (i, b) in bombs.iter().enumerate() {
        let o = Fields::of(b, format!("bombs[{i}]"))?;
        let position = o.position("position", size)?;
        if state.bomb_at(position) {
            return Err(bad(
                o.path("position"),
                format!("a second bomb at {position}"),
            ));
        }
        let moving = match o.get("moving_direction")? {
            Value::Null => None,
            _ => Some(Action::from_id(o.int_in("moving_direction", 1, 4)? as u8).expect("1..=4")),
        };
        state.bombs.push(Bomb {
            position,
            bomber: o.int_in("bomber_id", 0, n as i64 - 1)? as u8,
            life: o.int_in("life", i16::MIN.into(), i16::MAX.into())? as i16,
            blast_strength: o.byte("blast_strength")?,
            moving,
        });
    }
    Ok(())
}

/// The `flames` list (a cell may burn several times, with different lives).
fn read_flames(state: &mut State, flames: &[Value]) -> Result<(), JsonError> {
    if flames.len() > MAX_FLAMES {
        return Err(bad(
            "flames",
            format!("{} flames, at most {MAX_FLAMES}", flames.len()),
        ));
    }
    for (i, f) in flames.iter().enumerate() {
        let o = Fields::of(f, format!("flames[{i}]"))?;
        let flame = Flame {
            position: o.position("position", state.board.size())?,
            // Observations show life + 1, which must fit too.
            life: o.int_in("life", i16::MIN.into(), (i16::MAX - 1).into())? as i16,
            owners: 0,
        };
        if state.flames.contains(&flame) {
            return Err(bad(
                o.path,
                format!(
                    "a second flame at {} with life {}",
                    flame.position, flame.life
                ),
            ));
        }
        state.flames.push(flame);
    }
    flames_fit(state)
}

/// Whether the flame list can hold the loaded flames beside the ones the game lights:
/// in step `k`, the loaded flames of life `k` or more (or below 0: they never go out) still
/// burn, beside up to a board's worth of new flames from each of the last `min(k, 3)` steps
/// (new flames live three).
fn flames_fit(state: &State) -> Result<(), JsonError> {
    let cells = state.board.cells().len();
    for k in 0..=3 {
        let loaded = state
            .flames
            .iter()
            .filter(|f| f.life >= k || f.life < 0)
            .count();
        let new = k as usize * cells;
        if loaded + new > MAX_FLAMES {
            return Err(bad(
                "flames",
                format!(
                    "{loaded} flames with life {k} or more, which beside the {new} that \
                     {k} steps can light on this board overflow the {MAX_FLAMES} the engine holds"
                ),
            ));
        }
    }
    Ok(())
}

/// The `items` list: power-ups hidden under wooden walls, `[[row, col], item id]`.
fn read_items(state: &mut State, items: &[Value]) -> Result<(), JsonError> {
    for (i, it) in items.iter().enumerate() {
        let p = format!("items[{i}]");
        let [at, id] = list(it, &p)? else {
            return Err(bad(&p, "expected [[row, col], item id]"));
        };
        let position = position(at, &format!("{p}[0]"), state.board.size())?;
        let id = capture::int(capture::from_value::<Num>(id), capture::At(&p, 1))?;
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
    Ok(())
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
