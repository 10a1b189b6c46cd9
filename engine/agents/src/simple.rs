//! The reference SimpleAgent (`pommerman/agents/simple_agent.py`), decision for decision.
//!
//! This module owns [`SimpleAgent`]: the reference's rule-based baseline, ported so that,
//! fed the same observations and drawing from a Python-compatible generator
//! ([`PyRandom`](super::pyrandom::PyRandom)) seeded as the reference's `random` module was,
//! it returns the same action at every step. Every random draw of the reference is made
//! here too, in the same order and only under the same conditions (tie-breaks in the
//! breadth-first search, the coin flip of an enemy standoff, the final `random.choice`),
//! and every iteration order that decides a tie is kept:
//!
//! - the search visits neighbours up, down, left, right, first in first out;
//! - targets are taken in the reference's order (the kinds of item as listed, each kind's
//!   cells row-major), the last of the nearest winning;
//! - bombs are taken in row-major order of the observation's dense blast-strength map (the
//!   reference reads them back with `np.where`), one per cell, the later in state order
//!   winning where two share a cell; so the unsafe directions keep the order in which
//!   those bombs first name them.
//!
//! Drawing from a generator that does not replay the reference's (the default
//! [`FastRng`]; see [`AgentRng::REPLAYS_REFERENCE`]), the agent plays the same policy from
//! fewer draws: it finds the search's distances only as far as the decision asks, and draws
//! a cell's predecessor only when it walks a path back through that cell, with the
//! probabilities the reference's ties give it; every action is as likely as in the
//! reference, given the observation and the agent's memory (a test compares the two).
//!
//! Per-act working memory lives in fixed-size arrays inside the agent, on a board padded
//! with a border cell all round and rows 16 cells apart, so that neighbours are fixed
//! offsets and the border stops every walk without tests of its own: `act` does not
//! allocate.

use super::{Agent, AgentRng, FastRng};
use arrayvec::ArrayVec;
use rules::action::Action;
use rules::config::MAX_BOARD_SIZE;
use rules::item::Item;
use rules::observation::Observation;
use rules::position::Position;

mod cells;
use cells::Cells;

/// How far (Manhattan) the reference's search looks.
const DEPTH: i32 = 10;
/// How many of the last "uninteresting" positions the agent avoids returning to.
const RECENTLY_VISITED_LENGTH: usize = 6;
/// Cells from one row of the padded board to the next (a power of two).
const STRIDE: usize = 16;
/// Cells of the padded board: the largest board with a border row and column all round.
const PADDED: usize = STRIDE * (MAX_BOARD_SIZE + 2);
const _: () = assert!(MAX_BOARD_SIZE + 2 <= STRIDE && PADDED <= 256);
/// The side of the games' boards (the reference's configs), copied without a call.
const STANDARD_SIZE: usize = 11;
/// The id the padded board holds off the board (no item has it; nothing walks onto it).
const BORDER: u8 = 15;
/// The search's distances that decisions read cell by cell, with the paths to them: the
/// nearest enemy (3), power-up (2) and wood (1, 2), the adjacent enemy (1). The search
/// follows cells in the reference's order up to this distance; beyond it only which cells
/// lie within which distance, and how many ties its draws settle, matter.
const NEAR: u8 = 3;
/// Marks of [`Search::level`] for the cells not reached yet, near the agent: one the search
/// does not hold (absent from the reference's `dist`), and two above every level reached
/// (at most one more than the cells of the largest board), for a held cell that cannot
/// be walked onto and for one that is expanded once reached. A first visit is a level
/// below the cell's, a tie one equal to it.
const ABSENT: u8 = 0;
const BLOCKED: u8 = u8::MAX - 1;
const OPEN: u8 = u8::MAX;
const _: () = assert!(MAX_BOARD_SIZE * MAX_BOARD_SIZE + 1 < BLOCKED as usize);
/// Distances the search can reach: one more than the cells of the largest board.
const MAX_LEVELS: usize = MAX_BOARD_SIZE * MAX_BOARD_SIZE + 1;
/// Per id (and [`BORDER`]): whether an agent may walk onto it before enemies are taken out
/// (`position_is_passable`: an agent, a power-up or a passage).
const WALKABLE: [bool; 16] = {
    let mut t = [false; 16];
    let mut id = 0;
    while id < 14 {
        t[id] = matches!(id, 0 | 6..=8 | 10..=13);
        id += 1;
    }
    t
};
/// Move directions in the order the reference tries neighbours: `(-1, 0), (1, 0), (0, -1),
/// (0, 1)`.
const NEIGHBOURS: [Action; 4] = [Action::Up, Action::Down, Action::Left, Action::Right];

/// A short list of actions (at most the five the final choice starts from).
type Directions = ArrayVec<Action, 5>;
/// Directions in range of a bomb, with the largest blast strength threatening each, in the
/// order the reference's `defaultdict` first saw them.
type UnsafeDirections = ArrayVec<(Action, u8), 4>;

/// The offset on the padded board of one step in `action`'s direction.
#[inline]
const fn offset(action: Action) -> isize {
    match action {
        Action::Up => -(STRIDE as isize),
        Action::Down => STRIDE as isize,
        Action::Left => -1,
        Action::Right => 1,
        Action::Stop | Action::Bomb => 0,
    }
}

/// The padded cell one step from `p` in `action`'s direction (possibly the border).
#[inline]
fn step(p: usize, action: Action) -> usize {
    p.wrapping_add_signed(offset(action))
}

/// The padded cell of board position (`row`, `col`).
#[inline]
fn cell(row: usize, col: usize) -> usize {
    (row + 1) * STRIDE + col + 1
}

/// The board row and column of padded cell `p` (on the board).
#[inline]
fn row_col(p: usize) -> (u8, u8) {
    ((p / STRIDE - 1) as u8, (p % STRIDE - 1) as u8)
}

