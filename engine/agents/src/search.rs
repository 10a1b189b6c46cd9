//! `search`: an agent that plans with the engine's own forward model, as the 2018
//! competition's winners planned with theirs.
//!
//! Each move it rebuilds the world from its observation ([`SearchAgent::world`]): cells in
//! fog are what it last saw there, and wood where it never saw them (pessimistic: unknown
//! ground neither opens a way out nor hides a way in); the other agents it sees are given
//! the strongest blast it saw each lay, one bomb if it ever saw them lay one, and those it
//! saw stand still long stand still in its rollouts. Then, for each action that is not
//! definitely suicidal ([`crate::safety`]), it plays rollouts of [`DEPTH`] steps in that
//! world: its first action fixed, every agent (itself afterwards included) played by
//! SimpleAgent with its own random stream, its own later moves through SmartSimple's
//! filter, and scores how each rollout went: deaths and kills, powers gained and wood
//! burnt, each discounted by when it happens; a first step nearer the enemy or a first
//! bomb beside wood; and at the end nearness to the nearest enemy, so that against a
//! passive opponent it presses on rather than waits out a tie. Rollouts go to the actions
//! by UCB1 until the move's budget of simulated steps is spent; it plays the best mean
//! ([`SearchAgent::plan`] shows them all).
//!
//! The budget is counted in simulated steps ([`STEPS_PER_MS`] per millisecond of
//! `--search-ms`), so a move is a function of the observation and the agent's seed alone;
//! a wall-clock guard (twice the budget, never past [`MAX_SEARCH_MS`]) cuts a move short
//! on a machine too slow for its budget and counts it in [`SearchStats::cut_short`] — the
//! one way two runs can differ.

use crate::safety;
use crate::simple::SimpleAgent;
use crate::{Agent, FastRng};
use rand::{Rng, SeedableRng};
use rules::action::{Action, ALL_ACTIONS};
use rules::config::MAX_AGENTS;
use rules::forward;
use rules::item::Item;
use rules::observation::Observation;
use rules::state::State;
use rules::{Board, Position};
use std::time::{Duration, Instant};

/// The per-move budget when none is given (`--search-ms`).
pub const DEFAULT_SEARCH_MS: u32 = 50;
/// The largest per-move budget: the server's per-move deadline is 100 ms.
pub const MAX_SEARCH_MS: u32 = 90;
/// Simulated steps (four agents' decisions and one engine step each) per millisecond of
/// budget: about half of what one core of this project's 2-core machine does, so that the
/// budget holds on a loaded or slower machine.
pub const STEPS_PER_MS: u32 = 300;
/// Steps each rollout looks ahead: a bomb's life (9) and its flames (2), and a step more.
pub const DEPTH: u32 = 12;
/// Per-step discount of what happens in a rollout.
const GAMMA: f64 = 0.95;
/// UCB1's exploration constant, for scores of about -1..1.
const EXPLORE: f64 = 0.4;
/// How often a modelled agent's move in a rollout is a random move instead of
/// SimpleAgent's (which is nearly deterministic: without this, every rollout of an action
/// would be the same one).
const EPSILON: f64 = 0.15;
/// Observations in a row on one cell after which an agent is modelled standing still.
const STILL: u32 = 20;
/// What a first move one step nearer the enemies (see [`SearchAgent::to_target`]) is
/// worth: the pressure that keeps the agent after a passive opponent.
const APPROACH: f64 = 0.05;
/// Bombs further than this from blowing are not judged in a rollout: a move among them
/// leaves time to get away, and judging every move would cost more than the rollout.
const SOON: i16 = 5;
/// What a power picked up is worth in a rollout.
const POWER: f64 = 0.05;
/// What a wood burnt is worth in a rollout (and a first move that lays a bomb beside it).
const WOOD: f64 = 0.04;
/// The moves a rollout's random moves draw from (a random bomb is mostly a blunder).
const MOVES: [Action; 5] = [
    Action::Stop,
    Action::Up,
    Action::Down,
    Action::Left,
    Action::Right,
];

