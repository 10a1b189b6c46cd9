//! Fast reading of observation JSON: typed deserialization straight into fixed-size grids,
//! no intermediate `serde_json::Value`. It only accepts well-formed observations; for
//! anything else the caller falls back to the checked reader in [`crate::json`], which names
//! the field that is wrong.

use crate::action::Action;
use crate::board::{Board, BOARD_BYTES};
use crate::config::{GameType, GAME_ENV_V0, MAX_BOARD_SIZE};
use crate::item::Item;
use crate::observation::{ObsBomb, ObsFlame, Observation};
use crate::position::Position;
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::Deserialize;
use std::borrow::Cow;
use std::fmt;

/// A whole number 0..=255, written as an int or a whole float.
#[derive(Clone, Copy)]
struct Small(u8);

impl<'de> Deserialize<'de> for Small {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = Small;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a whole number 0..=255")
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Small, E> {
                u8::try_from(v)
                    .map(Small)
                    .map_err(|_| E::custom("out of range"))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Small, E> {
                u8::try_from(v)
                    .map(Small)
                    .map_err(|_| E::custom("out of range"))
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Small, E> {
                if v.fract() == 0.0 && (0.0..=255.0).contains(&v) {
                    Ok(Small(v as u8))
                } else {
                    Err(E::custom("not a whole number 0..=255"))
                }
            }
            fn visit_bool<E: de::Error>(self, v: bool) -> Result<Small, E> {
                Ok(Small(v as u8))
            }
        }
        d.deserialize_any(V)
    }
}

/// A square grid of small numbers, rows as nested lists.
struct Grid {
    size: usize,
    cells: [u8; BOARD_BYTES],
}

impl<'de> Deserialize<'de> for Grid {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Rows;
        impl<'de> Visitor<'de> for Rows {
            type Value = Grid;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a square grid")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut rows: A) -> Result<Grid, A::Error> {
                let mut grid = Grid {
                    size: 0,
                    cells: [0; BOARD_BYTES],
                };
                let mut width = None;
                let mut r = 0;
                while let Some(row) = rows.next_element_seed(RowSeed {
                    grid: &mut grid,
                    row: r,
                })? {
                    if *width.get_or_insert(row) != row {
                        return Err(de::Error::custom("ragged grid"));
                    }
                    r += 1;
                }
                if width.is_some_and(|w| w != r) || r > MAX_BOARD_SIZE {
                    return Err(de::Error::custom("not square"));
                }
                grid.size = r;
                Ok(grid)
            }
        }
        d.deserialize_seq(Rows)
    }
}

/// Reads one row into the grid, returning its length.
struct RowSeed<'g> {
    grid: &'g mut Grid,
    row: usize,
}

impl<'de> de::DeserializeSeed<'de> for RowSeed<'_> {
    type Value = usize;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<usize, D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for RowSeed<'_> {
    type Value = usize;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a row of numbers")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut cells: A) -> Result<usize, A::Error> {
        if self.row >= MAX_BOARD_SIZE {
            return Err(de::Error::custom("too many rows"));
        }
        let mut c = 0;
        while let Some(Small(v)) = cells.next_element()? {
            if c >= MAX_BOARD_SIZE {
                return Err(de::Error::custom("row too long"));
            }
            // Laid out with the row length found so far; fixed below once the size is known.
            self.grid.cells[self.row * MAX_BOARD_SIZE + c] = v;
            c += 1;
        }
        Ok(c)
    }
}

impl Grid {
    fn get(&self, i: usize) -> u8 {
        let (r, c) = (i / self.size, i % self.size);
        self.cells[r * MAX_BOARD_SIZE + c]
    }
}

/// An item as an id or a name.
struct ItemRef(Item);