/// The four neighbours of padded cell `p` in the order the reference tries them
/// ([`NEIGHBOURS`]).
#[inline]
fn neighbours(p: u8) -> [u8; 4] {
    NEIGHBOURS.map(|a| (p as usize).wrapping_add_signed(offset(a)) as u8)
}

/// The index in [`NEIGHBOURS`] of the step from padded cell `from` to its neighbour `to`.
#[inline]
fn direction_index(from: u8, to: u8) -> u8 {
    debug_assert!(neighbours(from).contains(&to), "{to} is not next to {from}");
    match to.wrapping_sub(from) {
        0xf0 => 0,
        0x10 => 1,
        0xff => 2,
        _ => 3,
    }
}

/// The reference's SimpleAgent, drawing its randomness from `R`.
///
/// With [`PyRandom`](super::pyrandom::PyRandom), re-seeded before each [`Agent::act`] as the
/// reference's `random` module was, it reproduces the reference's actions exactly; with the
/// default [`FastRng`] it plays the same policy, fast.
#[derive(Clone)]
pub struct SimpleAgent<R: AgentRng = FastRng> {
    rng: R,
    /// Padded cells of the last positions from which the agent fell through to a random
    /// move, oldest first.
    recently_visited: ArrayVec<u8, RECENTLY_VISITED_LENGTH>,
    /// The last direction taken towards an enemy (for standoffs).
    prev_direction: Option<Action>,
    search: Search,
}

impl<R: AgentRng> std::fmt::Debug for SimpleAgent<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let visited: Vec<Position> = self
            .recently_visited
            .iter()
            .map(|&p| {
                let (r, c) = row_col(p as usize);
                Position::new(r, c)
            })
            .collect();
        f.debug_struct("SimpleAgent")
            .field("recently_visited", &visited)
            .field("prev_direction", &self.prev_direction)
            .finish_non_exhaustive()
    }
}

impl SimpleAgent<FastRng> {
    /// An agent with a fast generator seeded from `seed`.
    pub fn from_seed(seed: u64) -> SimpleAgent<FastRng> {
        SimpleAgent::new(rand::SeedableRng::seed_from_u64(seed))
    }
}

impl<R: AgentRng> SimpleAgent<R> {
    /// A fresh agent (as at the start of a game) drawing from `rng`.
    pub fn new(rng: R) -> SimpleAgent<R> {
        SimpleAgent {
            rng,
            recently_visited: ArrayVec::new(),
            prev_direction: None,
            search: Search::new(),
        }
    }

    /// The generator, e.g. to re-seed it before an act.
    pub fn rng_mut(&mut self) -> &mut R {
        &mut self.rng
    }

    /// The decision for `obs` (the body of [`Agent::act`]).
    fn decide(&mut self, obs: &Observation) -> Action {
        let ammo = obs.ammo;
        let blast_strength = obs.blast_strength;
        let s = &mut self.search;
        let rng = &mut self.rng;
        s.prepare(obs);
        s.dijkstra(rng);

        // Move out of the way of bombs.
        let unsafe_directions = s.directions_in_range_of_bomb();
        if !unsafe_directions.is_empty() {
            let directions = s.find_safe_directions(&unsafe_directions);
            return choose(rng, &directions);
        }

        let targets = s.targets();
        // Bomb an adjacent enemy if that leaves a way out.
        if targets.enemy.is_some_and(|t| t.distance == 1) && s.maybe_bomb(ammo, blast_strength) {
            return Action::Bomb;
        }

        // Head for an enemy within three steps, but in a standoff (the same direction as
        // last time) only half of the time.
        if let Some(enemy) = targets.enemy {
            let direction = s.direction_to(rng, enemy);
            if self.prev_direction != Some(direction) || rng.random() < 0.5 {
                self.prev_direction = Some(direction);
                return direction;
            }
        }

        // Pick up a power-up within two steps.
        if let Some(powerup) = targets.powerup {
            return s.direction_to(rng, powerup);
        }

        if let Some(wood) = targets.wood {
            // Next to wood: bomb it if that leaves a way out, else wait.
            if wood.distance == 1 {
                return if s.maybe_bomb(ammo, blast_strength) {
                    Action::Bomb
                } else {
                    Action::Stop
                };
            }
            // Head for wood within two steps unless the next cell is in a bomb's line.
            let direction = s.direction_to(rng, wood);
            if !s.in_bomb_line(step(s.me, direction)) {
                return direction;
            }
        }

        // Otherwise a random move.
        self.random_move()
    }

    /// The last resort of [`SimpleAgent::decide`]: a random move that is possible, out of
    /// bombs' lines, and preferably not back to a recently visited cell; Stop only when
    /// nothing else is left. The agent's cell joins the recently visited ones.
    fn random_move(&mut self) -> Action {
        let s = &self.search;
        let mut directions = Directions::new();
        for direction in [
            Action::Stop,
            Action::Left,
            Action::Right,
            Action::Up,
            Action::Down,
        ] {
            let next = step(s.me, direction);
            if s.passable_at(next) && !s.in_bomb_line(next) {
                directions.push(direction);
            }
        }
        let fresh: Directions = directions
            .iter()
            .copied()
            .filter(|&d| !self.recently_visited.contains(&(step(s.me, d) as u8)))
            .collect();
        if !fresh.is_empty() {
            directions = fresh;
        }
        if directions.len() > 1 {
            directions.retain(|d| *d != Action::Stop);
        }
        if directions.is_empty() {
            directions.push(Action::Stop);
        }

        if self.recently_visited.is_full() {
            self.recently_visited.remove(0);
        }
        self.recently_visited.push(s.me as u8);

        choose(&mut self.rng, &directions)
    }
}

impl<R: AgentRng> Agent for SimpleAgent<R> {
    fn act(&mut self, obs: &Observation) -> Action {
        self.decide(obs)
    }

