//! The reference's own boards: the board, items and agents that `random.seed(N)` followed
//! by `env.reset()` gives in the reference (`Pomme.reset`: `utility.make_board`, then
//! `utility.make_items`, then the agents at their corners with their start stats), drawn
//! from [`PyRandom`] exactly as the reference draws from Python's global `random`, with its
//! set of free cells iterated in CPython's order ([`crate::pyset`]).
//!
//! Seeding happens after `pommerman.make` or before it alike: making the env and its
//! agents draws nothing. The protocol, in the reference's venv:
//!
//! ```text
//! env = pommerman.make(env_id, agent_list); random.seed(N); env.reset()
//! ```
//!
//! Exact for CPython 3.8 to 3.10 on 64-bit builds (the tuple hash and `random.sample`
//! over a set that the reference relies on; 3.11 refuses to sample a set, so the
//! reference cannot make boards there). Slower than [`super::BoardTemplate`], the
//! generator for training.

use super::start_positions;
use crate::board::Board;
use crate::config::{Config, StartStats, MAX_AGENTS, MAX_CELLS};
use crate::item::Item;
use crate::position::Position;
use crate::pyrandom::PyRandom;
use crate::pyset;
use crate::state::{Agent, HiddenItem, State};
use arrayvec::ArrayVec;

/// Boards re-laid before giving up: the reference tries for ever, and its own configs
/// almost always succeed within a few tries.
const MAX_ATTEMPTS: u32 = 100_000;

/// Marks a cell that is not in the set of free cells (the diagonal).
const NOT_IN_SET: u16 = u16::MAX;

/// What every reference board of one config shares, computed once: the board before its
/// random walls, the set of free cells in CPython's iteration order, and which of them
/// `make_board` removes before drawing.
#[derive(Clone, Debug)]
pub struct ReferenceGenerator {
    size: u8,
    config: Config,
    base: Board,
    starts: ArrayVec<Position, MAX_AGENTS>,
    /// The set's cells in iteration order.
    order: Vec<Position>,
    /// Each cell's place in `order` (row-major), [`NOT_IN_SET`] on the diagonal.
    place: Vec<u16>,
    /// Bits over `order`: the cells still in the set when the first wall is drawn.
    free: Vec<u64>,
    /// Rigid walls, and wood walls after the corridors, still to lay (the reference's
    /// counters, which may go below zero).
    num_rigid: i32,
    num_wood: i32,
}

impl ReferenceGenerator {
    /// The generator of `config`'s boards, or why the reference could not make them
    /// (`make_board` removes a cell twice on boards too small for its layout).
    pub fn new(config: &Config) -> Result<ReferenceGenerator, String> {
        config.validate()?;
        let size = config.board_size;
        let n = config.num_agents();
        // `coordinates = set([(x, y) for x, y in product(range(size), range(size)) if x != y])`
        let cells: Vec<(i64, i64)> = (0..size as i64)
            .flat_map(|x| (0..size as i64).map(move |y| (x, y)))
            .filter(|(x, y)| x != y)
            .collect();
        let order: Vec<Position> = pyset::iteration_order(&cells)
            .into_iter()
            .map(|i| Position::new(cells[i].0 as u8, cells[i].1 as u8))
            .collect();
        let mut place = vec![NOT_IN_SET; size as usize * size as usize];
        for (i, p) in order.iter().enumerate() {
            place[p.row as usize * size as usize + p.col as usize] = i as u16;
        }
        let mut g = ReferenceGenerator {
            size,
            config: config.clone(),
            base: Board::new(size),
            starts: start_positions(size, n),
            free: vec![0; order.len().div_ceil(64)],
            order,
            place,
            num_rigid: i32::from(config.num_rigid),
            num_wood: i32::from(config.num_wood),
        };
        for i in 0..g.order.len() {
            g.free[i / 64] |= 1 << (i % 64);
        }
        let mut free = std::mem::take(&mut g.free);
        for (seat, &p) in g.starts.iter().enumerate() {
            g.base.set(p, Item::agent(seat));
            // `if position in coordinates: coordinates.remove(position)`
            let i = g.place_of(p);
            if i != NOT_IN_SET {
                clear(&mut free, i);
            }
        }
        let far = size - 2;
        for i in 2..4u8 {
            let mut room = vec![(1, i), (i, 1), (far, size - i - 1), (size - i - 1, far)];
            if n == 4 {
                room.extend([(1, size - i - 1), (size - i - 1, 1), (i, far), (far, i)]);
            }
            for (r, c) in room {
                g.remove(&mut free, Position::new(r, c))?;
            }
        }
        if n == 4 {
            for i in 4..size.saturating_sub(4) {
                for (r, c) in [
                    (1, i),
                    (size - i - 1, 1),
                    (far, size - i - 1),
                    (size - i - 1, far),
                ] {
                    g.base.set(Position::new(r, c), Item::Wood);
                    g.remove(&mut free, Position::new(r, c))?;
                }
                g.num_wood -= 4;
            }
        }
        g.free = free;
        Ok(g)
    }

