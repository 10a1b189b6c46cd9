//! Which actions are definitely suicidal, judged from an agent's own observation: the
//! action filter of SmartSimple.
//!
//! An action is *definitely suicidal* when, after taking it, no sequence of this agent's
//! own moves over the following steps keeps it alive until every bomb now in view has
//! exploded and its flames are gone — with the other agents standing still and the bombs
//! as they are (moving ones moving).
//!
//! How it is decided: the observation is turned into a state (fog read as open passage,
//! since "definitely" must not assume dangers it cannot see); the action is played by the
//! forward model itself (so laying, kicking and collisions are exact for that step); then
//! the rest of the bombs' and flames' future is played with the agent taken off the board
//! and everyone else still, which gives, for every later step, the burning cells and the
//! cells blocked by walls, bombs and agents. A breadth-first search over (cell, step) then
//! looks for a way to stand on unburnt cells until nothing burns any more. Afterwards the
//! agent only moves or stops: laying another bomb never helps it survive, and walking into
//! a bomb counts as blocked (a kick could change the bombs' future, so an escape that needs
//! one is not counted; that is the one way this check is stricter than its definition).

use rules::action::{Action, ALL_ACTIONS};
use rules::config::{Rules, MAX_AGENTS, MAX_BOARD_SIZE, MAX_CELLS};
use rules::item::Item;
use rules::observation::Observation;
use rules::position::Position;
use rules::state::{Agent as Bomber, Bomb, Flame, State};

/// Steps looked ahead at most: a bomb's life (9) plus its flames (3), with room for chains
/// and for bombs sliding before they blow.
const HORIZON: usize = 32;

/// The observer's world as a state: the observation's board with fog opened, its bombs and
/// flames, the observer and every visible agent.
pub fn state_of(obs: &Observation) -> State {
    let rules = Rules {
        game_type: obs.game_type,
        max_steps: u32::MAX,
        partially_observable: false,
        view_size: 0,
        max_blast_strength: u8::MAX,
    };
    let mut s = State::blank(rules, obs.board.size());
    s.board = obs.board;
    for cell in s.board.cells_mut() {
        if *cell == Item::Fog as u8 {
            *cell = Item::Passage as u8;
        }
    }
    let seat = obs.seat();
    for a in s.agents.iter_mut() {
        a.alive = false;
    }
    for p in obs.board.positions() {
        if let Some(other) = obs.board.get(p).agent_seat() {
            if other < s.num_agents as usize {
                s.agents[other] = Bomber {
                    position: p,
                    alive: true,
                    ammo: 0,
                    blast_strength: 2,
                    can_kick: false,
                };
            }
        }
    }
    s.agents[seat] = Bomber {
        position: obs.position,
        alive: true,
        ammo: obs.ammo,
        blast_strength: obs.blast_strength,
        can_kick: obs.can_kick,
    };
    for b in &obs.bombs {
        // Whose bomb it is only matters for giving ammo back.
        s.bombs.push(Bomb {
            position: b.position,
            bomber: seat as u8,
            life: b.life,
            blast_strength: b.blast_strength,
            moving: b.moving,
        });
    }
    for f in &obs.flames {
        // The observation shows a flame's life plus one.
        s.flames.push(Flame {
            position: f.position,
            life: f.life.saturating_sub(1).min(2),
            owners: 0,
        });
    }
    s
}

/// For each of the six actions, whether it is definitely suicidal for the observer.
pub fn suicidal_actions(obs: &Observation) -> [bool; 6] {
    let mut judge = Judge::new(obs);
    ALL_ACTIONS.map(|a| judge.is_suicidal(a))
}

/// How much a blocked action's logit is lowered: enough that softmax gives it no mass
/// (its exponential underflows to zero), yet finite, so log-probabilities and their
/// gradients stay finite in training.
pub const BLOCKED_LOGIT: f32 = -1e9;

/// The action filter of SmartSimple applied to a policy: lowers the logit (one per action,
/// in action order) of each definitely suicidal action by [`BLOCKED_LOGIT`], unless every
/// action is suicidal (then the policy chooses as it would). Returns the blocked actions as
/// bits (bit `a` for action `a`).
pub fn block_suicidal(obs: &Observation, logits: &mut [f32]) -> u8 {
    let blocked = suicidal_actions(obs);
    if blocked.iter().all(|&b| b) {
        return 0;
    }
    let mut bits = 0;
    for (a, (&b, l)) in blocked.iter().zip(logits.iter_mut()).enumerate() {
        if b {
            *l += BLOCKED_LOGIT;
            bits |= 1 << a;
        }
    }
    bits
}