    fn reset(&mut self) {
        self.recently_visited.clear();
        self.prev_direction = None;
    }
}

/// `random.choice(directions)`: one index draw, even from a single direction.
#[inline]
fn choose<R: AgentRng>(rng: &mut R, directions: &[Action]) -> Action {
    directions[rng.below(directions.len())]
}

/// A bomb in view: its padded cell, board row and column, and blast strength.
#[derive(Clone, Copy, Debug)]
struct SeenBomb {
    cell: u8,
    row: u8,
    col: u8,
    strength: u8,
}

/// A cell the decision may head for: its padded cell and its search distance (1 to
/// [`NEAR`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Target {
    cell: u8,
    distance: u8,
}

/// The reference's `_near_enemy`, `_near_item` and `_near_wood` of one decision: the
/// nearest enemy within 3 search steps, power-up within 2 and wood within 2.
#[derive(Clone, Copy, Debug)]
struct Targets {
    enemy: Option<Target>,
    powerup: Option<Target>,
    wood: Option<Target>,
}

/// The kinds of target in [`Search::ranks`]' bytes, and how far each is looked for.
const ENEMY: usize = 0;
const POWERUP: usize = 1;
const WOOD: usize = 2;
const RADII: [u8; 3] = [3, 2, 2];
/// Per id, the ranks of the power-ups and of wood among their kinds' lists.
const ITEM_RANKS: [u32; 16] = {
    let mut t = [0u32; 16];
    t[Item::ExtraBomb as usize] = 1 << (8 * POWERUP);
    t[Item::IncrRange as usize] = 2 << (8 * POWERUP);
    t[Item::Kick as usize] = 3 << (8 * POWERUP);
    t[Item::Wood as usize] = 1 << (8 * WOOD);
    t
};

/// The working memory of one decision, on the padded board: the observation's cells, the
/// breadth-first search's distances and predecessors, and the bombs.
#[derive(Clone)]
struct Search {
    /// Cells per side of the board.
    size: u8,
    /// The agent's padded cell.
    me: usize,
    /// The agent's row and column.
    me_row: u8,
    me_col: u8,
    /// Item id per padded cell, [`BORDER`] all round.
    ids: [u8; PADDED],
    /// Per id: whether an agent may walk onto it (walkable and not an enemy).
    passable: [bool; 16],
    /// The enemies' ids, padded to three with AgentDummy's (which is not walkable).
    enemies: [u8; 3],
    /// Per id, byte `k` for target kind `k` ([`ENEMY`], [`POWERUP`], [`WOOD`]): 1 + the
    /// id's (last) index in that kind's list, 0 for ids of other kinds.
    ranks: [u32; 16],
    /// The cells the search holds (the reference's `dist`: the window, less fog, rigid
    /// walls and flames), those of them it expands once reached (the passable ones), and
    /// the passages among them.
    held: Cells,
    open: Cells,
    passage: Cells,
    /// The cells of the window that hold what the decision may head for (an enemy, a
    /// power-up or wood).
    sought: Cells,
    /// `within[d]`: the cells the search reached at distance `d` or less, for the
    /// distances found so far (see [`Search::grow`]); empty when the agent's own cell is
    /// not held.
    within: ArrayVec<Cells, MAX_LEVELS>,
    /// The cells of the last distance found that are expanded, and whether no cell is left
    /// to reach after it.
    expand: Cells,
    complete: bool,
    /// Distance + 1 per padded cell reached within [`NEAR`] by the reference's FIFO, and
    /// the marks of the cells not reached in the rows within `NEAR` of the agent
    /// (elsewhere stale values that nothing reads).
    level: [u8; PADDED],
    /// Predecessor on the search's path per padded cell within [`NEAR`] (the reference's
    /// `prev`): all of them after the FIFO, or those of [`Search::settled`] (the others
    /// hold stale values that nothing reads).
    prev: [u8; PADDED],
    /// The cells whose predecessor was drawn this decision (when not replaying the FIFO).
    settled: Cells,
    /// The search's FIFO queue; also the flood fill's stack.
    queue: [u8; PADDED],
    /// The ties met within distance [`NEAR`] in the order the search met them: a cell
    /// reached again at its own distance and its other predecessor, each settled by one
    /// draw after the search.
    tie_cells: [u8; PADDED],
    tie_prevs: [u8; PADDED],
    /// Flood-fill marks of [`Search::is_stuck`].
    seen: [bool; PADDED],
    /// Bombs in view, row-major, one per cell.
    bombs: ArrayVec<SeenBomb, { MAX_BOARD_SIZE * MAX_BOARD_SIZE }>,
}

impl Search {
    fn new() -> Search {
        Search {
            size: 0,
            me: cell(0, 0),
            me_row: 0,
            me_col: 0,
            ids: [BORDER; PADDED],
            passable: WALKABLE,
            enemies: [Item::AgentDummy as u8; 3],
            ranks: ITEM_RANKS,
            held: Cells::EMPTY,
            open: Cells::EMPTY,
            passage: Cells::EMPTY,
            sought: Cells::EMPTY,
            within: ArrayVec::new(),
            expand: Cells::EMPTY,
            complete: true,
            level: [0; PADDED],
            prev: [0; PADDED],
            settled: Cells::EMPTY,
            queue: [0; PADDED],
            tie_cells: [0; PADDED],
            tie_prevs: [0; PADDED],
            seen: [false; PADDED],
            bombs: ArrayVec::new(),
        }
    }

    /// Whether padded cell `p` can be walked onto (never the border).
    #[inline]
    fn passable_at(&self, p: usize) -> bool {
        self.passable[self.ids[p] as usize]
    }