    /// The config these boards are made for.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The reference's initial state for `seed`: what `random.seed(seed)` then
    /// `env.reset()` gives.
    pub fn initial_state(&self, seed: u64) -> Result<State, String> {
        self.initial_state_with(&mut PyRandom::seeded(seed))
    }

    /// The initial state `env.reset()` makes, drawing from `rng` as it draws from Python's
    /// global `random`; `rng` is left where the reference leaves `random`.
    pub fn initial_state_with(&self, rng: &mut PyRandom) -> Result<State, String> {
        let board = self.make_board(rng)?;
        let mut state = State::blank(self.config.rules, self.size);
        state.items = self.make_items(&board, rng);
        state.board = board;
        for (seat, &p) in self.starts.iter().enumerate() {
            let StartStats {
                ammo,
                blast_strength,
                can_kick,
            } = self.config.start[seat];
            state.agents[seat] = Agent {
                position: p,
                alive: true,
                ammo,
                blast_strength,
                can_kick,
            };
        }
        Ok(state)
    }

    /// `utility.make_board`: boards laid until at most 4 passages are cut off by rigid
    /// walls from the last agent of its list (the one at the bottom right).
    fn make_board(&self, rng: &mut PyRandom) -> Result<Board, String> {
        for _ in 0..MAX_ATTEMPTS {
            let board = self.lay(rng)?;
            if self.inaccessible_passages(&board) <= 4 {
                return Ok(board);
            }
        }
        Err(format!(
            "no board of {} passed the reference's accessibility check in {MAX_ATTEMPTS} \
             attempts (the reference would keep trying)",
            self.config.env_id
        ))
    }

    /// One `make` of `make_board`: rigid walls, then wood, each on a cell drawn with
    /// `random.sample(coordinates, 1)` and its mirror.
    fn lay(&self, rng: &mut PyRandom) -> Result<Board, String> {
        let mut board = self.base;
        let mut free = self.free.clone();
        let mut len: usize = free.iter().map(|w| w.count_ones() as usize).sum();
        for (item, count) in [(Item::Rigid, self.num_rigid), (Item::Wood, self.num_wood)] {
            let mut left = count;
            while left > 0 {
                let Some(drawn) = rng.sample(len, 1) else {
                    return Err(format!(
                        "the reference's make_board runs out of free cells for the walls of \
                         {} (random.sample raises ValueError)",
                        self.config.env_id
                    ));
                };
                let p = self.order[select(&free, drawn[0])];
                let mirror = Position::new(p.col, p.row);
                self.remove(&mut free, p)?;
                self.remove(&mut free, mirror)?;
                len -= 2;
                board.set(p, item);
                board.set(mirror, item);
                left -= 2;
            }
        }
        Ok(board)
    }