/// Whether `action` is definitely suicidal for the observer of `obs`.
pub fn is_suicidal(obs: &Observation, action: Action) -> bool {
    Judge::new(obs).is_suicidal(action)
}

/// The first action of `preference` that is not definitely suicidal, or Stop when all are.
pub fn first_safe(obs: &Observation, preference: &[Action]) -> Action {
    let mut judge = Judge::new(obs);
    preference
        .iter()
        .copied()
        .find(|&a| !judge.is_suicidal(a))
        .unwrap_or(Action::Stop)
}

/// A set of cells by index (`row · size + column`).
#[derive(Clone, Copy, Default, PartialEq, Eq)]
struct Cells([u64; MAX_CELLS.div_ceil(64)]);

impl Cells {
    #[inline]
    const fn insert(&mut self, i: usize) {
        self.0[i / 64] |= 1 << (i % 64);
    }

    fn is_empty(&self) -> bool {
        self.0.iter().all(|&w| w == 0)
    }

    /// The cells of `self` not in `other`.
    #[inline]
    fn and_not(&self, other: &Cells) -> Cells {
        Cells(std::array::from_fn(|k| self.0[k] & !other.0[k]))
    }

    /// Every index raised by `n` (below 64); those past the last word fall off.
    #[inline]
    fn shifted_up(&self, n: usize) -> Cells {
        let w = &self.0;
        Cells(std::array::from_fn(|k| {
            let carry = if k == 0 { 0 } else { w[k - 1] >> (64 - n) };
            (w[k] << n) | carry
        }))
    }

    /// Every index lowered by `n` (below 64); those below 0 fall off.
    #[inline]
    fn shifted_down(&self, n: usize) -> Cells {
        let w = &self.0;
        Cells(std::array::from_fn(|k| {
            let carry = if k + 1 == w.len() {
                0
            } else {
                w[k + 1] << (64 - n)
            };
            (w[k] >> n) | carry
        }))
    }
}

impl std::ops::BitOr for Cells {
    type Output = Cells;

    #[inline]
    fn bitor(self, other: Cells) -> Cells {
        Cells(std::array::from_fn(|k| self.0[k] | other.0[k]))
    }
}

impl std::ops::BitAnd for Cells {
    type Output = Cells;

    #[inline]
    fn bitand(self, other: Cells) -> Cells {
        Cells(std::array::from_fn(|k| self.0[k] & other.0[k]))
    }
}

/// The cells of `cells` (a board's, by index) that burn (flames) and that block (walls,
/// wood, bombs, agents). Sixty-four cells at a time with no branch, so the compiler
/// compares them as vectors: this scan is most of what playing a future costs.
#[inline]
fn classify(cells: &[u8]) -> (Cells, Cells) {
    #[inline(always)]
    fn word(chunk: &[u8]) -> (u64, u64) {
        let (mut burn, mut block) = (0u64, 0u64);
        for (j, &id) in chunk.iter().enumerate() {
            let wall = id.wrapping_sub(Item::Rigid as u8) <= Item::Bomb as u8 - Item::Rigid as u8;
            let agent =
                id.wrapping_sub(Item::Agent0 as u8) <= Item::Agent3 as u8 - Item::Agent0 as u8;
            burn |= ((id == Item::Flames as u8) as u64) << j;
            block |= ((wall | agent) as u64) << j;
        }
        (burn, block)
    }
    let (mut burning, mut blocked) = (Cells::default(), Cells::default());
    let chunks = cells.chunks_exact(64);
    let tail = chunks.remainder();
    let full = chunks.len();
    for (w, chunk) in chunks.enumerate() {
        (burning.0[w], blocked.0[w]) = word(chunk);
    }
    if !tail.is_empty() {
        (burning.0[full], blocked.0[full]) = word(tail);
    }
    (burning, blocked)
}

/// The bombs' and flames' future without the observer: for every later step, the cells
/// burning and the cells blocked by walls, bombs and agents.
struct Future {
    horizon: usize,
    burning: [Cells; HORIZON],
    blocked: [Cells; HORIZON],
    /// The cells that burn at some step from `t` on (`HORIZON` + 1 steps: the last, after
    /// the future, burns nothing). An agent on a cell outside them can stand there to the
    /// end, so a search may stop as soon as it reaches one.
    burning_from: [Cells; HORIZON + 1],
}