    /// Reads the observation's cells, passability and bombs.
    fn prepare(&mut self, obs: &Observation) {
        let n = obs.board.size() as usize;
        if n != self.size as usize {
            self.ids = [BORDER; PADDED];
            self.size = n as u8;
        }
        for (r, row) in obs.board.cells().chunks_exact(n).enumerate() {
            let dst = &mut self.ids[cell(r, 0)..cell(r, 0) + n];
            if let (Ok(dst), Ok(row)) = (
                <&mut [u8; STANDARD_SIZE]>::try_from(&mut *dst),
                <&[u8; STANDARD_SIZE]>::try_from(row),
            ) {
                // The common board: a fixed-length copy, without a call.
                *dst = *row;
            } else {
                dst.copy_from_slice(row);
            }
        }
        self.me_row = obs.position.row;
        self.me_col = obs.position.col;
        self.me = cell(self.me_row as usize, self.me_col as usize);
        self.passable = WALKABLE;
        self.enemies = [Item::AgentDummy as u8; 3];
        self.ranks = ITEM_RANKS;
        for (k, (slot, &e)) in self.enemies.iter_mut().zip(&obs.enemies).enumerate() {
            self.passable[e as usize] = false;
            *slot = e as u8;
            self.ranks[e as usize] = (self.ranks[e as usize] & !0xff) | (k as u32 + 1);
        }

        // Row-major, one bomb per cell (the later in state order wins, as in the dense
        // array), only those with a positive blast strength (`np.where(map > 0)`).
        // Insertion sort: stable, and bombs in view are few.
        self.bombs.clear();
        for b in &obs.bombs {
            let bomb = SeenBomb {
                cell: cell(b.position.row as usize, b.position.col as usize) as u8,
                row: b.position.row,
                col: b.position.col,
                strength: b.blast_strength,
            };
            let mut k = self.bombs.len();
            self.bombs.push(bomb);
            while k > 0 && self.bombs[k - 1].cell > bomb.cell {
                self.bombs.swap(k - 1, k);
                k -= 1;
            }
        }
        let mut kept = 0;
        for k in 0..self.bombs.len() {
            let last_of_cell =
                k + 1 == self.bombs.len() || self.bombs[k + 1].cell != self.bombs[k].cell;
            if last_of_cell && self.bombs[k].strength > 0 {
                self.bombs[kept] = self.bombs[k];
                kept += 1;
            }
        }
        self.bombs.truncate(kept);
    }

    /// The reference's `_djikstra` (a breadth-first search despite the name) over the
    /// cells within Manhattan distance [`DEPTH`] that are not fog, rigid or flames.
    ///
    /// The scan window is `max(0, x - depth) .. min(size, x + depth)` per axis: it stops
    /// one short of `x + depth`, so a cell exactly `depth` rows below (or columns right of)
    /// the agent is left out. Cells that cannot be walked onto get a distance but are not
    /// expanded. When a cell is reached again at its own distance, one `random() < 0.5`
    /// draw decides whether the new predecessor replaces the old.
    ///
    /// The search goes a whole distance at a time over [`Cells`] ([`Search::grow`]),
    /// which answers which cells lie within which distance. Only the predecessors of
    /// cells within [`NEAR`] are ever walked back along. Replaying the reference
    /// (`R::REPLAYS_REFERENCE`), the whole search is made here, the reference's FIFO is
    /// followed cell by cell up to `NEAR` with each tie's draw settling it in the
    /// reference's order (all of them come before any tie farther out: the queue holds the
    /// cells by distance), and the ties beyond `NEAR`, whose predecessors nothing reads,
    /// are counted and only drawn, so that the generator ends where the reference's does.
    /// Otherwise distances are found as the decision asks for them, and a predecessor is
    /// drawn only when a path is walked back through its cell ([`Search::sampled_prev`]).
    ///
    /// (The reference also keeps each item's cells in a dict, with the agent's own cell
    /// added to the bombs' list when a bomb lies under it; the queries below walk the
    /// cells in the same orders instead, and nothing reads the bombs' list.)
    fn dijkstra<R: AgentRng>(&mut self, rng: &mut R) {
        self.within.clear();
        self.settled = Cells::EMPTY;
        self.complete = true;
        self.hold_window();
        let me = self.me as u8;
        if !self.held.has(me) {
            return;
        }
        self.within.push(Cells::single(me));
        self.expand = Cells::single(me).and(self.open);
        self.complete = false;
        if R::REPLAYS_REFERENCE {
            while self.grow() {}
            let ties = self.count_ties(me);
            let near = self.search_near(me);
            for (&q, &p) in self.tie_cells[..near].iter().zip(&self.tie_prevs[..near]) {
                let replace = rng.random() < 0.5;
                self.prev[if replace { q as usize } else { 0 }] = p;
            }
            for _ in near as u32..ties {
                rng.random();
            }
        }
    }

    /// Finds the cells of the next distance: false when no cell is left to reach.
    #[inline]
    fn grow(&mut self) -> bool {
        if self.complete {
            return false;
        }
        let reached = *self.within.last().expect("the search started");
        let next = self.expand.neighbours().and(self.held).and_not(reached);
        if next.is_empty() {
            self.complete = true;
            return false;
        }
        self.within.push(reached.or(next));
        self.expand = next.and(self.open);
        true
    }

    /// The cells the search reaches within distance `d` (all it reaches when that is
    /// farther than any).
    #[inline]
    fn reached_within(&mut self, d: u8) -> Cells {
        while self.within.len() <= d as usize && self.grow() {}
        match self.within.get(d as usize) {
            Some(&cells) => cells,
            None => self.within.last().copied().unwrap_or(Cells::EMPTY),
        }
    }