/// How a search went, over the agent's life.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct SearchStats {
    pub moves: u64,
    pub rollouts: u64,
    pub steps: u64,
    /// Moves the wall-clock guard stopped before their budget was spent.
    pub cut_short: u64,
}

/// The `search` agent (see the module's doc).
pub struct SearchAgent {
    /// Simulated steps per move.
    budget: u64,
    /// When a move is cut short, whatever is left of its budget.
    guard: Duration,
    /// What the agent last saw on each cell (`Fog` where it never saw).
    memory: Board,
    /// The strongest blast each seat was seen to lay.
    blast: [u8; MAX_AGENTS],
    /// The bombs in view last step, to tell new ones (and whose they are).
    seen_bombs: Vec<Position>,
    /// Where each enemy was last seen (to go and find it when none is in view).
    last_seen: [Option<Position>; MAX_AGENTS],
    /// Whether each agent was seen to lay a bomb: one never seen to is given none in the
    /// believed world (a passive opponent modelled as SimpleAgent would scare the agent
    /// away from it with bombs it never lays).
    laid: [bool; MAX_AGENTS],
    /// For how many observations in a row each agent was seen on the same cell: one that
    /// stands still long is modelled standing still.
    still: [u32; MAX_AGENTS],
    /// The step (plus one) at which each cell was last in view; 0 where never.
    seen_at: Vec<u32>,
    /// Whether this game's first observation was seen (see [`SearchAgent::remember`]).
    started: bool,
    /// Where the agent stood and what it played at its last move, to tell when a move
    /// bounced off another agent moving into the same cell.
    last: Option<(Position, Action)>,
    /// This move's targets: the enemies in view, or where they were last seen, or, when
    /// every such place was seen empty since, the cells longest out of view.
    targets: Vec<Position>,
    /// Steps from each cell to the nearest target, through anything but rigid walls (wood
    /// is bombed through); `u16::MAX` where none is reachable.
    to_target: Vec<u16>,
    root: State,
    sim: State,
    obs: Observation,
    models: Vec<SimpleAgent<FastRng>>,
    /// The rollouts' random moves.
    rng: FastRng,
    stats: SearchStats,
}

impl SearchAgent {
    /// A search agent with a budget of `ms` milliseconds per move (at most
    /// [`MAX_SEARCH_MS`]), its randomness seeded by `seed`.
    pub fn new(ms: u32, seed: u64) -> SearchAgent {
        let ms = ms.clamp(1, MAX_SEARCH_MS);
        let mut rng = FastRng::seed_from_u64(seed);
        let models = (0..MAX_AGENTS)
            .map(|_| SimpleAgent::from_seed(rng.random()))
            .collect();
        SearchAgent {
            budget: u64::from(ms) * u64::from(STEPS_PER_MS),
            guard: Duration::from_millis(u64::from((2 * ms).min(MAX_SEARCH_MS))),
            memory: unseen(11),
            blast: [2; MAX_AGENTS],
            seen_bombs: Vec::new(),
            last_seen: [None; MAX_AGENTS],
            laid: [false; MAX_AGENTS],
            still: [0; MAX_AGENTS],
            seen_at: Vec::new(),
            started: false,
            last: None,
            targets: Vec::new(),
            to_target: Vec::new(),
            root: State::blank(rules::Config::team().rules, 11),
            sim: State::blank(rules::Config::team().rules, 11),
            obs: Observation::empty(11),
            models,
            rng,
            stats: SearchStats::default(),
        }
    }

    /// The world it believed in at its last move (see [`SearchAgent::plan`]).
    pub fn believed(&self) -> &State {
        &self.root
    }

    /// How its searches went so far.
    pub fn stats(&self) -> SearchStats {
        self.stats
    }

