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
//! - the search's cells and the per-item lists are in row-major order over the scan window;
//! - bombs are taken in row-major order of the observation's dense blast-strength map (the
//!   reference reads them back with `np.where`), one per cell, the later in state order
//!   winning where two share a cell;
//! - the unsafe directions keep the order in which the bombs first named them.
//!
//! Per-act working memory lives in fixed-size arrays inside the agent: `act` does not
//! allocate.

use super::{Agent, AgentRng, FastRng};
use crate::action::Action;
use crate::config::MAX_CELLS;
use crate::item::Item;
use crate::observation::Observation;
use crate::position::Position;
use arrayvec::ArrayVec;

/// How far (Manhattan) the reference's search looks.
const DEPTH: i32 = 10;
/// How many of the last "uninteresting" positions the agent avoids returning to.
const RECENTLY_VISITED_LENGTH: usize = 6;
/// Distance of a cell the search holds but has not reached (the reference's `np.inf`).
const INF: u16 = u16::MAX - 1;
/// Distance of a cell the search does not hold at all (absent from the reference's `dist`).
const ABSENT: u16 = u16::MAX;
/// No predecessor (the reference's `None` in `prev`).
const NO_CELL: u16 = u16::MAX;
/// Item ids run 0..=13.
const NUM_ITEMS: usize = 14;
/// Move directions in the order the reference tries neighbours: `(-1, 0), (1, 0), (0, -1),
/// (0, 1)`.
const NEIGHBOURS: [Action; 4] = [Action::Up, Action::Down, Action::Left, Action::Right];

/// A short list of actions (at most the five the final choice starts from).
type Directions = ArrayVec<Action, 5>;
/// Directions in range of a bomb, with the largest blast strength threatening each, in the
/// order the reference's `defaultdict` first saw them.
type UnsafeDirections = ArrayVec<(Action, u8), 4>;

/// The reference's SimpleAgent, drawing its randomness from `R`.
///
/// With [`PyRandom`](super::pyrandom::PyRandom), re-seeded before each [`Agent::act`] as the
/// reference's `random` module was, it reproduces the reference's actions exactly; with the
/// default [`FastRng`] it plays the same policy, fast.
#[derive(Clone)]
pub struct SimpleAgent<R: AgentRng = FastRng> {
    rng: R,
    /// The last positions from which the agent fell through to a random move, oldest first.
    recently_visited: ArrayVec<Position, RECENTLY_VISITED_LENGTH>,
    /// The last direction taken towards an enemy (for standoffs).
    prev_direction: Option<Action>,
    search: Search,
}

impl<R: AgentRng> std::fmt::Debug for SimpleAgent<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimpleAgent")
            .field("recently_visited", &self.recently_visited)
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
        let board = obs.board.cells();
        let ammo = obs.ammo;
        let blast_strength = obs.blast_strength;
        let s = &mut self.search;
        s.prepare(obs);
        s.dijkstra(board, &mut self.rng);

        // Move out of the way of bombs.
        let unsafe_directions = s.directions_in_range_of_bomb();
        if !unsafe_directions.is_empty() {
            let directions = s.find_safe_directions(board, &unsafe_directions);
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
            if !s.in_bomb_line(s.me_pos.step(direction, s.size)) {
                return direction;
            }
        }

        // Otherwise a random move that is possible, out of bombs' lines, and preferably not
        // back to a recently visited cell; Stop only when nothing else is left.
        let mut directions = Directions::new();
        for direction in [
            Action::Stop,
            Action::Left,
            Action::Right,
            Action::Up,
            Action::Down,
        ] {
            let next = s.me_pos.step(direction, s.size);
            let valid = next.is_some_and(|p| s.passable_at(board, s.index(p)));
            if valid && !s.in_bomb_line(next) {
                directions.push(direction);
            }
        }
        let fresh: Directions = directions
            .iter()
            .copied()
            .filter(|&d| {
                let next = s.me_pos.step(d, s.size);
                !next.is_some_and(|p| self.recently_visited.contains(&p))
            })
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
        self.recently_visited.push(s.me_pos);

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