    /// The search's cells: [`Search::held`], [`Search::open`], [`Search::passage`] and
    /// [`Search::sought`].
    fn hold_window(&mut self) {
        let mut held = [0u16; 16];
        let mut open = [0u16; 16];
        let mut passage = [0u16; 16];
        let mut sought = [0u16; 16];
        let n = self.size as i32;
        let (mx, my) = (self.me_row as i32, self.me_col as i32);
        let (c0, c1) = ((my - DEPTH).max(0), (my + DEPTH).min(n));
        for r in (mx - DEPTH).max(0)..(mx + DEPTH).min(n) {
            let rest = DEPTH - (r - mx).abs();
            let lo = c0.max(my - rest);
            let hi = c1.min(my + rest + 1);
            if lo >= hi {
                continue;
            }
            // Padded columns lo + 1 ..= hi of padded row r + 1.
            let window = ((1u32 << (hi + 1)) - (1u32 << (lo + 1))) as u16;
            let start = cell(r as usize, 0) - 1;
            let ids: &[u8; STRIDE] = self.ids[start..start + STRIDE]
                .try_into()
                .expect("a padded row");
            let c = cells::classify(ids, self.enemies);
            held[r as usize + 1] = c.held & window;
            open[r as usize + 1] = c.open;
            passage[r as usize + 1] = c.passage;
            sought[r as usize + 1] = c.sought;
        }
        self.held = Cells::from_row_fn(|r| held[r]);
        self.open = Cells::from_row_fn(|r| open[r]);
        self.passage = Cells::from_row_fn(|r| passage[r]);
        self.sought = Cells::from_row_fn(|r| sought[r]);
    }

    /// The reference's FIFO from the agent's (held) cell through the cells at distance
    /// below [`NEAR`]: distances and predecessors of the cells within `NEAR`. Returns how
    /// many ties it wrote to [`Search::tie_cells`].
    ///
    /// Branch-free (first visits and ties are the common cases that are hard to
    /// predict): every neighbour is written to the queue's and the ties' next places,
    /// which count it only when it is one, and the level and predecessor of
    /// a cell that is not a first visit go to cell 0, a corner of the border that nothing
    /// reads. Every count stays below 256 (a cell is reached once, and again at most once
    /// from each other neighbour).
    fn search_near(&mut self, me: u8) -> usize {
        // Every cell a FIFO through distance NEAR - 1 looks at lies within NEAR rows of the
        // agent (and within the window: NEAR < DEPTH), and starts at its mark.
        let centre = self.me / STRIDE;
        for r in centre.saturating_sub(NEAR as usize)..(centre + NEAR as usize + 1).min(STRIDE) {
            let cells = r * STRIDE..(r + 1) * STRIDE;
            let ids: &[u8; STRIDE] = self.ids[cells.clone()].try_into().expect("a padded row");
            self.level[cells].copy_from_slice(&cells::marks(ids, self.enemies));
        }
        let mut tail = (self.level[me as usize] == OPEN) as u8;
        self.level[me as usize] = 1;
        self.queue[0] = me;
        let mut head = 0u8;
        let mut ties = 0u8;
        while head < tail {
            let p = self.queue[head as usize];
            let val = self.level[p as usize] + 1;
            if val > NEAR + 1 {
                break;
            }
            head += 1;
            for q in neighbours(p) {
                let l = self.level[q as usize];
                let first = val < l;
                let slot = if first { q as usize } else { 0 };
                self.level[slot] = val;
                self.prev[slot] = p;
                self.queue[tail as usize] = q;
                tail += (first & (l == OPEN)) as u8;
                self.tie_cells[ties as usize] = q;
                self.tie_prevs[ties as usize] = p;
                ties += (l == val) as u8;
            }
        }
        ties as usize
    }

    /// How many ties the reference's FIFO meets in all, once every distance is found.
    ///
    /// A cell at distance `d` is reached once from each expanded neighbour at `d - 1`,
    /// the first time a first visit and every other time a tie. Neighbours lie one
    /// distance apart (the board's cells alternate in colour like a chessboard, and every
    /// step changes it), so every pair of neighbouring expanded cells is one visit of the
    /// farther: the expanded cells' ties are the pairs less the cells (but the agent's
    /// own, never visited). A cell that is not expanded is visited by those of its
    /// expanded neighbours that are nearer, and has a tie only if it has two expanded
    /// neighbours at all; those few are counted one by one.
    fn count_ties(&self, me: u8) -> u32 {
        debug_assert!(self.complete);
        let reached = *self.within.last().expect("the search started");
        let expanded = reached.and(self.open);
        let me_expanded = expanded.has(me) as u32;
        let mut ties = expanded.adjacent_pairs() + me_expanded - expanded.len();
        let others = reached.and_not(self.open).and_not(self.within[0]);
        for q in expanded.twice_neighboured().and(others).iter() {
            let d = (1..self.within.len())
                .find(|&d| self.within[d].has(q))
                .expect("a reached cell lies within some distance");
            let nearer = self.ring(d - 1).and(expanded);
            let visits = neighbours(q).into_iter().filter(|&p| nearer.has(p)).count() as u32;
            ties += visits - 1;
        }
        ties
    }

    /// The cells at distance exactly `d` (found already).
    #[inline]
    fn ring(&self, d: usize) -> Cells {
        let nearer = if d == 0 {
            Cells::EMPTY
        } else {
            self.within[d - 1]
        };
        self.within[d].and_not(nearer)
    }