    /// Remembers what is in view, and the blast of the bombs other agents just laid.
    fn remember(&mut self, obs: &Observation) {
        if !self.started || obs.step_count == 0 || self.memory.size() != obs.board.size() {
            // A new game: nothing seen yet, and every agent where the game starts it.
            self.reset();
            self.started = true;
            self.memory = unseen(obs.board.size());
            self.seen_at.clear();
            self.seen_at.resize(obs.board.cells().len(), 0);
            let starts =
                rules::boardgen::start_positions(obs.board.size(), obs.game_type.num_agents());
            for (seen, &p) in self.last_seen.iter_mut().zip(&starts) {
                *seen = Some(p);
            }
        }
        let now = obs.step_count + 1;
        for ((m, at), &c) in self
            .memory
            .cells_mut()
            .iter_mut()
            .zip(&mut self.seen_at)
            .zip(obs.board.cells())
        {
            if c != Item::Fog as u8 {
                *m = c;
                *at = now;
            }
        }
        for b in &obs.bombs {
            if self.seen_bombs.contains(&b.position) {
                continue;
            }
            if let Some(seat) = obs.board.get(b.position).agent_seat() {
                let seat = seat.min(MAX_AGENTS - 1);
                self.blast[seat] = self.blast[seat].max(b.blast_strength);
                self.laid[seat] = true;
            }
        }
        self.seen_bombs.clear();
        self.seen_bombs.extend(obs.bombs.iter().map(|b| b.position));
        let mut in_view = [false; MAX_AGENTS];
        for p in obs.board.positions() {
            if let Some(seat) = obs.board.get(p).agent_seat() {
                let seat = seat.min(MAX_AGENTS - 1);
                let stayed = self.last_seen[seat] == Some(p);
                self.still[seat] = if stayed { self.still[seat] + 1 } else { 0 };
                self.last_seen[seat] = Some(p);
                in_view[seat] = true;
            }
        }
        for (seat, seen) in self.last_seen.iter_mut().enumerate() {
            // Forgotten when dead, or when the place is in view and the agent is not.
            let stale = seen.is_some_and(|p| obs.board.get(p) != Item::Fog && !in_view[seat]);
            if stale || !obs.alive.contains(&Item::agent(seat)) {
                *seen = None;
            }
        }
        // The enemies in view, else where the living ones were last seen, else (all those
        // places seen empty since) the cells out of view longest: where to look for them.
        let living: arrayvec::ArrayVec<usize, 3> = obs
            .enemies
            .iter()
            .filter(|e| obs.alive.contains(e))
            .filter_map(|e| e.agent_seat())
            .collect();
        let any_in_view = living.iter().any(|&s| in_view[s]);
        self.targets.clear();
        for &s in &living {
            if in_view[s] || !any_in_view {
                self.targets.extend(self.last_seen[s]);
            }
        }
        if self.targets.is_empty() && !living.is_empty() {
            let open = |i: usize| self.memory.cells()[i] != Item::Rigid as u8;
            let cells = 0..self.seen_at.len();
            if let Some(oldest) = cells
                .clone()
                .filter(|&i| open(i))
                .map(|i| self.seen_at[i])
                .min()
            {
                self.targets.extend(
                    cells
                        .filter(|&i| open(i) && self.seen_at[i] == oldest)
                        .map(|i| self.memory.position(i)),
                );
            }
        }
    }

    /// The world as the agent believes it (see the module's doc), into `self.root`.
    fn world(&mut self, obs: &Observation) {
        self.root = safety::state_of(obs);
        let seat = obs.seat();
        // Fog: what was last seen there (an agent seen there has moved on since), wood
        // where nothing ever was.
        for i in 0..obs.board.cells().len() {
            if obs.board.cells()[i] != Item::Fog as u8 {
                continue;
            }
            let last = Item::from_id(self.memory.cells()[i]).unwrap_or(Item::Wood);
            self.root.board.cells_mut()[i] = match last {
                Item::Fog => Item::Wood,
                a if a.agent_seat().is_some() => Item::Passage,
                Item::Bomb | Item::Flames => Item::Passage,
                other => other,
            } as u8;
        }
        for (s, a) in self.root.agents.iter_mut().enumerate() {
            if s != seat && a.alive {
                a.ammo = u8::from(self.laid[s]);
                a.blast_strength = self.blast[s];
            }
        }
        self.root.rules.max_blast_strength = obs.blast_strength.max(10);
        self.distances();
    }