impl Future {
    const NONE: Future = Future {
        horizon: 0,
        burning: [Cells([0; MAX_CELLS.div_ceil(64)]); HORIZON],
        blocked: [Cells([0; MAX_CELLS.div_ceil(64)]); HORIZON],
        burning_from: [Cells([0; MAX_CELLS.div_ceil(64)]); HORIZON + 1],
    };

    /// Plays `s` on (the observer already off the board, everyone standing still) until
    /// no bomb or flame is left, or [`HORIZON`] steps, into `self` (from step `horizon` on:
    /// each step's cells are written, none read before).
    fn play(&mut self, s: &mut State) {
        // The board and bomb places of the last step whose cells were found: while bombs
        // only tick down (most steps of a future), they stay the same and so do the cells.
        let mut board = s.board;
        let mut places: arrayvec::ArrayVec<Position, KEY_BOMBS> = arrayvec::ArrayVec::new();
        let mut kept = false;
        while self.horizon < HORIZON && (!s.bombs.is_empty() || !s.flames.is_empty()) {
            s.step(&[Action::Stop; MAX_AGENTS]);
            let t = self.horizon;
            let same = kept
                && s.board == board
                && s.bombs.len() == places.len()
                && s.bombs.iter().zip(&places).all(|(b, p)| b.position == *p);
            if same {
                self.burning[t] = self.burning[t - 1];
                self.blocked[t] = self.blocked[t - 1];
                self.horizon += 1;
                continue;
            }
            board = s.board;
            places.clear();
            // With more bombs than are kept, the next step is scanned whatever it holds.
            kept = s.bombs.len() <= KEY_BOMBS;
            if kept {
                places.extend(s.bombs.iter().map(|b| b.position));
            }
            let (burning, mut blocked) = classify(s.board.cells());
            // A bomb hidden under a standing agent blocks too.
            for b in &s.bombs {
                blocked.insert(s.board.index(b.position));
            }
            self.burning[t] = burning;
            self.blocked[t] = blocked;
            self.horizon += 1;
        }
        self.burning_from[self.horizon] = Cells::default();
        for t in (0..self.horizon).rev() {
            self.burning_from[t] = self.burning_from[t + 1] | self.burning[t];
        }
    }

    /// Whether no sequence of moves and stops from `start` stays on unburnt cells until
    /// the future ends. The cells it can be on are a set stepped a whole step at a time:
    /// it stays where nothing burns, or moves to a neighbour that neither burns nor blocks.
    fn traps(&self, start: usize, size: usize) -> bool {
        let edges = Edges::of(size);
        let mut reach = Cells::default();
        reach.insert(start);
        for t in 0..self.horizon {
            let moved = reach.and_not(&edges.last_col).shifted_up(1)
                | reach.and_not(&edges.first_col).shifted_down(1)
                | reach.shifted_up(size) & edges.board
                | reach.shifted_down(size);
            let next = (reach | moved.and_not(&self.blocked[t])).and_not(&self.burning[t]);
            if next.is_empty() {
                return true;
            }
            // Standing is always allowed: a cell that never burns again is safe to the end.
            if !next.and_not(&self.burning_from[t + 1]).is_empty() {
                return false;
            }
            reach = next;
        }
        false
    }
}

/// The cells of a board of one size, and those of its first and last columns.
struct Edges {
    board: Cells,
    first_col: Cells,
    last_col: Cells,
}

impl Edges {
    /// Those of a board of `size` (at most [`MAX_BOARD_SIZE`]).
    fn of(size: usize) -> &'static Edges {
        &EDGES[size]
    }

    const fn new(size: usize) -> Edges {
        let empty = Cells([0; MAX_CELLS.div_ceil(64)]);
        let mut e = Edges {
            board: empty,
            first_col: empty,
            last_col: empty,
        };
        let mut i = 0;
        while i < size * size {
            e.board.insert(i);
            if i % size == 0 {
                e.first_col.insert(i);
            }
            if i % size == size - 1 {
                e.last_col.insert(i);
            }
            i += 1;
        }
        e
    }
}

/// [`Edges`] of every board size, made once at compile time: making them in each
/// [`Future::traps`] was a fifth of the filter's time.
static EDGES: [Edges; MAX_BOARD_SIZE + 1] = {
    let mut all = [const { Edges::new(0) }; MAX_BOARD_SIZE + 1];
    let mut size = 1;
    while size <= MAX_BOARD_SIZE {
        all[size] = Edges::new(size);
        size += 1;
    }
    all
};

