//! The paper's tracking module (Eq. 1 and Table 1): the reward of one learning seat from
//! what that seat observes, and nothing else.
//!
//! `R = 0.5·E + 0.5·K + T`: `T` is paid each step (a cell not visited before in this game
//! +0.01, any power-up picked up +0.01, `n` wood cells blasted by the agent's own bomb
//! +0.01·n); `E` (the environment's +1/-1) and `K` (the kill reward: an opponent that died
//! in view in the flames of the agent's own, never kicked, bomb +0.5; the teammate's death
//! -0.5; the agent's own death -1.0) are paid at the end of its trajectory.
//!
//! The tracker follows the agent's own bombs from the step it lays them (the observation
//! shows bombs without their owner): each step it finds each bomb again (ticked down one,
//! or slid one cell after a kick, which marks it kicked), or sees it explode (new flames on
//! its cell), or loses it out of view (then it earns nothing, as the paper's module gives
//! no credit it cannot prove).

use arrayvec::ArrayVec;
use rules::item::Item;
use rules::{Action, Observation, Position, MAX_CELLS};
use serde::{Deserialize, Serialize};

/// What the learning seats are rewarded with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RewardMode {
    /// The paper's Eq. 1: `R = 0.5 E + 0.5 K + T` from the tracking module.
    Shaped,
    /// The environment's reward alone (ablation A1).
    Env,
}

/// The weights of the paper's Eq. 1 and Table 1.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RewardConfig {
    pub mode: RewardMode,
    /// Weight of the environment reward `E` (+1 win, -1 loss or tie) in Eq. 1.
    pub env_weight: f32,
    /// Weight of the kill reward `K` in Eq. 1.
    pub kill_weight: f32,
    /// `T`: visiting a cell not visited before in this game.
    pub new_cell: f32,
    /// `T`: picking up any power-up.
    pub powerup: f32,
    /// `T`: per wood cell blasted by the agent's own bomb.
    pub wood: f32,
    /// `T`, not in the paper (0 there): laying a bomb whose blast would reach an enemy in
    /// view at that moment (pressure on an opponent that never bombs, see docs/trainer.md).
    pub threat: f32,
    /// Over what fraction of a training run `threat` fades linearly to 0 (0: it never
    /// fades), so that the last part of the run learns from the game's own rewards alone;
    /// see [`RewardConfig::at`].
    pub threat_fade: f32,
    /// The opponents (by the trainer's names: `smart_simple_nobomb`, ...) whose games pay
    /// `threat`; empty, every game does (see [`RewardConfig::against`]).
    pub threat_against: Vec<String>,
    /// `K`: an opponent died in view, in the flames of the agent's own (not kicked) bomb.
    pub opponent_death: f32,
    /// `K`: the teammate died.
    pub teammate_death: f32,
    /// `K`: the agent itself died.
    pub own_death: f32,
}

impl Default for RewardConfig {
    fn default() -> Self {
        RewardConfig {
            mode: RewardMode::Shaped,
            env_weight: 0.5,
            kill_weight: 0.5,
            new_cell: 0.01,
            powerup: 0.01,
            wood: 0.01,
            threat: 0.0,
            threat_fade: 0.0,
            threat_against: Vec::new(),
            opponent_death: 0.5,
            teammate_death: -0.5,
            own_death: -1.0,
        }
    }
}

impl RewardConfig {
    /// The weights at `progress` (0 at the run's start, 1 at its end): `threat` faded by
    /// `threat_fade`, the rest as they are.
    pub fn at(&self, progress: f32) -> RewardConfig {
        let mut cfg = self.clone();
        if self.threat_fade > 0.0 {
            cfg.threat *= (1.0 - progress / self.threat_fade).clamp(0.0, 1.0);
        }
        cfg
    }

    /// The weights of a game against `opponent`: without `threat` unless `threat_against`
    /// is empty or names it, so pressure can be paid where the opponent never bombs and
    /// not where it bombs back.
    pub fn against(&self, opponent: &str) -> RewardConfig {
        let mut cfg = self.clone();
        if !self.threat_against.is_empty() && !self.threat_against.iter().any(|o| o == opponent) {
            cfg.threat = 0.0;
        }
        cfg
    }
}