/// The working memory of one decision: the observation's geometry, the breadth-first
/// search's distances and predecessors, the cells of each item it holds and the bombs.
#[derive(Clone)]
struct Search {
    /// Cells per side.
    size: u8,
    me_pos: Position,
    /// Index of the agent's cell.
    me: u16,
    /// Per item id: whether an agent may walk onto it (`position_is_passable`: an agent,
    /// a power-up or a passage, and not an enemy).
    passable: [bool; NUM_ITEMS],
    /// Search distance per cell: [`ABSENT`] outside the search, [`INF`] unreached.
    dist: [u16; MAX_CELLS],
    /// Predecessor on the search's path per cell, [`NO_CELL`] for none.
    prev: [u16; MAX_CELLS],
    /// The search's FIFO queue; also the flood fill's stack.
    queue: [u16; MAX_CELLS],
    /// Flood-fill marks of [`Search::is_stuck`].
    seen: [bool; MAX_CELLS],
    /// Per item id, the cells of the search holding it, row-major (the reference's
    /// `items`); `item_len` of each list are in use.
    item_cells: [[u16; MAX_CELLS]; NUM_ITEMS],
    item_len: [u16; NUM_ITEMS],
    /// Bombs in view as (cell, blast strength), row-major, one per cell.
    bombs: ArrayVec<(u16, u8), MAX_CELLS>,
}

impl Search {
    fn new() -> Search {
        Search {
            size: 0,
            me_pos: Position::default(),
            me: 0,
            passable: [false; NUM_ITEMS],
            dist: [ABSENT; MAX_CELLS],
            prev: [NO_CELL; MAX_CELLS],
            queue: [0; MAX_CELLS],
            seen: [false; MAX_CELLS],
            item_cells: [[0; MAX_CELLS]; NUM_ITEMS],
            item_len: [0; NUM_ITEMS],
            bombs: ArrayVec::new(),
        }
    }

    #[inline]
    fn index(&self, p: Position) -> usize {
        p.row as usize * self.size as usize + p.col as usize
    }

    #[inline]
    fn position(&self, i: usize) -> Position {
        let n = self.size as usize;
        Position::new((i / n) as u8, (i % n) as u8)
    }

    /// Whether cell `i` of `board` can be walked onto.
    #[inline]
    fn passable_at(&self, board: &[u8], i: usize) -> bool {
        self.passable[board[i] as usize]
    }

    /// The cells of the search holding `item`, row-major.
    #[inline]
    fn items(&self, item: Item) -> &[u16] {
        let k = item as usize;
        &self.item_cells[k][..self.item_len[k] as usize]
    }