/// Bombs and flames a [`Key`] holds; a world with more is judged without sharing.
const KEY_BOMBS: usize = 24;
const KEY_FLAMES: usize = 96;

/// What a future follows from: the world after an action, the observer off the board.
/// Small, so that a judge stays cheap to build.
#[derive(PartialEq)]
struct Key {
    board: rules::board::Board,
    agents: [Bomber; MAX_AGENTS],
    bombs: arrayvec::ArrayVec<Bomb, KEY_BOMBS>,
    flames: arrayvec::ArrayVec<Flame, KEY_FLAMES>,
}

impl Key {
    /// The key of `s`, unless it holds too many bombs or flames to keep.
    fn of(s: &State) -> Option<Key> {
        Some(Key {
            board: s.board,
            agents: s.agents,
            bombs: arrayvec::ArrayVec::try_from(s.bombs.as_slice()).ok()?,
            flames: arrayvec::ArrayVec::try_from(s.flames.as_slice()).ok()?,
        })
    }
}

/// Judges the observer's actions in the world of one observation. Actions that leave the
/// same world behind once the observer is off the board (most moves, when no bomb is
/// kicked and nothing picked up) share one [`Future`], and each action is judged once.
pub struct Judge {
    world: State,
    seat: usize,
    verdicts: [Option<bool>; 6],
    keys: arrayvec::ArrayVec<Key, 6>,
    /// The futures played so far, made only when needed: most judges play one or two, so
    /// none is cleared that is not played.
    futures: arrayvec::ArrayVec<Future, 6>,
}

impl Judge {
    /// A judge of `obs`'s actions (its world built by [`state_of`]).
    #[inline]
    pub fn new(obs: &Observation) -> Judge {
        Judge::in_world(state_of(obs), obs.seat())
    }

    /// A judge of `seat`'s actions in `world`.
    #[inline]
    pub fn in_world(world: State, seat: usize) -> Judge {
        Judge {
            world,
            seat,
            verdicts: [None; 6],
            keys: arrayvec::ArrayVec::new(),
            futures: arrayvec::ArrayVec::new(),
        }
    }

    /// Whether `action` is definitely suicidal.
    pub fn is_suicidal(&mut self, action: Action) -> bool {
        let k = action.id() as usize;
        if let Some(v) = self.verdicts[k] {
            return v;
        }
        // With no bomb or flame about, only laying one can hurt.
        let calm = self.world.bombs.is_empty() && self.world.flames.is_empty();
        let v = !(calm && action != Action::Bomb) && self.judge(action);
        self.verdicts[k] = Some(v);
        v
    }

    fn judge(&mut self, action: Action) -> bool {
        let seat = self.seat;
        let mut s = self.world.clone();
        let mut actions = [Action::Stop; MAX_AGENTS];
        actions[seat] = action;
        s.step(&actions);
        if !s.agents[seat].alive {
            return true;
        }
        let start = s.agents[seat].position;
        s.board.set(
            start,
            if s.bomb_at(start) {
                Item::Bomb
            } else {
                Item::Passage
            },
        );
        // Off the board, the observer's own entry (where it went, what it carries) no
        // longer changes the future.
        s.agents[seat] = Bomber {
            alive: false,
            ..self.world.agents[seat]
        };
        let start = s.board.index(start);
        let key = Key::of(&s);
        if let Some(k) = key
            .as_ref()
            .and_then(|key| self.keys.iter().position(|known| known == key))
        {
            return self.futures[k].traps(start, s.board.size() as usize);
        }
        let size = s.board.size() as usize;
        let slot = match key {
            Some(key) => {
                self.keys.push(key);
                self.keys.len() - 1
            }
            // Not kept: played in the next free slot, which no key names (its verdict is
            // kept, so the slot may be taken later).
            None => self.keys.len(),
        };
        if slot == self.futures.len() {
            self.futures.push(Future::NONE);
        }
        let future = &mut self.futures[slot];
        future.horizon = 0;
        future.play(&mut s);
        future.traps(start, size)
    }
}

