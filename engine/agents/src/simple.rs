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
/// The search keeps a level per cell: distance + 1 for cells reached, or one of two marks.
/// This one for a cell the search does not hold at all (absent from the reference's
/// `dist`); it compares below every level reached.
const ABSENT: u8 = 0;
/// Search level of a cell the search holds but has not reached (the reference's `np.inf`).
const UNREACHED: u8 = u8::MAX;
/// Per id (and [`BORDER`]): the search level a cell starts at, [`ABSENT`] for the ids the
/// search leaves out (fog, rigid walls, flames; the border is never scanned).
const START_LEVEL: [u8; 16] = {
    let mut t = [UNREACHED; 16];
    t[Item::Fog as usize] = ABSENT;
    t[Item::Rigid as usize] = ABSENT;
    t[Item::Flames as usize] = ABSENT;
    t[BORDER as usize] = ABSENT;
    t
};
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
        s.prepare(obs);
        s.dijkstra(&mut self.rng);

        // Move out of the way of bombs.
        let unsafe_directions = s.directions_in_range_of_bomb();
        if !unsafe_directions.is_empty() {
            let directions = s.find_safe_directions(&unsafe_directions);
            return choose(&mut self.rng, &directions);
        }

        // Bomb an adjacent enemy if that leaves a way out.
        if s.is_adjacent_enemy(&obs.enemies) && s.maybe_bomb(ammo, blast_strength) {
            return Action::Bomb;
        }

        // Head for an enemy within three steps, but in a standoff (the same direction as
        // last time) only half of the time.
        if let Some(direction) = s.nearest_direction(&obs.enemies, 3) {
            if self.prev_direction != Some(direction) || self.rng.random() < 0.5 {
                self.prev_direction = Some(direction);
                return direction;
            }
        }

        // Pick up a power-up within two steps.
        const POWERUPS: [Item; 3] = [Item::ExtraBomb, Item::IncrRange, Item::Kick];
        if let Some(direction) = s.nearest_direction(&POWERUPS, 2) {
            return direction;
        }

        // Next to wood: bomb it if that leaves a way out, else wait.
        if s.nearest_direction(&[Item::Wood], 1).is_some() {
            return if s.maybe_bomb(ammo, blast_strength) {
                Action::Bomb
            } else {
                Action::Stop
            };
        }

        // Head for wood within two steps unless the next cell is in a bomb's line.
        if let Some(direction) = s.nearest_direction(&[Item::Wood], 2) {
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

/// The working memory of one decision, on the padded board: the observation's cells, the
/// breadth-first search's levels and predecessors, and the bombs.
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
    /// Search level per padded cell: distance + 1, [`ABSENT`] outside the search,
    /// [`UNREACHED`] for cells it holds but did not reach.
    level: [u8; PADDED],
    /// Predecessor on the search's path per padded cell (the reference's `prev`), set for
    /// the cells reached (the others hold stale values that nothing reads).
    prev: [u8; PADDED],
    /// The search's FIFO queue; also the flood fill's stack.
    queue: [u8; PADDED],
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
            level: [ABSENT; PADDED],
            prev: [0; PADDED],
            queue: [0; PADDED],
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
        for &e in &obs.enemies {
            self.passable[e as usize] = false;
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
    /// expanded (the reference queues them and skips them when taken out; here they are
    /// not queued, which leaves the order of the others unchanged). When a cell is reached
    /// again at its own distance, one `random() < 0.5` draw decides whether the new
    /// predecessor replaces the old.
    ///
    /// (The reference also keeps each item's cells in a dict, with the agent's own cell
    /// added to the bombs' list when a bomb lies under it; the queries below walk the
    /// cells in the same orders instead, and nothing reads the bombs' list.)
    fn dijkstra<R: AgentRng>(&mut self, rng: &mut R) {
        self.level = [ABSENT; PADDED];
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
            let base = cell(r as usize, 0);
            for p in base + lo as usize..base + hi as usize {
                self.level[p] = START_LEVEL[self.ids[p] as usize];
            }
        }

        let me = self.me;
        if self.level[me] == ABSENT {
            return;
        }
        self.level[me] = 1;
        let mut tail = 0;
        if self.passable_at(me) {
            self.queue[0] = me as u8;
            tail = 1;
        }
        // FIFO with unit steps: a cell's first distance is final, so each cell enters the
        // queue at most once. ABSENT (0) never compares equal to or above a level reached.
        let mut head = 0;
        while head < tail {
            let p = self.queue[head] as usize;
            head += 1;
            let val = self.level[p] + 1;
            for q in [p - STRIDE, p + STRIDE, p - 1, p + 1] {
                // Branch-free first visits (the common case that is hard to predict).
                let l = self.level[q];
                let first = val < l;
                self.level[q] = if first { val } else { l };
                self.prev[q] = if first { p as u8 } else { self.prev[q] };
                self.queue[tail] = q as u8;
                tail += (first & self.passable_at(q)) as usize;
                if val == l && rng.random() < 0.5 {
                    self.prev[q] = p as u8;
                }
            }
        }
    }

    /// The search distance of padded cell `p`, `None` when the search holds it but did not
    /// reach it or does not hold it.
    #[inline]
    fn reached(&self, p: usize) -> Option<u8> {
        let l = self.level[p];
        (l != ABSENT && l != UNREACHED).then(|| l - 1)
    }

    /// The reference's `_directions_in_range_of_bomb`: for each bomb the search reaches
    /// within its blast strength (search distance, not straight line), the direction in
    /// which it lies along the agent's row or column (all four when the agent stands on
    /// it), with the largest threatening strength.
    fn directions_in_range_of_bomb(&self) -> UnsafeDirections {
        fn bump(ret: &mut UnsafeDirections, direction: Action, strength: u8) {
            match ret.iter_mut().find(|(d, _)| *d == direction) {
                Some((_, s)) => *s = (*s).max(strength),
                None => ret.push((direction, strength)),
            }
        }
        let mut ret = UnsafeDirections::new();
        let (x, y) = (self.me_row, self.me_col);
        for b in &self.bombs {
            match self.reached(b.cell as usize) {
                Some(d) if d <= b.strength => {}
                _ => continue,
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

    /// The reference's `_is_adjacent_enemy`: an enemy one search step away (so on a
    /// neighbouring cell).
    fn is_adjacent_enemy(&self, enemies: &[Item]) -> bool {
        NEIGHBOURS.iter().any(|&d| {
            let p = step(self.me, d);
            self.reached(p) == Some(1) && enemies.iter().any(|&e| e as u8 == self.ids[p])
        })
    }

    /// The reference's `_maybe_bomb`: with ammo, whether some reachable passage lies
    /// beyond the blast strength or off the agent's row and column.
    ///
    /// The reference iterates `items.get(Passage)`, which is `None`, and would raise, when
    /// the search holds no passage; here no passage simply means no way out (false).
    fn maybe_bomb(&self, ammo: u8, blast_strength: u8) -> bool {
        if ammo < 1 {
            return false;
        }
        let n = self.size as usize;
        (0..n).any(|r| {
            (cell(r, 0)..cell(r, 0) + n).any(|p| {
                if self.ids[p] != Item::Passage as u8 {
                    return false;
                }
                let Some(d) = self.reached(p) else {
                    return false;
                };
                let (pr, pc) = row_col(p);
                d > blast_strength || (pr != self.me_row && pc != self.me_col)
            })
        })
    }

    /// The reference's `_nearest_position` followed by `_get_direction_towards_position`:
    /// the first step towards the nearest cell holding one of `objs` within `radius`
    /// search steps.
    ///
    /// The reference goes through `objs` in order and each one's cells row-major, taking
    /// every candidate at most as far as the best so far (`<=`): the last of the nearest
    /// wins. It starts from the largest distance in the search (possibly infinite), which
    /// every candidate is within, so that start bounds nothing. Candidates lie within
    /// Manhattan distance `radius`, so only that diamond is scanned, row-major, keeping the
    /// candidate that comes last in the reference's order among the nearest.
    fn nearest_direction(&self, objs: &[Item], radius: u8) -> Option<Action> {
        // Per id: 1 + its (last) index in objs, 0 for ids not searched for.
        let mut rank = [0u8; 16];
        for (k, &o) in objs.iter().enumerate() {
            rank[o as usize] = k as u8 + 1;
        }
        // (distance, rank, cell)
        let mut best: Option<(u8, u8, usize)> = None;
        let n = self.size as i32;
        let r = radius as i32;
        let (mx, my) = (self.me_row as i32, self.me_col as i32);
        for row in (mx - r).max(0)..=(mx + r).min(n - 1) {
            let rest = r - (row - mx).abs();
            let base = cell(row as usize, 0);
            for col in (my - rest).max(0)..=(my + rest).min(n - 1) {
                let p = base + col as usize;
                let k = rank[self.ids[p] as usize];
                if k == 0 {
                    continue;
                }
                let Some(d) = self.reached(p) else {
                    continue;
                };
                if d > radius {
                    continue;
                }
                if best.is_none_or(|(bd, bk, _)| d < bd || (d == bd && k >= bk)) {
                    best = Some((d, k, p));
                }
            }
        }
        let (_, _, target) = best?;
        // Walk back to the cell next to the agent: a candidate at distance d is d - 1
        // predecessors from it (the agent's own cell is never a candidate: its item is
        // not searched for).
        let mut next = target;
        for _ in 0..radius {
            if self.prev[next] as usize == self.me {
                break;
            }
            next = self.prev[next] as usize;
        }
        NEIGHBOURS.into_iter().find(|&d| step(self.me, d) == next)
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