    /// The reference's `_directions_in_range_of_bomb`: for each bomb the search reaches
    /// within its blast strength (search distance, not straight line), the direction in
    /// which it lies along the agent's row or column (all four when the agent stands on
    /// it), with the largest threatening strength.
    fn directions_in_range_of_bomb(&mut self) -> UnsafeDirections {
        fn bump(ret: &mut UnsafeDirections, direction: Action, strength: u8) {
            match ret.iter_mut().find(|(d, _)| *d == direction) {
                Some((_, s)) => *s = (*s).max(strength),
                None => ret.push((direction, strength)),
            }
        }
        let mut ret = UnsafeDirections::new();
        let (x, y) = (self.me_row, self.me_col);
        for k in 0..self.bombs.len() {
            let b = self.bombs[k];
            if !self.reached_within(b.strength).has(b.cell) {
                continue;
            }
            if b.cell as usize == self.me {
                for direction in [Action::Right, Action::Left, Action::Up, Action::Down] {
                    bump(&mut ret, direction, b.strength);
                }
            } else if x == b.row {
                let direction = if y < b.col {
                    Action::Right
                } else {
                    Action::Left
                };
                bump(&mut ret, direction, b.strength);
            } else if y == b.col {
                let direction = if x < b.row { Action::Down } else { Action::Up };
                bump(&mut ret, direction, b.strength);
            }
        }
        ret
    }

    /// The reference's `_find_safe_directions`: where to go when in range of a bomb.
    ///
    /// Threatened from all four sides, the first threatened direction (in their order)
    /// whose next cell is free and does not leave the agent stuck in the blast's cross,
    /// else Stop. Otherwise the unthreatened directions onto a free or fogged cell; failing
    /// those, the threatened ones that stay on the board; failing those, Stop.
    fn find_safe_directions(&mut self, unsafe_directions: &UnsafeDirections) -> Directions {
        let mut safe = Directions::new();
        if unsafe_directions.len() == 4 {
            // As if a bomb were laid on the agent's cell (which is never a neighbour, so
            // only the flood fill needs to know).
            for &(direction, range) in unsafe_directions {
                let next = step(self.me, direction);
                if !self.passable_at(next) {
                    continue;
                }
                if !self.is_stuck(next, range) {
                    safe.push(direction);
                    return safe;
                }
            }
            safe.push(Action::Stop);
            return safe;
        }

        let mut disallowed = ArrayVec::<Action, 4>::new();
        for direction in NEIGHBOURS {
            let p = step(self.me, direction);
            let id = self.ids[p];
            if id == BORDER {
                disallowed.push(direction);
                continue;
            }
            if unsafe_directions.iter().any(|(d, _)| *d == direction) {
                continue;
            }
            if self.passable[id as usize] || id == Item::Fog as u8 {
                safe.push(direction);
            }
        }
        if safe.is_empty() {
            for &(direction, _) in unsafe_directions {
                if !disallowed.contains(&direction) {
                    safe.push(direction);
                }
            }
        }
        if safe.is_empty() {
            safe.push(Action::Stop);
        }
        safe
    }

    /// The reference's `is_stuck_direction`: whether every cell reachable from `next` (on
    /// the board with a bomb on the agent's cell) stays on `next`'s row or column within
    /// Manhattan distance `range` of it.
    ///
    /// The reference explores with a priority queue and stops at the first cell that breaks
    /// out; since it explores the whole reachable region otherwise, the answer does not
    /// depend on the order, and a plain flood fill gives the same.
    fn is_stuck(&mut self, next: usize, range: u8) -> bool {
        self.seen = [false; PADDED];
        let (nr, nc) = row_col(next);
        self.seen[next] = true;
        self.queue[0] = next as u8;
        let mut len = 1;
        while len > 0 {
            len -= 1;
            let p = self.queue[len] as usize;
            let (r, c) = row_col(p);
            if r != nr && c != nc {
                return false;
            }
            if r.abs_diff(nr) as u32 + c.abs_diff(nc) as u32 > range as u32 {
                return false;
            }
            for q in [p - STRIDE, p + STRIDE, p - 1, p + 1] {
                if self.seen[q] || q == self.me || !self.passable_at(q) {
                    continue;
                }
                self.seen[q] = true;
                self.queue[len] = q as u8;
                len += 1;
            }
        }
        true
    }

    /// The reference's `_maybe_bomb`: with ammo, whether some reachable passage lies
    /// beyond the blast strength or off the agent's row and column. Distances are found
    /// only until such a passage is.
    ///
    /// The reference iterates `items.get(Passage)`, which is `None`, and would raise, when
    /// the search holds no passage; here no passage simply means no way out (false).
    fn maybe_bomb(&mut self, ammo: u8, blast_strength: u8) -> bool {
        if ammo < 1 {
            return false;
        }
        let cross = Cells::cross(self.me / STRIDE, self.me % STRIDE);
        let blast = self.reached_within(blast_strength).and(cross);
        let passage = self.passage.and_not(blast);
        loop {
            match self.within.last() {
                None => return false,
                Some(&reached) if !reached.and(passage).is_empty() => return true,
                Some(_) => {}
            }
            if !self.grow() {
                return false;
            }
        }
    }

    /// The reference's `_nearest_position` for each kind of target (enemies, power-ups,
    /// wood), with `_is_adjacent_enemy` and `_near_wood` at distance 1 read off them.
    ///
    /// The reference goes through a kind's items in order and each one's cells row-major,
    /// taking every candidate at most as far as the best so far (`<=`): the last of the
    /// nearest wins. It starts from the largest distance in the search (possibly
    /// infinite), which every candidate is within, so that start bounds nothing. So the
    /// winner is the nearest, among those the one whose item comes last in the list, among
    /// those the last row-major: the largest key (`NEAR` - distance, rank, padded cell)
    /// over the cells reached within the kind's radius, all three kinds in one pass over
    /// the cells within [`NEAR`] that hold any of them ([`Search::sought`]).
    fn targets(&mut self) -> Targets {
        let mut keys = [0u32; 3];
        let mut nearer = self.reached_within(0);
        for d in 1..=NEAR {
            let within = self.reached_within(d);
            for p in within.and_not(nearer).and(self.sought).iter() {
                let ranks = self.ranks[self.ids[p as usize] as usize];
                for (kind, key) in keys.iter_mut().enumerate() {
                    let rank = (ranks >> (8 * kind)) & 0xff;
                    let candidate = ((NEAR - d) as u32) << 16 | rank << 8 | p as u32;
                    let counts = rank != 0 && d <= RADII[kind];
                    *key = (*key).max(if counts { candidate } else { 0 });
                }
            }
            nearer = within;
        }
        let target = |key: u32| {
            (key != 0).then(|| Target {
                cell: key as u8,
                distance: NEAR - (key >> 16) as u8,
            })
        };
        Targets {
            enemy: target(keys[ENEMY]),
            powerup: target(keys[POWERUP]),
            wood: target(keys[WOOD]),
        }
    }