/// What a tracked seat earned in a game, by kind (for metrics; unweighted counts).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Breakdown {
    /// `T` from new cells.
    pub explore: f32,
    /// `T` from power-ups.
    pub powerup: f32,
    /// `T` from wood blasted.
    pub wood: f32,
    /// `T` from bombs laid with an enemy in their blast.
    pub threat: f32,
    /// Opponents killed by the agent's own bomb (credited).
    pub kills: u32,
    /// `K`.
    pub kill_reward: f32,
}

impl Breakdown {
    /// `T` in all.
    pub fn intermediate(&self) -> f32 {
        self.explore + self.powerup + self.wood + self.threat
    }
}

#[derive(Clone, Copy, Debug)]
struct TrackedBomb {
    position: Position,
    life: i16,
    blast_strength: u8,
    moving: Option<Action>,
    kicked: bool,
}

/// New flames show `flame_life` 3 in an observation (the state's 2, plus one).
const NEW_FLAME: i16 = 3;
const MOVES: [Action; 4] = [Action::Up, Action::Down, Action::Left, Action::Right];

/// The tracking module of one seat in one game. Allocates nothing after creation.
#[derive(Clone, Debug)]
pub struct Tracker {
    cfg: RewardConfig,
    visited: [bool; MAX_CELLS],
    bombs: ArrayVec<TrackedBomb, 16>,
    prev: Observation,
    alive: bool,
    breakdown: Breakdown,
}

impl Tracker {
    /// A tracker with the weights of `cfg`.
    pub fn new(cfg: &RewardConfig) -> Tracker {
        Tracker {
            cfg: cfg.clone(),
            visited: [false; MAX_CELLS],
            bombs: ArrayVec::new(),
            prev: Observation::empty(11),
            alive: false,
            breakdown: Breakdown::default(),
        }
    }

    /// Starts a game from the seat's first observation (its start cell counts as visited).
    pub fn reset(&mut self, first: &Observation) {
        self.visited = [false; MAX_CELLS];
        self.bombs.clear();
        self.prev.clone_from(first);
        self.alive = first.alive.contains(&Item::agent(first.seat()));
        self.breakdown = Breakdown::default();
        let size = first.board.size();
        if first.position.on_board(size) {
            self.visited[first.board.index(first.position)] = true;
        }
    }

    /// What the seat earned so far.
    pub fn breakdown(&self) -> Breakdown {
        self.breakdown
    }

    /// The kill reward `K` so far.
    pub fn kill_reward(&self) -> f32 {
        self.breakdown.kill_reward
    }

    /// The final reward added to the trajectory's last step: `env_weight·E + kill_weight·K`
    /// (shaped), or `E` alone (env mode).
    pub fn final_reward(&self, env_reward: f32) -> f32 {
        match self.cfg.mode {
            RewardMode::Shaped => {
                self.cfg.env_weight * env_reward + self.cfg.kill_weight * self.kill_reward()
            }
            RewardMode::Env => env_reward,
        }
    }

    /// Takes one step: the seat (alive before it) played `action` and now observes `obs`.
    /// Returns the intermediate reward `T` of this step (0 in env mode).
    pub fn step(&mut self, action: Action, obs: &Observation) -> f32 {
        if !self.alive {
            return 0.0;
        }
        let alive_now = obs.alive.contains(&Item::agent(self.prev.seat()));
        let mut t = 0.0;
        if alive_now && obs.position.on_board(obs.board.size()) {
            t += self.explore_reward(obs);
            t += self.powerup_reward(obs);
        }
        self.follow_bombs(obs, &mut t);
        t += self.track_laid_bomb(action, obs);
        self.death_rewards(obs, alive_now);

        self.prev.clone_from(obs);
        match self.cfg.mode {
            RewardMode::Shaped => t,
            RewardMode::Env => 0.0,
        }
    }

    /// `T` for a cell not visited before in this game (the seat is alive on the board).
    fn explore_reward(&mut self, obs: &Observation) -> f32 {
        let cell = obs.board.index(obs.position);
        if self.visited[cell] {
            return 0.0;
        }
        self.visited[cell] = true;
        self.breakdown.explore += self.cfg.new_cell;
        self.cfg.new_cell
    }

    /// `T` for a power-up picked up: the seat moved onto a cell that showed one.
    fn powerup_reward(&mut self, obs: &Observation) -> f32 {
        if obs.position == self.prev.position || !self.prev.board.get(obs.position).is_powerup() {
            return 0.0;
        }
        self.breakdown.powerup += self.cfg.powerup;
        self.cfg.powerup
    }