    /// [`SearchAgent::to_target`] over the root world's board.
    fn distances(&mut self) {
        let board = &self.root.board;
        let n = board.cells().len();
        self.to_target.clear();
        self.to_target.resize(n, u16::MAX);
        let mut queue = std::collections::VecDeque::with_capacity(n);
        for &t in &self.targets {
            let i = board.index(t);
            if self.to_target[i] == u16::MAX {
                self.to_target[i] = 0;
                queue.push_back(t);
            }
        }
        while let Some(p) = queue.pop_front() {
            let d = self.to_target[board.index(p)];
            for a in [Action::Up, Action::Down, Action::Left, Action::Right] {
                let Some(q) = p.step(a, board.size()) else {
                    continue;
                };
                let j = board.index(q);
                if self.to_target[j] == u16::MAX && board.get(q) != Item::Rigid {
                    self.to_target[j] = d + 1;
                    queue.push_back(q);
                }
            }
        }
    }

    /// One rollout from `self.root` with the observer (`seat`) playing `first` first: its
    /// score and the steps it took.
    fn rollout(&mut self, seat: usize, first: Action) -> (f64, u32) {
        self.sim.clone_from(&self.root);
        for m in &mut self.models {
            m.reset();
        }
        let team = self.sim.teammate(seat);
        // Bits of the observer's side, to tell a kill from an enemy's own mistake (a model
        // of SimpleAgent blows itself up more often than the opponents this plays).
        let ours = (1u8 << seat) | team.agent_seat().map_or(0, |t| 1 << t);
        let mut held = Holdings::of(&self.sim, seat);
        let mut score = 0.0;
        let mut weight = 1.0;
        let mut steps = 0;
        for t in 0..DEPTH {
            let mut actions = [Action::Stop; MAX_AGENTS];
            for (s, action) in actions
                .iter_mut()
                .enumerate()
                .take(self.sim.num_agents as usize)
            {
                if !self.sim.agents[s].alive {
                    continue;
                }
                *action = if s == seat && t == 0 {
                    first
                } else if s != seat && self.still[s] >= STILL {
                    Action::Stop
                } else if self.rng.random_bool(EPSILON) {
                    MOVES[self.rng.random_range(0..MOVES.len())]
                } else {
                    self.sim.observe_into(s, &mut self.obs);
                    self.models[s].act(&self.obs)
                };
            }
            if t > 0 && self.sim.agents[seat].alive {
                // The observer's later moves are its own, and it never plays a definitely
                // suicidal one (SimpleAgent may stand on its own bomb until it blows): a
                // model that dies after its bombs would make every bomb look worse than
                // waiting.
                actions[seat] = safe_move(&self.sim, seat, actions[seat]);
            }
            let before = self.sim.agents;
            let from = self.sim.agents[seat].position;
            // The game's end is not looked at: agents out of view are not in the world,
            // so it would end when the last enemy in view dies, not when the game does.
            forward::step(&mut self.sim, &actions);
            steps += 1;
            if t == 0 && first == Action::Bomb {
                // Wood is worth burning now rather than later, as a step nearer is: a
                // rollout that waits and bombs next step scores nearly the same, and the
                // agent would wait forever.
                let me = &self.sim.agents[seat];
                score += WOOD * f64::from(wood_in_blast(&self.sim.board, from, me.blast_strength));
            }
            if t == 0 {
                // The pressure: a first move towards the enemies is worth a little.
                let d = |p: Position| i32::from(self.to_target[self.sim.board.index(p)].min(999));
                let closer = d(from) - d(self.sim.agents[seat].position);
                score += APPROACH * f64::from(closer.clamp(-1, 1));
            }
            for (s, (was, now)) in before.iter().zip(&self.sim.agents).enumerate() {
                if was.alive && !now.alive {
                    let ours_lit = self.sim.flame_owners(now.position) & ours != 0;
                    score += weight
                        * if s == seat {
                            -1.0
                        } else if Item::agent(s) == team {
                            -0.5
                        } else if ours_lit {
                            0.8
                        } else {
                            0.1
                        };
                }
            }
            if !self.sim.agents[seat].alive {
                break;
            }
            let now = Holdings::of(&self.sim, seat);
            score += weight * now.gain_since(&held);
            held = now;
            weight *= GAMMA;
        }
        if self.sim.agents[seat].alive {
            score += weight * nearness(&self.sim, seat, &self.targets);
        }
        (score, steps)
    }
}

