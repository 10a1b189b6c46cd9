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
//! SimpleAgent with its own random stream, and scores how each rollout went
//! ([`score`]: deaths and kills, discounted by when they happen; at the end, powers
//! gained, wood burnt and nearness to the nearest enemy, so that against a passive
//! opponent it presses on rather than waits out a tie). Rollouts go to the actions by UCB1
//! until the move's budget of simulated steps is spent; it plays the best mean.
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
    /// This move's targets: the enemies in view, or where they were last seen.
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

    /// How its searches went so far.
    pub fn stats(&self) -> SearchStats {
        self.stats
    }

    /// Remembers what is in view, and the blast of the bombs other agents just laid.
    fn remember(&mut self, obs: &Observation) {
        if self.memory.size() != obs.board.size() {
            self.memory = unseen(obs.board.size());
        }
        if self.last_seen.iter().all(Option::is_none) {
            // A new game: every agent is where the game starts it.
            let starts =
                rules::boardgen::start_positions(obs.board.size(), obs.game_type.num_agents());
            for (seen, &p) in self.last_seen.iter_mut().zip(&starts) {
                *seen = Some(p);
            }
        }
        for (m, &c) in self.memory.cells_mut().iter_mut().zip(obs.board.cells()) {
            if c != Item::Fog as u8 {
                *m = c;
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
            if !obs.alive.contains(&Item::agent(seat)) {
                *seen = None;
            }
        }
        // The enemies in view, else where the living ones were last seen.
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
        let start = Snapshot::of(&self.sim, seat);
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
            let before = self.sim.agents;
            let from = self.sim.agents[seat].position;
            // The game's end is not looked at: agents out of view are not in the world,
            // so it would end when the last enemy in view dies, not when the game does.
            forward::step(&mut self.sim, &actions);
            steps += 1;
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
            weight *= GAMMA;
        }
        if self.sim.agents[seat].alive {
            score += weight * start.progress(&self.sim, seat, &self.targets);
        }
        (score, steps)
    }
}

/// What the observer has at a rollout's start, to score what it gained by the end.
struct Snapshot {
    wood: u32,
    ammo: u8,
    blast: u8,
    kick: bool,
}

impl Snapshot {
    fn of(s: &State, seat: usize) -> Snapshot {
        let a = &s.agents[seat];
        Snapshot {
            wood: wood(&s.board),
            ammo: a.ammo,
            blast: a.blast_strength,
            kick: a.can_kick,
        }
    }

    /// The small rewards of a rollout that ends with the observer alive: powers gained,
    /// wood burnt, and nearness to the nearest of `targets` (the enemies, see
    /// [`SearchAgent::remember`]: the pressure that turns ties against passive opponents
    /// into wins).
    fn progress(&self, s: &State, seat: usize, targets: &[Position]) -> f64 {
        let a = &s.agents[seat];
        let powers = f64::from(a.ammo.saturating_sub(self.ammo))
            + f64::from(a.blast_strength.saturating_sub(self.blast))
            + if a.can_kick && !self.kick { 1.0 } else { 0.0 };
        let burnt = f64::from(self.wood.saturating_sub(wood(&s.board)));
        let nearest = targets.iter().map(|t| t.manhattan(a.position)).min();
        let size = f64::from(s.board.size());
        let near = nearest.map_or(0.0, |d| 1.0 - f64::from(d) / (2.0 * size));
        0.05 * powers + 0.04 * burnt + 0.2 * near
    }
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

impl Agent for SearchAgent {
    fn act(&mut self, obs: &Observation) -> Action {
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
        self.stats.moves += 1;
        if candidates.len() == 1 {
            return candidates[0];
        }
        let mut total = vec![0.0f64; candidates.len()];
        let mut tries = vec![0u32; candidates.len()];
        let mut spent = 0u64;
        let mut n = 0u32;
        while spent < self.budget {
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
        // The best mean; of equals, the first in action order.
        let mut best = 0;
        for i in 1..candidates.len() {
            let mean = |i: usize| total[i] / f64::from(tries[i].max(1));
            if tries[i] > 0 && mean(i) > mean(best) {
                best = i;
            }
        }
        candidates[best]
    }

    fn reset(&mut self) {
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
}