/// Plays `agent` in `seat` from `state` with everyone else standing still, until no bomb
/// or flame is left (or `max_steps` pass): whether it is alive then. The situation the
/// definition of "definitely suicidal" assumes, for testing agents against it.
pub fn survives_standing_opponents(
    state: &State,
    seat: usize,
    agent: &mut dyn super::Agent,
    max_steps: usize,
) -> bool {
    let mut s = state.clone();
    for _ in 0..max_steps {
        let mut actions = [Action::Stop; MAX_AGENTS];
        actions[seat] = agent.act(&s.observation(seat));
        s.step(&actions);
        if !s.agents[seat].alive {
            return false;
        }
        if s.bombs.is_empty() && s.flames.is_empty() {
            break;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use rules::config::Config;
    use rules::position::Position;

    fn p(r: u8, c: u8) -> Position {
        Position::new(r, c)
    }

    /// Agent 0 in a corridor closed at the left, on its bomb (3 steps left, reach 2).
    fn corridor_on_own_bomb() -> Observation {
        let mut s = State::from_picture(
            Config::ffa().rules,
            &[
                "# # # # # #",
                "# . 0 . . #",
                "# # # # . #",
                "# . . . . #",
                "# . . 1 . #",
                "# # # # # #",
            ],
        )
        .unwrap();
        s.add_bomb(p(1, 2), 0, 3, 3);
        s.observation(0)
    }

    #[test]
    fn walking_into_a_dead_end_beside_ones_own_bomb_is_suicidal() {
        let obs = corridor_on_own_bomb();
        assert!(
            is_suicidal(&obs, Action::Left),
            "the dead end at (1, 1) is in the blast"
        );
        assert!(
            !is_suicidal(&obs, Action::Right),
            "running right then down escapes"
        );
        assert!(is_suicidal(&obs, Action::Stop));
    }

    /// Agent 0 in a two-cell pocket walled in on every side.
    fn closed_pocket() -> State {
        State::from_picture(
            Config::ffa().rules,
            &[
                "# # # # #",
                "# 0 . # #",
                "# # # # #",
                "# . . 1 #",
                "# # # # #",
            ],
        )
        .unwrap()
    }

    #[test]
    fn a_bomb_in_a_closed_pocket_is_suicidal_and_in_the_open_is_not() {
        let rules = Config::ffa().rules;
        let closed = closed_pocket();
        assert!(is_suicidal(&closed.observation(0), Action::Bomb));
        let open = State::from_picture(
            rules,
            &[
                ". . . . .",
                ". 0 . . .",
                ". . . . .",
                ". . . 1 .",
                ". . . . .",
            ],
        )
        .unwrap();
        assert!(!is_suicidal(&open.observation(0), Action::Bomb));
        assert!(!is_suicidal(&open.observation(0), Action::Stop));
    }

    #[test]
    fn the_filter_blocks_suicidal_logits_unless_every_action_is_suicidal() {
        let obs = corridor_on_own_bomb();
        let mut logits = [0.5; 6];
        let bits = block_suicidal(&obs, &mut logits);
        let stop = Action::Stop.id() as usize;
        let right = Action::Right.id() as usize;
        assert_ne!(bits & (1 << stop), 0, "standing on the bomb is blocked");
        assert_eq!(bits & (1 << right), 0, "the escape is open");
        for (a, &l) in logits.iter().enumerate() {
            let blocked = bits & (1 << a) != 0;
            assert_eq!(blocked, l < -1e8, "action {a}");
            assert_eq!(
                blocked,
                is_suicidal(&obs, Action::from_id(a as u8).unwrap())
            );
        }
        // Closed in with its own bomb: every action dies, so none is blocked.
        let mut closed = closed_pocket();
        closed.add_bomb(p(1, 1), 0, 2, 2);
        let mut logits = [0.5; 6];
        assert_eq!(block_suicidal(&closed.observation(0), &mut logits), 0);
        assert_eq!(logits, [0.5; 6]);
    }

    #[test]
    fn stepping_into_flames_is_suicidal() {
        let mut s = State::from_picture(
            Config::ffa().rules,
            &[
                ". . . . .",
                ". 0 . . .",
                ". . . . .",
                ". . . 1 .",
                ". . . . .",
            ],
        )
        .unwrap();
        s.add_flame(p(1, 2), 2);
        let obs = s.observation(0);
        assert!(is_suicidal(&obs, Action::Right));
        assert!(!is_suicidal(&obs, Action::Left));
        assert_eq!(
            first_safe(&obs, &[Action::Right, Action::Down]),
            Action::Down
        );
    }

    /// The filter as first written: every action plays its own future over cell arrays.
    /// The shared-future judge must agree with it everywhere.
    fn reference_is_suicidal(world: &State, seat: usize, action: Action) -> bool {
        let mut s = world.clone();
        let mut actions = [Action::Stop; MAX_AGENTS];
        actions[seat] = action;
        s.step(&actions);
        if !s.agents[seat].alive {
            return true;
        }
        let start = s.agents[seat].position;

        // The future without the agent: what burns and what blocks at each step.
        s.agents[seat].alive = false;
        s.board.set(
            start,
            if s.bomb_at(start) {
                Item::Bomb
            } else {
                Item::Passage
            },
        );
        let size = s.board.size();
        let mut burning = [[false; MAX_CELLS]; HORIZON];
        let mut blocked = [[false; MAX_CELLS]; HORIZON];
        let mut horizon = 0;
        while horizon < HORIZON && (!s.bombs.is_empty() || !s.flames.is_empty()) {
            s.step(&[Action::Stop; MAX_AGENTS]);
            for (i, &id) in s.board.cells().iter().enumerate() {
                burning[horizon][i] = id == Item::Flames as u8;
                blocked[horizon][i] = id == Item::Rigid as u8
                    || id == Item::Wood as u8
                    || id == Item::Bomb as u8
                    || Item::from_id(id).and_then(Item::agent_seat).is_some();
            }
            // A bomb hidden under a standing agent blocks too.
            for b in &s.bombs {
                blocked[horizon][s.board.index(b.position)] = true;
            }
            horizon += 1;
        }
        if horizon == 0 {
            return false;
        }

        // Cells the agent can be on after each step.
        let mut reach = [false; MAX_CELLS];
        reach[s.board.index(start)] = true;
        for t in 0..horizon {
            let mut next = [false; MAX_CELLS];
            let mut any = false;
            let cells = size as usize * size as usize;
            for (i, _) in reach[..cells].iter().enumerate().filter(|(_, &r)| r) {
                let p = s.board.position(i);
                for a in [
                    Action::Stop,
                    Action::Up,
                    Action::Down,
                    Action::Left,
                    Action::Right,
                ] {
                    let Some(q) = p.step(a, size) else { continue };
                    let j = s.board.index(q);
                    let stays = q == p;
                    if (!stays && blocked[t][j]) || burning[t][j] {
                        continue;
                    }
                    next[j] = true;
                    any = true;
                }
            }
            if !any {
                return true;
            }
            reach = next;
        }
        false
    }

    #[test]
    fn the_judge_agrees_with_the_filter_as_first_written_on_random_games() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::SmallRng::seed_from_u64(8);
        let (mut judged, mut suicidal) = (0, 0);
        for config in [Config::team(), Config::ffa()] {
            let game = rules::Game::new(config).unwrap();
            for g in 0..40 {
                let mut state = game.new_initial_state(g);
                for _ in 0..400 {
                    for seat in 0..4 {
                        if !state.agents[seat].alive {
                            continue;
                        }
                        let obs = state.observation(seat);
                        let world = state_of(&obs);
                        let got = suicidal_actions(&obs);
                        for a in ALL_ACTIONS {
                            let want = reference_is_suicidal(&world, seat, a);
                            assert_eq!(got[a.id() as usize], want, "game {g} seat {seat} {a:?}");
                            judged += 1;
                            suicidal += want as usize;
                        }
                    }
                    // Bomb-heavy random play, so that kicks, chains and traps occur.
                    let mut actions = [Action::Stop; MAX_AGENTS];
                    for a in actions.iter_mut() {
                        *a = ALL_ACTIONS[rng.random_range(0..6)];
                    }
                    if state.step(&actions).done {
                        break;
                    }
                }
            }
        }
        assert!(
            judged > 20_000 && suicidal > 1_000,
            "{judged} judged, {suicidal} suicidal"
        );
    }

    #[test]
    fn worlds_with_more_bombs_than_a_key_holds_are_judged_alike() {
        let game = rules::Game::new(Config::ffa()).unwrap();
        let mut state = game.new_initial_state(3);
        let passages: Vec<Position> = state
            .board
            .positions()
            .filter(|&q| state.board.get(q) == Item::Passage)
            .collect();
        for (k, &q) in passages.iter().take(KEY_BOMBS + 6).enumerate() {
            state.add_bomb(q, k % 4, 2 + (k % 8) as i16, 1 + (k % 3) as u8);
        }
        assert!(state.bombs.len() > KEY_BOMBS);
        for seat in 0..4 {
            let obs = state.observation(seat);
            let world = state_of(&obs);
            let got = suicidal_actions(&obs);
            for a in ALL_ACTIONS {
                assert_eq!(got[a.id() as usize], reference_is_suicidal(&world, seat, a));
            }
        }
    }
}