    /// The reference's `_get_direction_towards_position`: the first step on the search's
    /// path to `target`, walked back through the predecessors.
    fn direction_to<R: AgentRng>(&mut self, rng: &mut R, target: Target) -> Action {
        let mut next = target.cell;
        for d in (2..=target.distance).rev() {
            next = if R::REPLAYS_REFERENCE {
                self.prev[next as usize]
            } else {
                self.sampled_prev(rng, next, d)
            };
        }
        NEIGHBOURS[direction_index(self.me as u8, next) as usize]
    }

    /// The predecessor of cell `q` at distance `d` (2 or 3) that the reference's FIFO
    /// leaves, drawn as likely as there: `q` is visited by its expanded neighbours at
    /// `d - 1` in the order the FIFO takes them, the first visit setting the predecessor
    /// and each later one replacing it on a draw below 0.5, so the last visitor is kept
    /// with probability 1/2, the one before with 1/4, and so on, the first with what is
    /// left. Drawn from the last visitor back; once per decision, so that every path
    /// through `q` agrees.
    fn sampled_prev<R: AgentRng>(&mut self, rng: &mut R, q: u8, d: u8) -> u8 {
        if self.settled.has(q) {
            return self.prev[q as usize];
        }
        let visitors_of = self.ring(d as usize - 1).and(self.open);
        let mut visitors = ArrayVec::<(u8, u8), 4>::new();
        for v in neighbours(q) {
            if visitors_of.has(v) {
                visitors.push((self.fifo_order(v, d - 1), v));
            }
        }
        visitors.sort_unstable();
        let (&(_, first), later) = visitors
            .split_first()
            .expect("a reached cell has a visitor");
        let chosen = later
            .iter()
            .rev()
            .find(|_| rng.random() < 0.5)
            .map_or(first, |&(_, v)| v);
        self.prev[q as usize] = chosen;
        self.settled.insert_if(q, true);
        chosen
    }

    /// Where expanded cell `c` at distance `d` (1 or 2) comes in the reference's FIFO
    /// among the cells at its distance: those at 1 in the order the agent's neighbours
    /// are tried; those at 2 first by the order of the cell at 1 that reached them first,
    /// then in the order that cell's neighbours are tried.
    fn fifo_order(&self, c: u8, d: u8) -> u8 {
        let me = self.me as u8;
        if d == 1 {
            return direction_index(me, c);
        }
        let ring1 = self.ring(1).and(self.open);
        let (k, first) = neighbours(me)
            .into_iter()
            .enumerate()
            .find(|&(_, v)| ring1.has(v) && neighbours(v).contains(&c))
            .expect("a cell at distance 2 was reached from one at 1");
        4 * k as u8 + direction_index(first, c)
    }