    /// `utility.inaccessible_passages`: the passages not reached through cells that are
    /// not rigid walls from the last agent of `make`'s list, the one at the bottom right
    /// (in either game).
    fn inaccessible_passages(&self, board: &Board) -> usize {
        let size = self.size as usize;
        let mut seen = vec![false; size * size];
        let start = Position::new(self.size - 2, self.size - 2);
        let mut stack = vec![start];
        seen[board.index(start)] = true;
        while let Some(p) = stack.pop() {
            let (r, c) = (p.row as usize, p.col as usize);
            let next = [
                (r + 1 < size).then_some((r + 1, c)),
                r.checked_sub(1).map(|r| (r, c)),
                (c + 1 < size).then_some((r, c + 1)),
                c.checked_sub(1).map(|c| (r, c)),
            ];
            for (r, c) in next.into_iter().flatten() {
                let q = Position::new(r as u8, c as u8);
                let i = board.index(q);
                if !seen[i] && board.get(q) != Item::Rigid {
                    seen[i] = true;
                    stack.push(q);
                }
            }
        }
        board
            .positions()
            .filter(|&p| board.get(p) == Item::Passage && !seen[board.index(p)])
            .count()
    }

    /// `utility.make_items`: cells drawn with two `randint(0, size - 1)` until one is wood
    /// and new, each given `random.choice([ExtraBomb, IncrRange, Kick])`, in the order
    /// drawn (the reference's dict order). It ends: [`Config::validate`] keeps the items
    /// at most `num_wood`, and the board has at least that much wood.
    fn make_items(&self, board: &Board, rng: &mut PyRandom) -> ArrayVec<HiddenItem, MAX_CELLS> {
        let wanted = self.config.num_items as usize;
        let last = i64::from(self.size) - 1;
        let mut items = ArrayVec::new();
        while items.len() < wanted {
            let (Some(row), Some(col)) = (rng.randint(0, last), rng.randint(0, last)) else {
                unreachable!("0..=size-1 is never empty");
            };
            let position = Position::new(row as u8, col as u8);
            if board.get(position) != Item::Wood
                || items.iter().any(|h: &HiddenItem| h.position == position)
            {
                continue;
            }
            let kinds = [Item::ExtraBomb, Item::IncrRange, Item::Kick];
            let Some(&item) = rng.choice(&kinds) else {
                unreachable!("three kinds");
            };
            items.push(HiddenItem { position, item });
        }
        items
    }

    fn place_of(&self, p: Position) -> u16 {
        self.place[p.row as usize * self.size as usize + p.col as usize]
    }

    /// `coordinates.remove(p)`: an error where the reference raises `KeyError`.
    fn remove(&self, free: &mut [u64], p: Position) -> Result<(), String> {
        let i = self.place_of(p);
        if i == NOT_IN_SET || free[i as usize / 64] & (1 << (i % 64)) == 0 {
            return Err(format!(
                "the reference's make_board fails for {}: it removes ({}, {}) from its free \
                 cells when it is not there (KeyError)",
                self.config.env_id, p.row, p.col
            ));
        }
        clear(free, i);
        Ok(())
    }
}

fn clear(bits: &mut [u64], i: u16) {
    bits[i as usize / 64] &= !(1 << (i % 64));
}

/// The place of the `j`-th set bit of `bits` (`tuple(coordinates)[j]`).
fn select(bits: &[u64], mut j: usize) -> usize {
    for (w, &word) in bits.iter().enumerate() {
        let ones = word.count_ones() as usize;
        if j < ones {
            let mut word = word;
            for _ in 0..j {
                word &= word - 1;
            }
            return w * 64 + word.trailing_zeros() as usize;
        }
        j -= ones;
    }
    unreachable!("j is below the number of set bits")
}

/// The reference's initial state of `config` for `seed` (see [`ReferenceGenerator`]).
pub fn initial_state(config: &Config, seed: u64) -> Result<State, String> {
    ReferenceGenerator::new(config)?.initial_state(seed)
}