    /// Bombs laid before this step: finds each again, or sees it explode and adds its wood
    /// reward to `t` (bomb by bomb, so the sum is taken in the tracker's order) and credits
    /// its kills, or loses it.
    fn follow_bombs(&mut self, obs: &Observation, t: &mut f32) {
        let mut credited: u8 = 0; // enemy seats already credited this step
        let mut i = 0;
        while i < self.bombs.len() {
            let b = self.bombs[i];
            match self.follow(&b, obs) {
                Follow::Found(next) => {
                    self.bombs[i] = next;
                    i += 1;
                }
                Follow::Exploded(at) => {
                    *t += self.explosion_rewards(&b, at, obs, &mut credited);
                    self.bombs.swap_remove(i);
                }
                Follow::Lost => {
                    self.bombs.swap_remove(i);
                }
            }
        }
    }

    /// What bomb `b`, exploded at `at`, earned: returns its wood reward (`T`) and adds the
    /// kill reward of each enemy it killed (only if never kicked) to `K`, once per enemy
    /// seat in `credited`.
    fn explosion_rewards(
        &mut self,
        b: &TrackedBomb,
        at: Position,
        obs: &Observation,
        credited: &mut u8,
    ) -> f32 {
        let wood = self.wood_blasted(at, b.blast_strength, obs);
        let w = self.cfg.wood * wood as f32;
        self.breakdown.wood += w;
        if !b.kicked {
            for seat in self.kills(at, b.blast_strength, obs) {
                if *credited & (1 << seat) == 0 {
                    *credited |= 1 << seat;
                    self.breakdown.kills += 1;
                    self.breakdown.kill_reward += self.cfg.opponent_death;
                }
            }
        }
        w
    }

    /// Starts following a bomb the seat laid in this step (it played Bomb with ammo left on
    /// a cell without a bomb, and a new bomb shows there). Returns its threat reward: `T`
    /// when its blast would reach an enemy in view now.
    fn track_laid_bomb(&mut self, action: Action, obs: &Observation) -> f32 {
        if action != Action::Bomb
            || self.prev.ammo == 0
            || self
                .prev
                .bombs
                .iter()
                .any(|b| b.position == self.prev.position)
        {
            return 0.0;
        }
        let at = self.prev.position;
        if let Some(b) = obs
            .bombs
            .iter()
            .find(|b| b.position == at && b.moving.is_none())
        {
            let _ = self.bombs.try_push(TrackedBomb {
                position: at,
                life: b.life,
                blast_strength: b.blast_strength,
                moving: None,
                kicked: false,
            });
            if self.cfg.threat != 0.0 && threatens(at, b.blast_strength, obs) {
                self.breakdown.threat += self.cfg.threat;
                return self.cfg.threat;
            }
        }
        0.0
    }

    /// `K` for the deaths of the team in this step: the teammate's, and the seat's own
    /// (which ends its tracking).
    fn death_rewards(&mut self, obs: &Observation, alive_now: bool) {
        let mate = self.prev.teammate;
        if mate.agent_seat().is_some()
            && self.prev.alive.contains(&mate)
            && !obs.alive.contains(&mate)
        {
            self.breakdown.kill_reward += self.cfg.teammate_death;
        }
        if !alive_now {
            self.breakdown.kill_reward += self.cfg.own_death;
            self.alive = false;
        }
    }

    /// Where bomb `b` (as of the previous observation) is now.
    fn follow(&self, b: &TrackedBomb, obs: &Observation) -> Follow {
        let size = obs.board.size();
        let life = b.life.saturating_sub(1);
        let same = |o: &rules::ObsBomb| o.life == life && o.blast_strength == b.blast_strength;
        // Where it would be: one cell on while it slides, else where it was.
        let mut candidates: ArrayVec<(Position, bool), 6> = ArrayVec::new();
        if let Some(d) = b.moving {
            if let Some(p) = b.position.step(d, size) {
                candidates.push((p, false));
            }
        }
        candidates.push((b.position, false));
        // Kicked in this step: one cell on in the kick's direction, now moving that way.
        for d in MOVES {
            if Some(d) != b.moving {
                if let Some(p) = b.position.step(d, size) {
                    candidates.push((p, true));
                }
            }
        }
        if life > 0 {
            for &(p, kick) in &candidates {
                if let Some(o) = obs.bombs.iter().find(|o| o.position == p && same(o)) {
                    let newly_moving = o.moving.is_some() && o.moving != b.moving;
                    if kick && !newly_moving {
                        continue;
                    }
                    return Follow::Found(TrackedBomb {
                        position: p,
                        life,
                        blast_strength: b.blast_strength,
                        moving: o.moving,
                        kicked: b.kicked || newly_moving || kick,
                    });
                }
            }
        }
        // Exploded: new flames on the cell it was on or slid to.
        for &(p, kick) in candidates.iter().take(2) {
            if !kick
                && obs
                    .flames
                    .iter()
                    .any(|f| f.position == p && f.life == NEW_FLAME)
            {
                return Follow::Exploded(p);
            }
        }
        Follow::Lost
    }