    /// The reference's `_filter_unsafe_directions` for one next cell: whether it lies on a
    /// bomb's row or column within its blast strength (walls do not shield).
    fn in_bomb_line(&self, next: usize) -> bool {
        let (r, c) = row_col(next);
        self.bombs.iter().any(|b| {
            (r == b.row && c.abs_diff(b.col) <= b.strength)
                || (c == b.col && r.abs_diff(b.row) <= b.strength)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pyrandom::PyRandom;
    use rules::config::GameType;
    use rules::observation::ObsBomb;

    /// Agent 0 at `at` on an empty 11x11 FFA board.
    fn open_board(at: Position) -> Observation {
        let mut obs = Observation::empty(11);
        obs.game_type = GameType::Ffa;
        obs.position = at;
        obs.board.set(at, Item::Agent0);
        obs.ammo = 1;
        obs.blast_strength = 2;
        obs.teammate = Item::AgentDummy;
        obs.enemies = [Item::Agent1, Item::Agent2, Item::Agent3]
            .into_iter()
            .collect();
        obs
    }

    fn bomb(row: u8, col: u8, blast_strength: u8) -> ObsBomb {
        ObsBomb {
            position: Position::new(row, col),
            blast_strength,
            life: 9,
            moving: None,
        }
    }

    fn unsafe_directions(obs: &Observation) -> UnsafeDirections {
        let mut s = Search::new();
        s.prepare(obs);
        s.dijkstra(&mut PyRandom::seeded(1));
        s.directions_in_range_of_bomb()
    }

    #[test]
    fn the_search_window_stops_short_of_depth_below_and_right() {
        // From row 0 the window covers rows 0..10: a bomb 10 rows down, 10 steps away, is
        // outside the search and so not a threat, even with strength 10.
        let mut obs = open_board(Position::new(0, 0));
        obs.bombs.push(bomb(10, 0, 10));
        assert!(unsafe_directions(&obs).is_empty());
        // The same from the right.
        let mut obs = open_board(Position::new(0, 0));
        obs.bombs.push(bomb(0, 10, 10));
        assert!(unsafe_directions(&obs).is_empty());
        // One row further down, the window reaches row 10.
        let mut obs = open_board(Position::new(1, 0));
        obs.bombs.push(bomb(10, 0, 10));
        assert_eq!(unsafe_directions(&obs).as_slice(), &[(Action::Down, 10)]);
        // Upwards the window reaches `x - depth` itself.
        let mut obs = open_board(Position::new(10, 0));
        obs.bombs.push(bomb(0, 0, 10));
        assert_eq!(unsafe_directions(&obs).as_slice(), &[(Action::Up, 10)]);
    }

    #[test]
    fn bombs_are_taken_row_major_and_the_later_of_a_cell_wins() {
        let mut obs = open_board(Position::new(5, 5));
        obs.bombs.push(bomb(5, 7, 3));
        obs.bombs.push(bomb(3, 5, 2));
        obs.bombs.push(bomb(5, 7, 4));
        obs.bombs.push(bomb(5, 5, 2));
        let mut s = Search::new();
        s.prepare(&obs);
        let seen: Vec<(u8, u8, u8)> = s.bombs.iter().map(|b| (b.row, b.col, b.strength)).collect();
        assert_eq!(seen, [(3, 5, 2), (5, 5, 2), (5, 7, 4)]);
        // The unsafe directions follow that order: Up from the first bomb, then the four
        // of the bomb underfoot (Right, Left, Up already, Down), Right raised to 4.
        s.dijkstra(&mut PyRandom::seeded(1));
        assert_eq!(
            s.directions_in_range_of_bomb().as_slice(),
            &[
                (Action::Up, 2),
                (Action::Right, 4),
                (Action::Left, 2),
                (Action::Down, 2)
            ]
        );
    }

    #[test]
    fn no_passage_in_reach_means_no_bomb() {
        // Walled in by wood with rigid walls everywhere else: the reference's `_maybe_bomb`
        // would raise (no passage in the search); here the agent waits.
        let mut obs = open_board(Position::new(0, 0));
        let board = obs.board;
        for p in board.positions() {
            obs.board.set(p, Item::Rigid);
        }
        obs.board.set(Position::new(0, 0), Item::Agent0);
        obs.board.set(Position::new(0, 1), Item::Wood);
        obs.board.set(Position::new(1, 0), Item::Wood);
        let mut agent = SimpleAgent::new(PyRandom::seeded(3));
        assert_eq!(agent.act(&obs), Action::Stop);
    }

    /// The action an agent with `rng`, in the given state of its game, takes on `obs`.
    fn act_as<R: AgentRng>(
        rng: R,
        obs: &Observation,
        visited: &ArrayVec<u8, RECENTLY_VISITED_LENGTH>,
        prev_direction: Option<Action>,
    ) -> Action {
        let mut agent = SimpleAgent::new(rng);
        agent.recently_visited = visited.clone();
        agent.prev_direction = prev_direction;
        agent.act(obs)
    }

    #[test]
    fn drawing_only_what_decides_keeps_every_action_as_likely() {
        // Decisions met in whole games, each taken many times by the agent replaying the
        // reference's draws and by the one drawing only what decides: per decision a 2 x 6
        // table of action counts, whose chi-square statistics, summed, stay near their
        // degrees of freedom when the two distributions are the same.
        use rules::config::Config;
        const DRAWS: u64 = 400;
        let (mut chi2, mut dof, mut points) = (0.0f64, 0u32, 0u64);
        let configs = [
            Config::team(),
            Config::team(),
            Config::team(),
            Config::ffa(),
            Config::ffa(),
        ];
        for (seed, config) in configs.into_iter().enumerate() {
            let game = rules::Game::new(config).unwrap();
            let mut state = game.new_initial_state(seed as u64);
            let mut agents: Vec<SimpleAgent<FastRng>> = (0..4)
                .map(|s| SimpleAgent::from_seed(seed as u64 * 4 + s))
                .collect();
            for t in 0.. {
                let mut actions = [Action::Stop; 4];
                for (seat, agent) in agents.iter_mut().enumerate() {
                    if !state.agents[seat].alive {
                        continue;
                    }
                    let obs = state.observation(seat);
                    if t % 3 == 0 {
                        let (visited, prev) =
                            (agent.recently_visited.clone(), agent.prev_direction);
                        let mut counts = [[0u32; 6]; 2];
                        // Seeds of their own per decision: the same seeds for every
                        // decision would tie the decisions' deviations together.
                        for k in points * DRAWS..(points + 1) * DRAWS {
                            let exact = act_as(PyRandom::seeded(k), &obs, &visited, prev);
                            let fast = act_as::<FastRng>(
                                rand::SeedableRng::seed_from_u64(k),
                                &obs,
                                &visited,
                                prev,
                            );
                            counts[0][exact as usize] += 1;
                            counts[1][fast as usize] += 1;
                        }
                        let mut this = 0.0;
                        let mut used = 0;
                        for a in 0..6 {
                            let total = counts[0][a] + counts[1][a];
                            if total == 0 {
                                continue;
                            }
                            used += 1;
                            let expected = total as f64 / 2.0;
                            for row in &counts {
                                this += (row[a] as f64 - expected).powi(2) / expected;
                            }
                        }
                        chi2 += this;
                        dof += used - 1;
                        points += 1;
                    }
                    actions[seat] = agent.act(&obs);
                }
                if state.step(&actions).done {
                    break;
                }
            }
        }
        let bound = dof as f64 + 5.0 * (2.0 * dof as f64).sqrt();
        eprintln!("{points} decisions, chi-square {chi2:.1} over {dof} degrees of freedom");
        assert!(dof > 100, "too few decisions with a choice: {dof}");
        assert!(
            chi2 < bound,
            "chi-square {chi2:.1} over {dof} degrees of freedom (bound {bound:.1})"
        );
    }

    #[test]
    fn reset_forgets_the_game() {
        let obs = open_board(Position::new(5, 5));
        let mut agent = SimpleAgent::new(PyRandom::seeded(3));
        let first = agent.act(&obs);
        assert!(first.is_move(), "{first:?}");
        assert_eq!(agent.recently_visited.len(), 1);
        agent.reset();
        assert!(agent.recently_visited.is_empty());
        assert_eq!(agent.prev_direction, None);
        agent.rng_mut().seed(3);
        assert_eq!(agent.act(&obs), first);
    }
}