    /// Reads the observation's geometry, passability and bombs.
    fn prepare(&mut self, obs: &Observation) {
        self.size = obs.board.size();
        self.me_pos = obs.position;
        self.me = self.index(obs.position) as u16;
        for (id, p) in self.passable.iter_mut().enumerate() {
            let walkable = matches!(id, 0 | 6..=8 | 10..=13);
            *p = walkable && !obs.enemies.iter().any(|e| *e as usize == id);
        }

        // Row-major, one bomb per cell (the later in state order wins, as in the dense
        // array), only those with a positive blast strength (`np.where(map > 0)`).
        // Insertion sort: stable, and bombs in view are few.
        self.bombs.clear();
        for b in &obs.bombs {
            let cell = self.index(b.position) as u16;
            let mut k = self.bombs.len();
            self.bombs.push((cell, b.blast_strength));
            while k > 0 && self.bombs[k - 1].0 > cell {
                self.bombs.swap(k - 1, k);
                k -= 1;
            }
        }
        let mut kept = 0;
        for k in 0..self.bombs.len() {
            let last_of_cell = k + 1 == self.bombs.len() || self.bombs[k + 1].0 != self.bombs[k].0;
            if last_of_cell && self.bombs[k].1 > 0 {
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
    /// one short of `x + depth`, so a cell exactly `depth` rows below (or columns right)
    /// is left out. Cells that cannot be walked onto get a distance but are not expanded.
    /// When a cell is reached again at its own distance, one `random() < 0.5` draw decides
    /// whether the new predecessor replaces the old.
    ///
    /// (The reference also appends the agent's own cell to `items[Bomb]` when a bomb lies
    /// there; nothing reads that list, so it is not kept here.)
    fn dijkstra<R: AgentRng>(&mut self, board: &[u8], rng: &mut R) {
        let n = self.size as i32;
        let cells = (n * n) as usize;
        self.dist[..cells].fill(ABSENT);
        self.item_len = [0; NUM_ITEMS];
        let (mx, my) = (self.me_pos.row as i32, self.me_pos.col as i32);
        let me = self.me as usize;
        let mut tail = 0;
        for r in (mx - DEPTH).max(0)..(mx + DEPTH).min(n) {
            for c in (my - DEPTH).max(0)..(my + DEPTH).min(n) {
                if (r - mx).abs() + (c - my).abs() > DEPTH {
                    continue;
                }
                let i = (r * n + c) as usize;
                let id = board[i];
                if id == Item::Fog as u8 || id == Item::Rigid as u8 || id == Item::Flames as u8 {
                    continue;
                }
                self.prev[i] = NO_CELL;
                let k = id as usize;
                self.item_cells[k][self.item_len[k] as usize] = i as u16;
                self.item_len[k] += 1;
                if i == me {
                    self.dist[i] = 0;
                    self.queue[tail] = i as u16;
                    tail += 1;
                } else {
                    self.dist[i] = INF;
                }
            }
        }

        // FIFO with unit steps: a cell's first distance is final, so each cell enters the
        // queue at most once.
        let mut head = 0;
        while head < tail {
            let i = self.queue[head] as usize;
            head += 1;
            if !self.passable_at(board, i) {
                continue;
            }
            let val = self.dist[i] + 1;
            let (x, y) = (i as i32 / n, i as i32 % n);
            for (dx, dy) in [(-1, 0), (1, 0), (0, -1), (0, 1)] {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= n || ny >= n {
                    continue;
                }
                let j = (nx * n + ny) as usize;
                let d = self.dist[j];
                if d == ABSENT {
                    continue;
                }
                if val < d {
                    self.dist[j] = val;
                    self.prev[j] = i as u16;
                    self.queue[tail] = j as u16;
                    tail += 1;
                } else if val == d && rng.random() < 0.5 {
                    self.prev[j] = i as u16;
                }
            }
        }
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
        let (x, y) = (self.me_pos.row, self.me_pos.col);
        for &(cell, strength) in &self.bombs {
            let d = self.dist[cell as usize];
            if d == ABSENT || d > strength as u16 {
                continue;
            }
            let p = self.position(cell as usize);
            if cell == self.me {
                for direction in [Action::Right, Action::Left, Action::Up, Action::Down] {
                    bump(&mut ret, direction, strength);
                }
            } else if x == p.row {
                let direction = if y < p.col {
                    Action::Right
                } else {
                    Action::Left
                };
                bump(&mut ret, direction, strength);
            } else if y == p.col {
                let direction = if x < p.row { Action::Down } else { Action::Up };
                bump(&mut ret, direction, strength);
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
    fn find_safe_directions(
        &mut self,
        board: &[u8],
        unsafe_directions: &UnsafeDirections,
    ) -> Directions {
        let mut safe = Directions::new();
        if unsafe_directions.len() == 4 {
            // As if a bomb were laid on the agent's cell.
            for &(direction, range) in unsafe_directions {
                let Some(next) = self.me_pos.step(direction, self.size) else {
                    continue;
                };
                let i = self.index(next);
                if i == self.me as usize || !self.passable_at(board, i) {
                    continue;
                }
                if !self.is_stuck(board, next, range) {
                    safe.push(direction);
                    return safe;
                }
            }
            safe.push(Action::Stop);
            return safe;
        }

        let mut disallowed = ArrayVec::<Action, 4>::new();
        for direction in NEIGHBOURS {
            let Some(p) = self.me_pos.step(direction, self.size) else {
                disallowed.push(direction);
                continue;
            };
            if unsafe_directions.iter().any(|(d, _)| *d == direction) {
                continue;
            }
            let i = self.index(p);
            if self.passable_at(board, i) || board[i] == Item::Fog as u8 {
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
    fn is_stuck(&mut self, board: &[u8], next: Position, range: u8) -> bool {
        let n = self.size as usize;
        self.seen[..n * n].fill(false);
        let start = self.index(next);
        self.seen[start] = true;
        self.queue[0] = start as u16;
        let mut len = 1;
        while len > 0 {
            len -= 1;
            let i = self.queue[len] as usize;
            let p = self.position(i);
            if p.row != next.row && p.col != next.col {
                return false;
            }
            if p.manhattan(next) > range as u32 {
                return false;
            }
            for direction in NEIGHBOURS {
                let Some(q) = p.step(direction, self.size) else {
                    continue;
                };
                let j = self.index(q);
                if self.seen[j] || j == self.me as usize || !self.passable_at(board, j) {
                    continue;
                }
                self.seen[j] = true;
                self.queue[len] = j as u16;
                len += 1;
            }
        }
        true
    }

    /// The reference's `_is_adjacent_enemy`: an enemy one search step away.
    fn is_adjacent_enemy(&self, enemies: &[Item]) -> bool {
        enemies
            .iter()
            .any(|&e| self.items(e).iter().any(|&c| self.dist[c as usize] == 1))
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
        self.items(Item::Passage).iter().any(|&c| {
            let d = self.dist[c as usize];
            if d == INF {
                return false;
            }
            let p = self.position(c as usize);
            d > blast_strength as u16 || (p.row != self.me_pos.row && p.col != self.me_pos.col)
        })
    }

    /// The reference's `_nearest_position` followed by `_get_direction_towards_position`:
    /// the first step towards the nearest cell holding one of `objs` within `radius`
    /// search steps.
    ///
    /// Ties go to the last candidate, with `objs` in the given order and each one's cells
    /// row-major (the reference compares with `<=`). The reference starts from the largest
    /// distance in the search (possibly infinite); every candidate is within it, so that
    /// start acts as no bound at all.
    fn nearest_direction(&self, objs: &[Item], radius: u16) -> Option<Action> {
        let mut nearest = None;
        let mut dist_to = ABSENT;
        for &obj in objs {
            for &c in self.items(obj) {
                let d = self.dist[c as usize];
                if d <= radius && d <= dist_to {
                    nearest = Some(c);
                    dist_to = d;
                }
            }
        }
        let mut next = nearest?;
        // A candidate within the radius was reached, so its predecessors lead back to the
        // agent's cell (which no candidate is: the agent's own item is never searched for).
        while self.prev[next as usize] != self.me {
            next = self.prev[next as usize];
            if next == NO_CELL {
                return None;
            }
        }
        Action::between(self.me_pos, self.position(next as usize))
    }

    /// The reference's `_filter_unsafe_directions` for one next cell: whether it lies on a
    /// bomb's row or column within its blast strength (walls do not shield).
    fn in_bomb_line(&self, next: Option<Position>) -> bool {
        let Some(p) = next else {
            return false;
        };
        self.bombs.iter().any(|&(cell, strength)| {
            let b = self.position(cell as usize);
            (p.row == b.row && p.col.abs_diff(b.col) <= strength)
                || (p.col == b.col && p.row.abs_diff(b.row) <= strength)
        })
    }
}