    /// The cells a blast of `strength` from `at` reaches on the previous board.
    fn blast_cells(&self, at: Position, strength: u8) -> ArrayVec<Position, 41> {
        blast_cells(&self.prev.board, at, strength)
    }

    /// Wood cells of the blast, seen as wood before and as something else (in view) now.
    fn wood_blasted(&self, at: Position, strength: u8, obs: &Observation) -> u32 {
        self.blast_cells(at, strength)
            .iter()
            .filter(|&&p| {
                self.prev.board.get(p) == Item::Wood
                    && !matches!(obs.board.get(p), Item::Wood | Item::Fog)
            })
            .count() as u32
    }

    /// Enemy seats that died in this step, seen before it on a cell of the blast or next to
    /// one (they may have stepped into it).
    fn kills(&self, at: Position, strength: u8, obs: &Observation) -> ArrayVec<usize, 3> {
        let cells = self.blast_cells(at, strength);
        let size = self.prev.board.size();
        let mut out = ArrayVec::new();
        for &enemy in &self.prev.enemies {
            let Some(seat) = enemy.agent_seat() else {
                continue;
            };
            if !self.prev.alive.contains(&enemy) || obs.alive.contains(&enemy) {
                continue;
            }
            let Some(cell) = self
                .prev
                .board
                .cells()
                .iter()
                .position(|&c| c == enemy as u8)
            else {
                continue; // not in view before it died
            };
            let seen = self.prev.board.position(cell);
            let near =
                |p: Position| p == seen || MOVES.iter().any(|&d| seen.step(d, size) == Some(p));
            if cells.iter().any(|&p| near(p)) {
                let _ = out.try_push(seat);
            }
        }
        out
    }
}

enum Follow {
    Found(TrackedBomb),
    Exploded(Position),
    Lost,
}

/// The cells a blast of `strength` from `at` reaches on `board` (the engine's rule: the
/// bomb's cell and up to `strength - 1` cells each way, stopped by rigid walls, a wood wall
/// burning and stopping it).
pub fn blast_cells(board: &rules::Board, at: Position, strength: u8) -> ArrayVec<Position, 41> {
    let size = board.size();

    let mut out = ArrayVec::new();
    out.push(at);
    for d in MOVES {
        let mut p = at;
        for _ in 1..strength {
            let Some(next) = p.step(d, size) else { break };
            p = next;
            match board.get(p) {
                Item::Rigid => break,
                Item::Wood => {
                    let _ = out.try_push(p);
                    break;
                }
                _ => {
                    let _ = out.try_push(p);
                }
            }
        }
    }
    out
}