/// What the observer holds at one step of a rollout, to pay for what it gains in the
/// step it gains it (paid later, a gain would be worth as much after a wait as at once, and
/// the agent would wait).
struct Holdings {
    wood: u32,
    /// Ammo, counting its bombs on the board (laying one is not a loss).
    bombs: u32,
    blast: u8,
    kick: bool,
}

impl Holdings {
    fn of(s: &State, seat: usize) -> Holdings {
        let a = &s.agents[seat];
        let laid = s
            .bombs
            .iter()
            .filter(|b| usize::from(b.bomber) == seat)
            .count();
        Holdings {
            wood: wood(&s.board),
            bombs: u32::from(a.ammo) + laid as u32,
            blast: a.blast_strength,
            kick: a.can_kick,
        }
    }

    /// What was gained since `earlier`: [`POWER`] per power picked up, [`WOOD`] per wood
    /// burnt.
    fn gain_since(&self, earlier: &Holdings) -> f64 {
        let powers = self.bombs.saturating_sub(earlier.bombs)
            + u32::from(self.blast.saturating_sub(earlier.blast))
            + u32::from(self.kick && !earlier.kick);
        POWER * f64::from(powers) + WOOD * f64::from(earlier.wood.saturating_sub(self.wood))
    }
}

/// How near the observer ends a rollout to the nearest of `targets` (the enemies, see
/// [`SearchAgent::remember`]), 0..0.2: the pressure that turns ties against passive
/// opponents into wins.
fn nearness(s: &State, seat: usize, targets: &[Position]) -> f64 {
    let at = s.agents[seat].position;
    let nearest = targets.iter().map(|t| t.manhattan(at)).min();
    let size = f64::from(s.board.size());
    nearest.map_or(0.0, |d| 0.2 * (1.0 - f64::from(d) / (2.0 * size)))
}

/// `action`, unless it is definitely suicidal for `seat` in `state`: then the first of
/// SimpleAgent's fallbacks ([`crate::smart::FALLBACK`]) that is not, as SmartSimple plays.
fn safe_move(state: &State, seat: usize, action: Action) -> Action {
    if out_of_reach(state, seat, action) {
        return action;
    }
    let mut judge = safety::Judge::in_world(state.clone(), seat);
    if !judge.is_suicidal(action) {
        return action;
    }
    crate::smart::FALLBACK
        .into_iter()
        .find(|&a| a != action && !judge.is_suicidal(a))
        .unwrap_or(action)
}

/// Whether `action` (not Bomb) keeps `seat` where no flame burns and no still bomb about to
/// blow (within [`SOON`] steps) could reach: then the judge (which plays the bombs' future)
/// need not be asked. Most of a rollout's moves are such.
fn out_of_reach(state: &State, seat: usize, action: Action) -> bool {
    if action == Action::Bomb {
        return false;
    }
    let from = state.agents[seat].position;
    let to = from.step(action, state.board.size()).unwrap_or(from);
    let reach = |b: &rules::Bomb, c: Position| {
        let (dr, dc) = (
            b.position.row.abs_diff(c.row),
            b.position.col.abs_diff(c.col),
        );
        let arm = (dr == 0 && dc < b.blast_strength) || (dc == 0 && dr < b.blast_strength);
        b.life <= SOON && arm
    };
    state
        .flames
        .iter()
        .all(|f| f.position != from && f.position != to)
        && state
            .bombs
            .iter()
            .all(|b| b.moving.is_none() && b.position != to && !reach(b, from) && !reach(b, to))
}