impl<'de> Deserialize<'de> for ItemRef {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = ItemRef;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("an item id or name")
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<ItemRef, E> {
                u8::try_from(v)
                    .ok()
                    .and_then(Item::from_id)
                    .map(ItemRef)
                    .ok_or_else(|| E::custom("unknown item"))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<ItemRef, E> {
                u8::try_from(v)
                    .ok()
                    .and_then(Item::from_id)
                    .map(ItemRef)
                    .ok_or_else(|| E::custom("unknown item"))
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<ItemRef, E> {
                if v.fract() != 0.0 || !(0.0..=13.0).contains(&v) {
                    return Err(E::custom("unknown item"));
                }
                self.visit_u64(v as u64)
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<ItemRef, E> {
                Item::from_name(v.strip_prefix("Item.").unwrap_or(v))
                    .map(ItemRef)
                    .ok_or_else(|| E::custom("unknown item"))
            }
        }
        d.deserialize_any(V)
    }
}

#[derive(Deserialize)]
struct Wire<'a> {
    alive: Vec<ItemRef>,
    board: Grid,
    bomb_blast_strength: Grid,
    bomb_life: Grid,
    bomb_moving_direction: Grid,
    flame_life: Grid,
    game_type: Small,
    #[serde(borrow, default)]
    game_env: Option<Cow<'a, str>>,
    position: [Small; 2],
    blast_strength: Small,
    can_kick: Small,
    teammate: ItemRef,
    ammo: Small,
    enemies: Vec<ItemRef>,
    #[serde(default)]
    step_count: Option<u32>,
}

/// The observation in `text`, or `None` when it is not a well-formed observation.
pub(crate) fn parse(text: &str) -> Option<Observation> {
    let w: Wire = serde_json::from_str(text).ok()?;
    let size = w.board.size;
    if size < 2
        || [
            &w.bomb_blast_strength,
            &w.bomb_life,
            &w.bomb_moving_direction,
            &w.flame_life,
        ]
        .iter()
        .any(|g| g.size != size)
    {
        return None;
    }
    let mut obs = Observation::empty(size as u8);
    obs.game_type = GameType::from_id(w.game_type.0)?;
    obs.game_env = match w.game_env {
        None => Cow::Borrowed(GAME_ENV_V0),
        Some(s) if s == GAME_ENV_V0 => Cow::Borrowed(GAME_ENV_V0),
        Some(s) => Cow::Owned(s.into_owned()),
    };
    obs.step_count = w.step_count.unwrap_or(0);
    let mut board = Board::new(size as u8);
    for i in 0..size * size {
        board.set(board.position(i), Item::from_id(w.board.get(i))?);
    }
    obs.board = board;
    let position = Position::new(w.position[0].0, w.position[1].0);
    if !position.on_board(size as u8)
        || w.can_kick.0 > 1
        || w.enemies.len() > 3
        || w.alive.len() > 4
    {
        return None;
    }
    obs.position = position;
    obs.ammo = w.ammo.0;
    obs.blast_strength = w.blast_strength.0;
    obs.can_kick = w.can_kick.0 == 1;
    obs.teammate = w.teammate.0;
    obs.enemies.extend(w.enemies.into_iter().map(|e| e.0));
    for a in w.alive {
        a.0.agent_seat()?;
        obs.alive.push(a.0);
    }
    for i in 0..size * size {
        let p = obs.board.position(i);
        let (blast, life) = (w.bomb_blast_strength.get(i), w.bomb_life.get(i));
        if blast > 0 || life > 0 {
            let moving = match w.bomb_moving_direction.get(i) {
                0 => None,
                d @ 1..=4 => Action::from_id(d),
                _ => return None,
            };
            obs.bombs.push(ObsBomb {
                position: p,
                blast_strength: blast,
                life,
                moving,
            });
        }
        let flame = w.flame_life.get(i);
        if flame > 0 {
            obs.flames.push(ObsFlame {
                position: p,
                life: flame,
            });
        }
    }
    Some(obs)
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_fast_reader_agrees_with_the_checked_one_on_reference_observations() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../tests/fixtures/reference_json.jsonl"
        );
        let mut n = 0;
        for line in std::fs::read_to_string(path).unwrap().lines() {
            let g: serde_json::Value = serde_json::from_str(line).unwrap();
            for text in g["obs_json"].as_array().unwrap() {
                let text = text.as_str().unwrap();
                let fast = super::parse(text).expect("well-formed observation");
                let checked =
                    crate::Observation::from_json_value(&serde_json::from_str(text).unwrap())
                        .unwrap();
                assert_eq!(fast, checked);
                n += 1;
            }
        }
        assert!(n > 40);
        assert!(super::parse(r#"{"board": [[0]]}"#).is_none());
    }
}