/// Whether a bomb of `strength` at `at` would reach an enemy in view in `obs`.
fn threatens(at: Position, strength: u8, obs: &Observation) -> bool {
    blast_cells(&obs.board, at, strength).iter().any(|&p| {
        obs.board.get(p).agent_seat().is_some_and(|s| {
            obs.enemies.contains(&Item::agent(s)) && obs.alive.contains(&Item::agent(s))
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rules::{Config, State};

    const EPS: f32 = 1e-6;

    /// A Team game from a picture; seat 0 is the learner.
    fn scripted(rows: &[&str]) -> State {
        State::from_picture(Config::team().rules, rows).unwrap()
    }

    /// Plays `script` (seat 0's actions; everyone else stands still), then Stop until
    /// `extra` more steps have passed or the game is over. Returns the tracker and state.
    fn play(state: State, script: &[Action], extra: usize) -> (Tracker, State, f32) {
        play_with(&RewardConfig::default(), state, script, extra)
    }

    /// [`play`] with the weights of `cfg`.
    fn play_with(
        cfg: &RewardConfig,
        mut state: State,
        script: &[Action],
        extra: usize,
    ) -> (Tracker, State, f32) {
        let mut tracker = Tracker::new(cfg);
        tracker.reset(&state.observation(0));
        let mut t = 0.0;
        let steps = script.len() + extra;
        for i in 0..steps {
            let a = script.get(i).copied().unwrap_or(Action::Stop);
            let mut actions = [Action::Stop; 4];
            actions[0] = a;
            let was_alive = state.agents[0].alive;
            let outcome = state.step(&actions);
            if was_alive {
                t += tracker.step(a, &state.observation(0));
            }
            if outcome.done {
                break;
            }
        }
        (tracker, state, t)
    }

    const LAY_AND_HIDE: [Action; 3] = [Action::Bomb, Action::Left, Action::Down];

    #[test]
    fn own_bomb_kills_an_opponent_in_view() {
        let mut state = scripted(&[
            ". + . . . . . . . . .",
            ". 0 . . 1 . . . . . .",
            ". . # . . . . . . . .",
            ". . . . . . . . . . .",
            ". + . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            "2 . . . . . . . . . 3",
        ]);
        state.agents[0].blast_strength = 4;
        let (tracker, state, t) = play(state, &LAY_AND_HIDE, 12);
        assert!(state.agents[0].alive && !state.agents[1].alive);
        // Seat 0's bomb is the only one on the board: it killed seat 1.
        let b = tracker.breakdown();
        assert_eq!(b.kills, 1);
        assert!((b.kill_reward - 0.5).abs() < EPS, "{b:?}");
        // Two wood cells blasted (up and down arms), two new cells visited.
        assert!((b.wood - 0.02).abs() < EPS, "{b:?}");
        assert!((b.explore - 0.02).abs() < EPS, "{b:?}");
        assert!((t - b.intermediate()).abs() < EPS);
        // The end: 0.5 E + 0.5 K.
        assert!((tracker.final_reward(1.0) - 0.75).abs() < EPS);
    }

    #[test]
    fn a_bomb_laid_with_an_enemy_in_its_blast_earns_the_threat_reward() {
        // Seat 1 stands three cells right of seat 0: in reach of strength 4, not of 2.
        let picture = [
            ". . . . . . . . . . .",
            ". 0 . . 1 . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            "2 . . . . . . . . . 3",
        ];
        let cfg = RewardConfig {
            threat: 0.05,
            ..RewardConfig::default()
        };
        for (strength, threatened) in [(4, true), (2, false)] {
            let mut state = scripted(&picture);
            state.agents[0].blast_strength = strength;
            let (tracker, _, t) = play_with(&cfg, state, &[Action::Bomb], 0);
            let want = if threatened { 0.05 } else { 0.0 };
            assert!(
                (tracker.breakdown().threat - want).abs() < EPS,
                "strength {strength}"
            );
            assert!((t - tracker.breakdown().intermediate()).abs() < EPS);
        }
        // A wall between them shields seat 1; the paper's weights (threat 0) pay nothing.
        let mut walled = picture;
        walled[1] = ". 0 . # 1 . . . . . .";
        let mut state = scripted(&walled);
        state.agents[0].blast_strength = 4;
        let (tracker, _, _) = play_with(&cfg, state, &[Action::Bomb], 0);
        assert_eq!(tracker.breakdown().threat, 0.0);
        let mut state = scripted(&picture);
        state.agents[0].blast_strength = 4;
        let (tracker, _, _) = play(state, &[Action::Bomb], 0);
        assert_eq!(tracker.breakdown().threat, 0.0);
    }

    #[test]
    fn the_threat_reward_is_paid_only_against_the_opponents_named() {
        let every = RewardConfig {
            threat: 0.03,
            ..RewardConfig::default()
        };
        assert_eq!(every.against("smart_simple").threat, 0.03);
        let named = RewardConfig {
            threat_against: vec!["smart_simple_nobomb".into(), "static".into()],
            ..every.clone()
        };
        assert_eq!(named.against("smart_simple_nobomb").threat, 0.03);
        assert_eq!(named.against("static").threat, 0.03);
        let other = named.against("smart_simple");
        assert_eq!(other.threat, 0.0);
        assert_eq!(
            RewardConfig {
                threat: 0.03,
                ..other
            },
            named,
            "nothing else changes"
        );
    }

    #[test]
    fn the_threat_reward_fades_over_its_share_of_the_run() {
        let cfg = RewardConfig {
            threat: 0.04,
            threat_fade: 0.5,
            ..RewardConfig::default()
        };
        let at = |p: f32| cfg.at(p).threat;
        assert!((at(0.0) - 0.04).abs() < EPS);
        assert!((at(0.25) - 0.02).abs() < EPS);
        assert_eq!((at(0.5), at(0.9)), (0.0, 0.0));
        assert_eq!(cfg.at(0.3).wood, cfg.wood);
        let constant = RewardConfig {
            threat_fade: 0.0,
            ..cfg.clone()
        };
        assert_eq!(constant.at(0.99).threat, 0.04);
    }

    #[test]
    fn a_kill_out_of_view_earns_nothing() {
        let mut state = scripted(&[
            ". . . . . . . . . . .",
            ". 0 . . . . . 1 . . .",
            ". . # . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            "2 . . . . . . . . . 3",
        ]);
        state.agents[0].blast_strength = 10;
        let (tracker, state, _) = play(state, &LAY_AND_HIDE, 12);
        assert!(state.agents[0].alive && !state.agents[1].alive);
        assert_eq!(tracker.breakdown().kills, 0);
        assert_eq!(tracker.kill_reward(), 0.0);
    }

    #[test]
    fn a_kicked_bomb_earns_no_kill_reward() {
        // Seat 0 lays a bomb, steps aside and back, kicking it right into seat 1's reach.
        let mut state = scripted(&[
            ". . . . . . . . . . .",
            ". 0 . . . . 1 . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            "2 . . . . . . . . . 3",
        ]);
        state.agents[0].can_kick = true;
        let script = [Action::Bomb, Action::Left, Action::Right, Action::Down];
        let (tracker, state, _) = play(state, &script, 12);
        assert!(state.agents[0].alive, "the kicker survives");
        assert!(!state.agents[1].alive, "the kicked bomb killed seat 1");
        assert_eq!(tracker.breakdown().kills, 0);
        assert_eq!(tracker.kill_reward(), 0.0);
    }

    #[test]
    fn own_death_and_teammate_death_are_paid_at_the_end() {
        // Seat 0 lays a bomb and stays on it; its teammate (seat 2) stands in the blast.
        let state = scripted(&[
            ". . . . . . . . . . .",
            ". 0 2 . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            "1 . . . . . . . . . 3",
        ]);
        let (tracker, state, t) = play(state, &[Action::Bomb], 12);
        assert!(!state.agents[0].alive && !state.agents[2].alive);
        assert!((tracker.kill_reward() - (-1.5)).abs() < EPS);
        assert_eq!(t, 0.0);
        // Both dead: the team lost, E = -1.
        assert!((tracker.final_reward(-1.0) - (-0.5 - 0.75)).abs() < EPS);
    }

    #[test]
    fn new_cells_and_power_ups() {
        let mut state = scripted(&[
            ". . . . . . . . . . .",
            ". 0 . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            "2 . . . . . . . . 1 3",
        ]);
        state.board.set(Position::new(1, 3), Item::Kick);
        let script = [
            Action::Right,
            Action::Right,
            Action::Left,
            Action::Left,
            Action::Stop,
        ];
        let (tracker, state, t) = play(state, &script, 0);
        assert!(state.agents[0].can_kick);
        let b = tracker.breakdown();
        assert!((b.explore - 0.02).abs() < EPS, "{b:?}");
        assert!((b.powerup - 0.01).abs() < EPS, "{b:?}");
        assert!((t - 0.03).abs() < EPS);
    }

    #[test]
    fn env_mode_pays_only_the_environment_reward() {
        let state = scripted(&[
            ". . . . . . . . . . .",
            ". 0 . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            ". . . . . . . . . . .",
            "2 . . . . . . . . 1 3",
        ]);
        let cfg = RewardConfig {
            mode: RewardMode::Env,
            ..RewardConfig::default()
        };
        let mut tracker = Tracker::new(&cfg);
        let mut state = state;
        tracker.reset(&state.observation(0));
        let mut actions = [Action::Stop; 4];
        actions[0] = Action::Right;
        state.step(&actions);
        assert_eq!(tracker.step(Action::Right, &state.observation(0)), 0.0);
        assert_eq!(tracker.final_reward(1.0), 1.0);
    }
}