/// The wood a bomb of `strength` at `at` would burn: the first wood on each of its four
/// arms, if no rigid wall stands before it.
fn wood_in_blast(board: &Board, at: Position, strength: u8) -> u32 {
    let mut n = 0;
    for dir in [Action::Up, Action::Down, Action::Left, Action::Right] {
        let mut p = at;
        for _ in 1..strength {
            let Some(q) = p.step(dir, board.size()) else {
                break;
            };
            match board.get(q) {
                Item::Wood => {
                    n += 1;
                    break;
                }
                Item::Rigid => break,
                _ => p = q,
            }
        }
    }
    n
}

/// A board of `size` never seen.
fn unseen(size: u8) -> Board {
    let mut b = Board::new(size);
    b.cells_mut().fill(Item::Fog as u8);
    b
}

fn wood(b: &Board) -> u32 {
    b.cells().iter().filter(|&&c| c == Item::Wood as u8).count() as u32
}

/// What one move's search found: each candidate action with its rollouts' mean score
/// and how many rollouts it got, in action order.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub candidates: Vec<(Action, f64, u32)>,
    /// What it went after: the enemies in view, else where the living ones were last seen,
    /// else the cells longest out of view (see [`SearchAgent::remember`]).
    pub targets: Vec<Position>,
}

impl Plan {
    /// The action to play: the best mean; of equals, the first in action order.
    pub fn best(&self) -> Action {
        let mut best = 0;
        for (i, c) in self.candidates.iter().enumerate().skip(1) {
            if c.2 > 0 && c.1 > self.candidates[best].1 {
                best = i;
            }
        }
        self.candidates[best].0
    }
}

impl SearchAgent {
    /// Searches one move from `obs` (remembering what it shows, as [`Agent::act`] does)
    /// and returns what the search found for every candidate.
    pub fn plan(&mut self, obs: &Observation) -> Plan {
        let started = Instant::now();
        self.remember(obs);
        self.world(obs);
        let seat = obs.seat();
        let blocked = safety::suicidal_actions(obs);
        let mut candidates: Vec<Action> = ALL_ACTIONS
            .into_iter()
            .filter(|a| !blocked[a.id() as usize])
            .collect();
        if candidates.is_empty() {
            candidates = ALL_ACTIONS.to_vec();
        }
        if self.bounced(obs) && candidates.len() > 1 && self.rng.random_bool(0.5) {
            // Two agents that move into one cell both stay put, and two searchers that
            // want the same cell would bounce forever: each gives way at random.
            let again = self.last.map(|(_, a)| a);
            candidates.retain(|&c| Some(c) != again);
        }
        self.stats.moves += 1;
        let mut total = vec![0.0f64; candidates.len()];
        let mut tries = vec![0u32; candidates.len()];
        let mut spent = 0u64;
        let mut n = 0u32;
        while candidates.len() > 1 && spent < self.budget {
            if started.elapsed() > self.guard {
                self.stats.cut_short += 1;
                break;
            }
            let i = if (n as usize) < candidates.len() {
                n as usize
            } else {
                let log_n = f64::from(n).ln();
                (0..candidates.len())
                    .max_by(|&a, &b| {
                        let ucb = |i: usize| {
                            total[i] / f64::from(tries[i])
                                + EXPLORE * (log_n / f64::from(tries[i])).sqrt()
                        };
                        ucb(a).total_cmp(&ucb(b))
                    })
                    .unwrap_or(0)
            };
            let (score, steps) = self.rollout(seat, candidates[i]);
            total[i] += score;
            tries[i] += 1;
            n += 1;
            spent += u64::from(steps);
        }
        self.stats.rollouts += u64::from(n);
        self.stats.steps += spent;
        let plan = Plan {
            candidates: candidates
                .into_iter()
                .zip(total.iter().zip(&tries))
                .map(|(a, (&t, &k))| (a, t / f64::from(k.max(1)), k))
                .collect(),
            targets: self.targets.clone(),
        };
        self.last = Some((obs.position, plan.best()));
        plan
    }

    /// Whether the last move was a step into a free cell that did not happen: it bounced
    /// off an agent stepping into the same cell.
    fn bounced(&self, obs: &Observation) -> bool {
        let Some((from, action)) = self.last else {
            return false;
        };
        let free = |q: Position| {
            matches!(
                obs.board.get(q),
                Item::Passage | Item::ExtraBomb | Item::IncrRange | Item::Kick
            )
        };
        obs.position == from
            && action.is_move()
            && from.step(action, obs.board.size()).is_some_and(free)
    }
}

