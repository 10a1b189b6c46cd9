//! The rules of Pommerman, exactly as the reference Python implementation (the `pommerman`
//! package of MultiAgentLearning/playground) plays them, and fast. This crate is the bottom
//! layer: it imports nothing of the agents, features, policies, server or trainer above it.
//!
//! The API follows OpenSpiel's shape: a [`Game`] made from a [`Config`] creates initial
//! [`State`]s; a state is a plain value (fixed-size arrays, cheap to clone) that
//! [`State::step`] advances by one joint action, returning the [`Outcome`] (rewards, done,
//! info); observations are built separately ([`State::observe_into`]) and converted to the
//! reference's dict and JSON forms only on demand ([`json`]).
//!
//! Where each rule lives:
//! - [`forward`]: one step — flames, movement, bomb laying, collisions, kicks, explosions.
//! - [`outcome`]: rewards, done and info per game type.
//! - [`boardgen`]: new boards and hidden items; [`boardgen::reference`] the reference's own
//!   board for a seed, drawn through [`pyrandom`] (CPython's `random`) and [`pyset`]
//!   (CPython's set order).
//! - [`observation`]: what each agent sees (fog, visible bombs and flames).
//! - [`json`]: the reference's state and observation JSON.
//! - [`conform`]: replaying games recorded from the reference.
//! - [`radio`]: a seat's action and words as the network protocols carry them.
//! - [`replay`]: a played game in the reference's replay JSON, re-simulated from its start.
//! - [`render`]: text pictures of boards.
//!
//! Above this crate: `agents` (the reference's agents, games between them), `features`
//! (observations as policy input rows) and `policy` (playing ONNX policies).

pub mod action;
pub mod board;
pub mod boardgen;
pub mod config;
pub mod conform;
pub mod forward;
pub mod item;
pub mod json;
pub mod observation;
pub mod outcome;
pub mod position;
pub mod pyrandom;
pub mod pyset;
pub mod radio;
pub mod render;
pub mod replay;
pub mod state;

pub use action::{Action, ALL_ACTIONS};
pub use board::Board;
pub use config::{Config, GameType, Rules, StartStats, MAX_AGENTS, MAX_BOARD_SIZE, MAX_CELLS};
pub use item::Item;
pub use observation::{DenseObservation, ObsBomb, ObsFlame, Observation};
pub use outcome::{GameResult, Info, Outcome};
pub use position::Position;
pub use radio::Move;
pub use state::{Agent, Bomb, Flame, HiddenItem, State};

use rand::SeedableRng;

/// The RNG behind seeded games: ChaCha8, whose stream is fixed across platforms and
/// releases, so a seed names the same game everywhere.
pub type GameRng = rand_chacha::ChaCha8Rng;

/// A kind of game (team, FFA, one-vs-one with their settings) that makes new states.
#[derive(Clone, Debug)]
pub struct Game {
    config: Config,
    template: boardgen::BoardTemplate,
}

impl Game {
    /// A game of `config`, checked so that its boards can be generated.
    pub fn new(config: Config) -> Result<Game, String> {
        config.validate()?;
        let template = boardgen::BoardTemplate::new(&config);
        Ok(Game { config, template })
    }

    /// The settings of this game.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Seats in play.
    pub fn num_agents(&self) -> usize {
        self.config.num_agents()
    }

    /// A new game from `seed` (the same seed gives the same board, items and start), made
    /// by our fast generator: not the reference's board for this seed (that is
    /// [`Game::reference_initial_state`]).
    pub fn new_initial_state(&self, seed: u64) -> State {
        self.new_initial_state_with(&mut GameRng::seed_from_u64(seed))
    }

    /// The reference's own new game for `seed`: the board, items and agents that
    /// `random.seed(seed); env.reset()` gives in the reference (see
    /// [`boardgen::reference`]), or why the reference could not make one for this config.
    /// Slower than [`Game::new_initial_state`]; for many games, keep a
    /// [`boardgen::reference::ReferenceGenerator`].
    pub fn reference_initial_state(&self, seed: u64) -> Result<State, String> {
        boardgen::reference::initial_state(&self.config, seed)
    }

    /// A new game drawn from `rng`.
    pub fn new_initial_state_with(&self, rng: &mut impl rand::Rng) -> State {
        let mut state = State::blank(self.config.rules, self.config.board_size);
        self.reset(&mut state, rng);
        state
    }

    /// Turns `state` into a new game drawn from `rng`, reusing its storage (no copy of the
    /// state's arrays, for loops that play many games).
    pub fn reset(&self, state: &mut State, rng: &mut impl rand::Rng) {
        boardgen::reset(state, &self.config, &self.template, rng);
    }
}

impl State {
    /// Plays one step with `actions[seat]` per seat (see [`forward::step`]).
    #[inline]
    pub fn step(&mut self, actions: &[Action; MAX_AGENTS]) -> Outcome {
        forward::step(self, actions)
    }
}