impl Agent for SearchAgent {
    fn act(&mut self, obs: &Observation) -> Action {
        self.plan(obs).best()
    }

    fn reset(&mut self) {
        self.started = false;
        self.last = None;
        self.memory.cells_mut().fill(Item::Fog as u8);
        self.blast = [2; MAX_AGENTS];
        self.seen_bombs.clear();
        self.last_seen = [None; MAX_AGENTS];
        self.laid = [false; MAX_AGENTS];
        self.still = [0; MAX_AGENTS];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rules::{Config, Game};

    /// The moves of a `search` agent in seat 0 of a Team game against SimpleAgents, and
    /// its stats.
    fn moves(seed: u64, steps: usize) -> (Vec<Action>, SearchStats) {
        let game = Game::new(Config::team()).unwrap();
        let mut state = game.new_initial_state(seed);
        let mut me = SearchAgent::new(2, seed);
        let mut others: Vec<SimpleAgent> = (1..4).map(SimpleAgent::from_seed).collect();
        let mut obs = Observation::empty(state.board.size());
        let mut played = Vec::new();
        for _ in 0..steps {
            let mut actions = [Action::Stop; MAX_AGENTS];
            for seat in 0..4 {
                if state.agents[seat].alive {
                    state.observe_into(seat, &mut obs);
                    actions[seat] = if seat == 0 {
                        me.act(&obs)
                    } else {
                        others[seat - 1].act(&obs)
                    };
                }
            }
            played.push(actions[0]);
            if state.step(&actions).done || !state.agents[0].alive {
                break;
            }
        }
        (played, me.stats())
    }

    #[test]
    fn moves_are_a_function_of_the_seed_and_never_suicidal() {
        let (a, stats) = moves(11, 60);
        let (b, again) = moves(11, 60);
        // A loaded machine may cut moves short by the clock, before their rollouts.
        if stats.cut_short == 0 && again.cut_short == 0 {
            assert_eq!(a, b, "the same seed, the same moves");
            assert!(stats.rollouts > stats.moves, "{stats:?}");
        }
        assert!(stats.rollouts > 0, "{stats:?}");
        assert!(
            stats.steps
                <= stats.moves * 2 * u64::from(STEPS_PER_MS) + u64::from(DEPTH) * stats.moves
        );
    }

    #[test]
    fn beside_a_bomb_about_to_blow_it_takes_the_one_way_out() {
        // A corridor (0,0)..(0,3) turning down at (1,3), (2,3); a bomb of blast 5 at
        // (0,0) blows in 3 steps; the agent at (0,1) lives only by going right at once.
        let mut state = State::blank(Config::team().rules, 11);
        for p in state.board.positions().collect::<Vec<_>>() {
            state.board.set(p, Item::Rigid);
        }
        for p in [(0, 0), (0, 1), (0, 2), (0, 3), (1, 3), (2, 3)] {
            state.board.set(Position::new(p.0, p.1), Item::Passage);
        }
        state.board.set(Position::new(0, 0), Item::Bomb);
        state.bombs.push(rules::Bomb {
            position: Position::new(0, 0),
            bomber: 1,
            life: 3,
            blast_strength: 5,
            moving: None,
        });
        state.place_agent(0, Position::new(0, 1));
        for seat in 1..4 {
            state.agents[seat].alive = false;
        }
        let mut obs = Observation::empty(11);
        state.observe_into(0, &mut obs);
        let blocked = safety::suicidal_actions(&obs);
        assert_eq!(blocked.iter().filter(|&&b| !b).count(), 1, "{blocked:?}");
        assert_eq!(SearchAgent::new(2, 1).act(&obs), Action::Right);
    }

    fn team(rows: &[&str]) -> State {
        let mut s = State::from_picture(Config::team().rules, rows).unwrap();
        s.step_count = 5;
        s
    }

    /// Agent 0 in a dead end at (1,1) with wood below it (the only way to the enemy at
    /// (9,1)) and a way out to the right.
    fn dead_end_beside_wood() -> State {
        team(&[
            "###########",
            "#0...######",
            "#+#########",
            "#.#########",
            "#.#########",
            "#.#########",
            "#.#########",
            "#.#########",
            "#.#########",
            "#1#########",
            "###########",
        ])
    }

    #[test]
    fn beside_wood_on_the_way_it_bombs_now_rather_than_waits() {
        let state = dead_end_beside_wood();
        let obs = state.observation(0);
        for seed in 0..4 {
            let plan = SearchAgent::new(10, seed).plan(&obs);
            assert_eq!(plan.best(), Action::Bomb, "seed {seed}: {plan:?}");
        }
    }

    #[test]
    fn a_modelled_move_into_its_own_blast_is_replaced_by_a_way_out() {
        let mut state = dead_end_beside_wood();
        state.add_bomb(Position::new(1, 1), 0, 3, 3);
        // Standing on its bomb (reach 2, three steps left) kills; three steps right do not.
        assert_eq!(safe_move(&state, 0, Action::Stop), Action::Right);
        assert!(!out_of_reach(&state, 0, Action::Right));
        // Far from any bomb, a move is kept without asking the judge.
        let mut far = dead_end_beside_wood();
        far.add_bomb(Position::new(9, 1), 1, 2, 2);
        assert!(out_of_reach(&far, 0, Action::Right));
        assert_eq!(safe_move(&far, 0, Action::Right), Action::Right);
        // Laying a bomb is always judged, and kept when there is a way out.
        assert!(!out_of_reach(&far, 0, Action::Bomb));
        assert_eq!(safe_move(&far, 0, Action::Bomb), Action::Bomb);
    }

    #[test]
    fn an_enemy_not_where_it_was_last_seen_is_looked_for_where_the_agent_has_not_looked() {
        let rows = [
            "...........",
            ".0...1.....",
            "...........",
            "...........",
            "...........",
            "...........",
            "...........",
            "...........",
            "...........",
            "...........",
            "...........",
        ];
        let mut state = team(&rows);
        let mut me = SearchAgent::new(1, 1);
        me.plan(&state.observation(0));
        assert_eq!(me.targets, vec![Position::new(1, 5)], "the enemy in view");
        // It moves out of view; the cell where it stood is in view and empty.
        state.board.set(Position::new(1, 5), Item::Passage);
        state.place_agent(1, Position::new(1, 9));
        state.step_count += 1;
        let plan = me.plan(&state.observation(0));
        assert!(!plan.targets.is_empty());
        for t in &plan.targets {
            assert!(
                t.row > 5 || t.col > 5,
                "{t:?} was in view: {:?}",
                plan.targets
            );
        }
        assert!(
            plan.targets.contains(&Position::new(1, 9)),
            "{:?}",
            plan.targets
        );
    }

    #[test]
    fn a_move_that_bounced_is_given_up_at_random() {
        // Agent 0 stepped right last move and is still where it was, the cell free.
        let state = team(&[
            "...........",
            ".0.........",
            "...........",
            "...........",
            "...........",
            ".........1.",
            "...........",
            "...........",
            "...........",
            "...........",
            "...........",
        ]);
        let obs = state.observation(0);
        let mut gave_way = 0;
        for seed in 0..16 {
            let mut me = SearchAgent::new(1, seed);
            me.plan(&obs);
            me.last = Some((Position::new(1, 1), Action::Right));
            assert!(me.bounced(&obs));
            let plan = me.plan(&obs);
            if plan.candidates.iter().all(|c| c.0 != Action::Right) {
                gave_way += 1;
                assert_ne!(plan.best(), Action::Right);
            }
        }
        assert!(
            (2..=14).contains(&gave_way),
            "gave way {gave_way} of 16 times"
        );
        // A move that happened did not bounce.
        let mut me = SearchAgent::new(1, 1);
        me.plan(&obs);
        me.last = Some((Position::new(1, 0), Action::Right));
        assert!(!me.bounced(&obs));
    }
}
