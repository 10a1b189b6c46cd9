//! The model's input: one flat row of `f32` per observation, the same for the server's
//! ONNX policies and the trainer (the contract is written up in `docs/model.md`).
//!
//! A row is [`NUM_PLANES`] planes of 11×11 cells (plane-major, then row, then column; a
//! board smaller than 11 sits in the top-left corner and the rest is zero; of a larger one,
//! loaded from a hand-made state, only the top-left 11×11 is seen), followed by
//! [`NUM_SCALARS`] scalars. Agents are seen from the observer's side: its own cell, its
//! teammate and its enemies have planes of their own, whatever seats they sit in. The board
//! is not rotated, so actions keep their meaning.
//!
//! [`featurize`] writes into a caller's buffer and allocates nothing.
//!
//! [`reward`] is the paper's tracking module: the shaped reward of a learning seat, also
//! computed from what that seat observes.

use rules::action::Action;
use rules::config::{GameType, DEFAULT_BOMB_LIFE, RADIO_NUM_WORDS, RADIO_VOCAB_SIZE};
use rules::item::Item;
pub mod memory;
pub mod reward;

pub use memory::Memory;
use rules::observation::Observation;

/// Cells per side of every plane of the `board` layout (boards smaller than this are padded
/// with zeros, larger ones cut to their top-left corner): the reference's largest configured
/// board, fixed by the model contract whatever boards the engine holds.
pub const PLANE_SIDE: usize = 11;
/// Cells of one plane.
pub const PLANE_CELLS: usize = PLANE_SIDE * PLANE_SIDE;

/// The planes, in order. Values are 0 or 1 unless said otherwise.
pub const PLANES: [&str; 20] = [
    // 0..=8: the board's item at the cell (item ids 0-8, one plane each).
    "passage",
    "rigid",
    "wood",
    "bomb",
    "flames",
    "fog",
    "extra_bomb",
    "incr_range",
    "kick",
    // 9..=11: agents, from the observer's side.
    "self",
    "teammate",
    "enemies",
    // 12..=18: bombs and flames in view, from the observation's lists.
    "flame_life",          // flame life / 3 (1, 2/3, 1/3)
    "bomb_blast_strength", // blast strength / 10
    "bomb_life",           // steps until it explodes / 9
    "bomb_moving_up",
    "bomb_moving_down",
    "bomb_moving_left",
    "bomb_moving_right",
    // 19: 1 on the cells of the board, 0 on padding.
    "on_board",
];

/// The scalars after the planes, in order.
pub const SCALARS: [&str; 9] = [
    "ammo",                 // ammo / 10
    "blast_strength",       // own blast strength / 10
    "can_kick",             // 0 or 1
    "step_fraction",        // step_count / 800 (the reference's max_steps)
    "teammate_alive",       // 0 or 1 (0 where there is no teammate)
    "enemies_alive",        // enemies alive / enemies in the game
    "game_type_ffa",        // one-hot game type
    "game_type_team",       //
    "game_type_one_vs_one", //
];

/// Planes per row.
pub const NUM_PLANES: usize = PLANES.len();
/// Scalars per row.
pub const NUM_SCALARS: usize = SCALARS.len();
/// Length of one row: `NUM_PLANES * 121 + NUM_SCALARS`.
pub const NUM_FEATURES: usize = NUM_PLANES * PLANE_CELLS + NUM_SCALARS;
/// The planes of what a cell shows: on every cell of the board exactly one of them is 1
/// (its item, or for an agent whose side it is on), and off the board none is.
pub const CELL_PLANES: std::ops::Range<usize> = 0..12;
/// The `on_board` plane: on every cell, the sum of the [`CELL_PLANES`]. A first layer can
/// thus fold its weights into theirs and never read it (the trainer does).
pub const ON_BOARD_PLANE: usize = 19;

/// Moves a first layer's `on_board` weights into those of the cell planes at the same cell
/// and zeroes them: the same function on every row `layout` writes, since on each cell
/// `on_board` is the sum of the [`CELL_PLANES`] (rounding aside: one sum of two weights
/// instead of two products). `weight` is input-major (`[layout.row_len(), d_out]`: row `j`
/// is what input `j` adds to every output). The trainer folds its networks so; the server
/// folds the plain MLPs it loads, so that neither reads the plane.
pub fn fold_on_board(layout: Layout, weight: &mut [f32], d_out: usize) {
    assert!(
        weight.len() >= layout.scalar_base() * d_out,
        "a first layer reading the layout's planes"
    );
    let on_board = layout.plane_inputs(ON_BOARD_PLANE);
    for (cell, from) in on_board.clone().enumerate() {
        for plane in CELL_PLANES {
            let to = layout.plane_inputs(plane).start + cell;
            for o in 0..d_out {
                weight[to * d_out + o] += weight[from * d_out + o];
            }
        }
    }
    weight[on_board.start * d_out..on_board.end * d_out].fill(0.0);
}

/// Index of plane `name` (as in [`PLANES`]); for tests and tools.
pub fn plane_index(name: &str) -> Option<usize> {
    PLANES.iter().position(|p| *p == name)
}

/// Offset in a row of scalar `name` (as in [`SCALARS`]).
pub fn scalar_offset(name: &str) -> Option<usize> {
    SCALARS
        .iter()
        .position(|s| *s == name)
        .map(|i| SCALAR_BASE + i)
}

const P_SELF: usize = 9;
const P_TEAMMATE: usize = 10;
const P_ENEMIES: usize = 11;
const P_FLAME_LIFE: usize = 12;
const P_BOMB_BLAST: usize = 13;
const P_BOMB_LIFE: usize = 14;
const P_BOMB_MOVING_UP: usize = 15;
const P_ON_BOARD: usize = ON_BOARD_PLANE;
const SCALAR_BASE: usize = NUM_PLANES * PLANE_CELLS;

/// Normalizers: the largest values the reference's rules make common.
const MAX_STEPS: f32 = 800.0;
const STAT_SCALE: f32 = 10.0;
const FLAME_LIFE_SCALE: f32 = 3.0;

/// Half-width of the [`Layout::Egocentric`] window: the view size of the partially
/// observable environments, so the window holds everything such an agent sees.
pub const EGO_RADIUS: usize = 4;
/// Cells per side of an egocentric plane.
pub const EGO_SIDE: usize = 2 * EGO_RADIUS + 1;
/// Cells of one egocentric plane.
pub const EGO_CELLS: usize = EGO_SIDE * EGO_SIDE;
/// The scalars an egocentric row adds after [`SCALARS`]: where the window is on the
/// board (row and column over `board size - 1`).
pub const EGO_SCALARS: [&str; 2] = ["row_fraction", "col_fraction"];

/// Enemy slots of a [`Layout::EgocentricMemory`] row: one per entry of the observation's
/// `enemies` list (three in FFA), each [`MEMORY_SCALARS`] long.
pub const MEMORY_SLOTS: usize = 3;
/// The scalars of one enemy slot, after [`EGO_SCALARS`]: whether the enemy is alive and
/// has been seen this game, the offset from the observer to where it was last seen (rows
/// and columns over 10), and how long ago (steps over [`MEMORY_AGE_SCALE`], at most 1).
/// All are 0 for an enemy never seen, dead, or missing from the game.
pub const MEMORY_SCALARS: [&str; 4] = [
    "enemy_seen",
    "enemy_row_offset",
    "enemy_col_offset",
    "enemy_age",
];
/// Steps after which a sighting counts as old (its age scalar stops growing at 1).
pub const MEMORY_AGE_SCALE: f32 = 100.0;
/// The scalar a [`Layout::EgocentricMemoryBombers`] row ends with: 1 from the first
/// observation this game that showed an enemy standing on a bomb (laying one), else 0.
/// SmartSimple-NoBomb and Static never set it; SmartSimple and PPO policies soon do.
pub const BOMBERS_SCALARS: [&str; 1] = ["enemy_bombed"];

/// How an observation becomes a row: the layout a policy was trained on, named in its
/// ONNX file's metadata under [`LAYOUT_KEY`] (a file without it is [`Layout::Board`], the
/// first layout).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Layout {
    /// [`NUM_PLANES`] planes of the whole 11×11 board at absolute positions, then
    /// [`SCALARS`]: [`NUM_FEATURES`] values.
    #[default]
    Board,
    /// The same planes over the [`EGO_SIDE`]×[`EGO_SIDE`] window centered on the observer
    /// (cells off the board are 0 in every plane, `on_board` included), then [`SCALARS`]
    /// and [`EGO_SCALARS`]. A rule learnt at one cell holds at every cell, and a row is a
    /// third shorter. Boards are not rotated here either.
    Egocentric,
    /// [`Layout::Egocentric`], then per enemy where it was last seen and when
    /// ([`MEMORY_SLOTS`] × [`MEMORY_SCALARS`]), from the observer's [`Memory`]: featurize
    /// with [`Layout::featurize_remembering`], one observation per step.
    EgocentricMemory,
    /// [`Layout::EgocentricMemory`], then the teammate's last words in radio games
    /// ([`MESSAGE_VALUES`]: each word one-hot over the vocabulary; all zero for silence
    /// (`[0, 0]`) and in games without a radio).
    EgocentricMemoryMessage,
    /// [`Layout::EgocentricMemory`], then [`BOMBERS_SCALARS`]: whether the enemies were
    /// seen laying a bomb this game, so that one policy can tell the opponents that never
    /// bomb from those that do (docs/trainer.md, issue 21 part 2).
    EgocentricMemoryBombers,
}

/// Values of a row's message block: [`RADIO_NUM_WORDS`] words, each one-hot over
/// [`RADIO_VOCAB_SIZE`] (layout [`Layout::EgocentricMemoryMessage`]).
pub const MESSAGE_VALUES: usize = RADIO_NUM_WORDS * RADIO_VOCAB_SIZE as usize;

/// The ONNX metadata key naming a policy's [`Layout`] (`board`, `egocentric`,
/// `egocentric_memory`, `egocentric_memory_message` or `egocentric_memory_bombers`).
pub const LAYOUT_KEY: &str = "pommerman.features";

impl Layout {
    /// Every layout, for messages and tests.
    pub const ALL: [Layout; 5] = [
        Layout::Board,
        Layout::Egocentric,
        Layout::EgocentricMemory,
        Layout::EgocentricMemoryMessage,
        Layout::EgocentricMemoryBombers,
    ];

    /// Values per row: its [base](Layout::base)'s, then its own.
    pub const fn row_len(self) -> usize {
        let own = match self {
            Layout::Board => NUM_FEATURES,
            Layout::Egocentric => NUM_PLANES * EGO_CELLS + NUM_SCALARS + EGO_SCALARS.len(),
            Layout::EgocentricMemory => MEMORY_SLOTS * MEMORY_SCALARS.len(),
            Layout::EgocentricMemoryMessage => MESSAGE_VALUES,
            Layout::EgocentricMemoryBombers => BOMBERS_SCALARS.len(),
        };
        match self.base() {
            Some(base) => base.row_len() + own,
            None => own,
        }
    }

    /// Whether rows of this layout carry a [`Memory`] of earlier observations.
    pub const fn uses_memory(self) -> bool {
        matches!(
            self,
            Layout::EgocentricMemory
                | Layout::EgocentricMemoryMessage
                | Layout::EgocentricMemoryBombers
        )
    }

    /// The layout whose whole row each row of this one begins with, the values after it
    /// appended ([`Layout::row_len`] adds them up); none for the first layouts.
    const fn base(self) -> Option<Layout> {
        match self {
            Layout::Board | Layout::Egocentric => None,
            Layout::EgocentricMemory => Some(Layout::Egocentric),
            Layout::EgocentricMemoryMessage | Layout::EgocentricMemoryBombers => {
                Some(Layout::EgocentricMemory)
            }
        }
    }

    /// Whether every row of this layout begins with a whole row of `other`: a policy of
    /// `other` is one of this layout with zero weights on the values after it.
    pub fn extends(self, other: Layout) -> bool {
        std::iter::successors(Some(self), |l| l.base()).any(|l| l == other)
    }

    /// Whether rows of this layout end with the teammate's words ([`MESSAGE_VALUES`]).
    pub const fn reads_messages(self) -> bool {
        matches!(self, Layout::EgocentricMemoryMessage)
    }

    const fn egocentric(self) -> bool {
        !matches!(self, Layout::Board)
    }

    /// The name written under [`LAYOUT_KEY`].
    pub const fn name(self) -> &'static str {
        match self {
            Layout::Board => "board",
            Layout::Egocentric => "egocentric",
            Layout::EgocentricMemory => "egocentric_memory",
            Layout::EgocentricMemoryMessage => "egocentric_memory_message",
            Layout::EgocentricMemoryBombers => "egocentric_memory_bombers",
        }
    }

    /// The layout called `name`, or an error listing the known ones.
    pub fn from_name(name: &str) -> Result<Layout, String> {
        Layout::ALL
            .into_iter()
            .find(|l| l.name() == name)
            .ok_or_else(|| {
                let known: Vec<&str> = Layout::ALL.iter().map(|l| l.name()).collect();
                format!(
                    "unknown feature layout {name:?} (known: {})",
                    known.join(", ")
                )
            })
    }

    /// Cells per side of a plane.
    pub const fn side(self) -> usize {
        match self {
            Layout::Board => PLANE_SIDE,
            Layout::Egocentric
            | Layout::EgocentricMemory
            | Layout::EgocentricMemoryMessage
            | Layout::EgocentricMemoryBombers => EGO_SIDE,
        }
    }

    /// Offset in a row of plane `plane`'s cell at (`row`, `col`) of the plane's grid.
    pub const fn plane_offset(self, plane: usize, row: usize, col: usize) -> usize {
        let side = self.side();
        plane * side * side + row * side + col
    }

    /// The offsets in a row of plane `plane`'s cells.
    pub const fn plane_inputs(self, plane: usize) -> std::ops::Range<usize> {
        let cells = self.side() * self.side();
        plane * cells..(plane + 1) * cells
    }

    /// Offset in a row of the first scalar.
    pub const fn scalar_base(self) -> usize {
        NUM_PLANES * self.side() * self.side()
    }

    /// Writes the features of `obs` into `out`, which must hold exactly [`Layout::row_len`]
    /// values (every value is overwritten). Allocates nothing. A layout that
    /// [uses memory](Layout::uses_memory) remembers nothing here but what `obs` shows; use
    /// [`Layout::featurize_remembering`] along a game.
    ///
    /// # Panics
    /// When `out.len() != self.row_len()`.
    pub fn featurize(self, obs: &Observation, out: &mut [f32]) {
        self.featurize_remembering(obs, &mut Memory::new(), out)
    }

    /// [`Layout::featurize`] for the next observation of one observer's game: `memory`
    /// takes `obs` in first (see [`Memory::observe`]), and a memory layout reads it.
    ///
    /// # Panics
    /// When `out.len() != self.row_len()`.
    pub fn featurize_remembering(self, obs: &Observation, memory: &mut Memory, out: &mut [f32]) {
        if self.uses_memory() {
            memory.observe(obs);
        }
        assert_eq!(
            out.len(),
            self.row_len(),
            "featurize: the buffer holds {} values, a {} row has {}",
            out.len(),
            self.name(),
            self.row_len()
        );
        out.fill(0.0);
        self.write_planes(obs, out);
        let scalars = self.scalar_base();
        self.write_scalars(obs, &mut out[scalars..]);
        if self.uses_memory() {
            let slots = scalars + NUM_SCALARS + EGO_SCALARS.len();
            write_memory(obs, memory, &mut out[slots..]);
        }
        if self.reads_messages() {
            let block = self.row_len() - MESSAGE_VALUES;
            write_message(obs, &mut out[block..]);
        }
        if matches!(self, Layout::EgocentricMemoryBombers) {
            let bombed = obs
                .enemies
                .iter()
                .any(|e| e.agent_seat().is_some_and(|seat| memory.bombed(seat)));
            out[self.row_len() - 1] = bombed as u8 as f32;
        }
    }

    /// Writes the planes of `obs` into `out` (a zeroed row).
    #[inline]
    fn write_planes(self, obs: &Observation, out: &mut [f32]) {
        let size = obs.board.size() as usize;
        let (r0, c0) = (obs.position.row as usize, obs.position.col as usize);
        // A board cell's place in the plane grid, if the grid holds it.
        let side = self.side();
        let place = |row: usize, col: usize| -> Option<(usize, usize)> {
            if self.egocentric() {
                let (r, c) = (row + EGO_RADIUS, col + EGO_RADIUS);
                (r >= r0 && c >= c0 && r - r0 < side && c - c0 < side).then(|| (r - r0, c - c0))
            } else {
                (row < side && col < side).then_some((row, col))
            }
        };
        let mut set = |plane: usize, row: usize, col: usize, v: f32| {
            if let Some((r, c)) = place(row, col) {
                out[self.plane_offset(plane, r, c)] = v;
            }
        };

        // Which agent items are whose, from the observer's side.
        let me = Item::agent(obs.seat());
        let mut side_of = [0usize; 16];
        for e in &obs.enemies {
            side_of[e.id() as usize] = P_ENEMIES;
        }
        if obs.teammate.agent_seat().is_some() {
            side_of[obs.teammate.id() as usize] = P_TEAMMATE;
        }
        side_of[me.id() as usize] = P_SELF;

        let cells = obs.board.cells();
        for row in 0..size {
            // A row's cells as one slice: one bounds check per row, not per cell.
            for (col, &id) in cells[row * size..(row + 1) * size].iter().enumerate() {
                let id = id as usize;
                set(P_ON_BOARD, row, col, 1.0);
                if id <= Item::Kick as usize {
                    set(id, row, col, 1.0);
                } else if side_of[id] != 0 {
                    set(side_of[id], row, col, 1.0);
                }
            }
        }
        // The observer's own cell, from its position (the board shows it there too).
        if r0 < size && c0 < size {
            set(P_SELF, r0, c0, 1.0);
        }

        for f in &obs.flames {
            let (r, c) = (f.position.row as usize, f.position.col as usize);
            set(P_FLAME_LIFE, r, c, f.life as f32 / FLAME_LIFE_SCALE);
        }
        for b in &obs.bombs {
            let (r, c) = (b.position.row as usize, b.position.col as usize);
            set(P_BOMB_BLAST, r, c, b.blast_strength as f32 / STAT_SCALE);
            set(P_BOMB_LIFE, r, c, b.life as f32 / DEFAULT_BOMB_LIFE as f32);
            for d in 0..4 {
                set(P_BOMB_MOVING_UP + d, r, c, 0.0);
            }
            if let Some(m) = b.moving {
                if m.is_move() {
                    let d = (m.id() - Action::Up.id()) as usize;
                    set(P_BOMB_MOVING_UP + d, r, c, 1.0);
                }
            }
        }
    }

    /// Writes [`SCALARS`] (and for an egocentric layout [`EGO_SCALARS`]) of `obs` into `s`,
    /// the row's zeroed values from [`Layout::scalar_base`] on.
    #[inline]
    fn write_scalars(self, obs: &Observation, s: &mut [f32]) {
        s[0] = obs.ammo as f32 / STAT_SCALE;
        s[1] = obs.blast_strength as f32 / STAT_SCALE;
        s[2] = obs.can_kick as u8 as f32;
        s[3] = obs.step_count as f32 / MAX_STEPS;
        s[4] =
            (obs.teammate.agent_seat().is_some() && obs.alive.contains(&obs.teammate)) as u8 as f32;
        let (mut enemies, mut alive) = (0u8, 0u8);
        for e in obs.enemies.iter().filter(|e| e.agent_seat().is_some()) {
            enemies += 1;
            alive += obs.alive.contains(e) as u8;
        }
        s[5] = if enemies == 0 {
            0.0
        } else {
            alive as f32 / enemies as f32
        };
        s[6 + match obs.game_type {
            GameType::Ffa => 0,
            // The radio game is the Team game (its messages are not features).
            GameType::Team | GameType::TeamRadio => 1,
            GameType::OneVsOne => 2,
        }] = 1.0;
        if self.egocentric() {
            let last = (obs.board.size() as usize).saturating_sub(1).max(1) as f32;
            s[NUM_SCALARS] = obs.position.row as f32 / last;
            s[NUM_SCALARS + 1] = obs.position.col as f32 / last;
        }
    }
}

/// Writes the [`MEMORY_SCALARS`] of each enemy of `obs` as `memory` last saw it into
/// `slots` (zeroed; [`MEMORY_SLOTS`] slots): slots of enemies never seen stay 0.
#[inline]
fn write_memory(obs: &Observation, memory: &Memory, slots: &mut [f32]) {
    let (r0, c0) = (obs.position.row as f32, obs.position.col as f32);
    for (e, slot) in obs
        .enemies
        .iter()
        .zip(slots.chunks_exact_mut(MEMORY_SCALARS.len()))
    {
        let Some(seen) = e.agent_seat().and_then(|seat| memory.last_seen(seat)) else {
            continue;
        };
        let age = obs.step_count.saturating_sub(seen.step) as f32;
        slot[0] = 1.0;
        slot[1] = (seen.position.row as f32 - r0) / STAT_SCALE;
        slot[2] = (seen.position.col as f32 - c0) / STAT_SCALE;
        slot[3] = (age / MEMORY_AGE_SCALE).min(1.0);
    }
}

/// The teammate's words as one-hot blocks into `out` ([`MESSAGE_VALUES`], zeroed): nothing
/// for silence, which the reference cannot tell from a sent `[0, 0]`.
fn write_message(obs: &Observation, out: &mut [f32]) {
    let Some(words) = obs.message.filter(|m| *m != [0; RADIO_NUM_WORDS]) else {
        return;
    };
    let vocab = RADIO_VOCAB_SIZE as usize;
    for (i, &w) in words.iter().enumerate() {
        // The engine holds any byte a Python caller sent; only the vocabulary is encoded.
        if (w as usize) < vocab {
            out[i * vocab + w as usize] = 1.0;
        }
    }
}

/// Writes the [`Layout::Board`] features of `obs` into `out`, which must hold exactly
/// [`NUM_FEATURES`] values (every value is overwritten). Allocates nothing.
///
/// # Panics
/// When `out.len() != NUM_FEATURES`.
pub fn featurize(obs: &Observation, out: &mut [f32]) {
    Layout::Board.featurize(obs, out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rules::config::Config;
    use rules::observation::{ObsBomb, ObsFlame};
    use rules::position::Position;
    use rules::{Game, State, ALL_ACTIONS};

    fn plane<'a>(out: &'a [f32], name: &str) -> &'a [f32] {
        let p = plane_index(name).unwrap();
        &out[p * PLANE_CELLS..(p + 1) * PLANE_CELLS]
    }

    fn at(out: &[f32], name: &str, row: usize, col: usize) -> f32 {
        plane(out, name)[row * PLANE_SIDE + col]
    }

    fn scalar(out: &[f32], name: &str) -> f32 {
        out[scalar_offset(name).unwrap()]
    }

    /// Observations along a random game of `config`.
    fn random_game(config: Config, seed: u64) -> Vec<Observation> {
        let game = Game::new(config).unwrap();
        let mut state: State = game.new_initial_state(seed);
        let mut rng = rand::rngs::SmallRng::seed_from_u64(seed);
        let mut out = Vec::new();
        for _ in 0..200 {
            for seat in 0..game.num_agents() {
                if state.agents[seat].alive {
                    out.push(state.observation(seat));
                }
            }
            let mut actions = [Action::Stop; 4];
            for a in actions.iter_mut() {
                *a = ALL_ACTIONS[rng.random_range(0..6)];
            }
            if state.step(&actions).done {
                break;
            }
        }
        out
    }

    #[test]
    fn sizes_and_names_agree() {
        assert_eq!(NUM_FEATURES, 20 * 121 + 9);
        assert_eq!(plane_index("self"), Some(P_SELF));
        assert_eq!(plane_index("bomb_moving_up"), Some(P_BOMB_MOVING_UP));
        assert_eq!(plane_index("on_board"), Some(P_ON_BOARD));
        assert_eq!(scalar_offset("ammo"), Some(SCALAR_BASE));
        assert_eq!(PLANES[Item::Kick as usize], "kick");
        assert_eq!(PLANES[Item::Fog as usize], "fog");
    }

    #[test]
    fn every_cell_of_the_board_is_exactly_one_thing_and_padding_is_zero() {
        let mut out = vec![f32::NAN; NUM_FEATURES];
        for config in [Config::team(), Config::ffa(), Config::one_vs_one()] {
            let size = config.board_size as usize;
            for obs in random_game(config, 7) {
                featurize(&obs, &mut out);
                assert!(out.iter().all(|v| v.is_finite() && (0.0..=1.0).contains(v)));
                for row in 0..PLANE_SIDE {
                    for col in 0..PLANE_SIDE {
                        let onehot: f32 = CELL_PLANES
                            .map(|p| out[p * PLANE_CELLS + row * PLANE_SIDE + col])
                            .sum();
                        let inside = row < size && col < size;
                        assert_eq!(onehot, inside as u8 as f32, "cell ({row}, {col})");
                        assert_eq!(at(&out, "on_board", row, col), inside as u8 as f32);
                        if !inside {
                            for p in 0..NUM_PLANES {
                                assert_eq!(out[p * PLANE_CELLS + row * PLANE_SIDE + col], 0.0);
                            }
                        }
                    }
                }
                let p = obs.position;
                assert_eq!(at(&out, "self", p.row as usize, p.col as usize), 1.0);
                assert_eq!(plane(&out, "self").iter().sum::<f32>(), 1.0);
            }
        }
    }

    /// What lets a first layer fold `on_board` into the cell planes: in every layout and
    /// window, `on_board` is their sum on every cell.
    #[test]
    fn on_board_is_the_sum_of_the_cell_planes_in_every_layout() {
        for layout in [
            Layout::Board,
            Layout::Egocentric,
            Layout::EgocentricMemoryBombers,
        ] {
            let mut out = vec![f32::NAN; layout.row_len()];
            let cells = layout.plane_inputs(ON_BOARD_PLANE).len();
            for config in [Config::team(), Config::ffa(), Config::one_vs_one()] {
                let mut off_board = 0;
                for obs in random_game(config, 11) {
                    layout.featurize(&obs, &mut out);
                    for cell in 0..cells {
                        let sum: f32 = CELL_PLANES
                            .map(|p| out[layout.plane_inputs(p).start + cell])
                            .sum();
                        let on = out[layout.plane_inputs(ON_BOARD_PLANE).start + cell];
                        assert_eq!(sum, on, "{layout:?} cell {cell}");
                        off_board += (on == 0.0) as usize;
                    }
                }
                // The windows reach off the board, so both cases are checked.
                assert!(layout == Layout::Board || off_board > 0, "{layout:?}");
            }
        }
    }

    #[test]
    fn agents_are_seen_from_the_observer_side() {
        let game = Game::new(Config::team()).unwrap();
        let mut state = game.new_initial_state(3);
        // Make the game fully observable for this check: every agent in view.
        state.rules.partially_observable = false;
        let mut out = vec![0.0; NUM_FEATURES];
        for seat in 0..4 {
            let obs = state.observation(seat);
            featurize(&obs, &mut out);
            let pos = |s: usize| state.agents[s].position;
            let mate = (seat + 2) % 4;
            let p = pos(seat);
            assert_eq!(at(&out, "self", p.row as usize, p.col as usize), 1.0);
            let p = pos(mate);
            assert_eq!(at(&out, "teammate", p.row as usize, p.col as usize), 1.0);
            for e in [(seat + 1) % 4, (seat + 3) % 4] {
                let p = pos(e);
                assert_eq!(at(&out, "enemies", p.row as usize, p.col as usize), 1.0);
            }
            assert_eq!(plane(&out, "enemies").iter().sum::<f32>(), 2.0);
            assert_eq!(plane(&out, "teammate").iter().sum::<f32>(), 1.0);
            assert_eq!(scalar(&out, "teammate_alive"), 1.0);
            assert_eq!(scalar(&out, "enemies_alive"), 1.0);
            assert_eq!(scalar(&out, "game_type_team"), 1.0);
            assert_eq!(scalar(&out, "game_type_ffa"), 0.0);
        }
    }

    #[test]
    fn bombs_flames_and_scalars() {
        let game = Game::new(Config::ffa()).unwrap();
        let mut obs = game.new_initial_state(5).observation(1);
        obs.bombs.clear();
        obs.flames.clear();
        obs.bombs.push(ObsBomb {
            position: Position::new(2, 3),
            blast_strength: 4,
            life: 9,
            moving: Some(Action::Left),
        });
        obs.bombs.push(ObsBomb {
            position: Position::new(5, 5),
            blast_strength: 2,
            life: 3,
            moving: None,
        });
        obs.flames.push(ObsFlame {
            position: Position::new(7, 1),
            life: 3,
        });
        obs.ammo = 3;
        obs.blast_strength = 5;
        obs.can_kick = true;
        obs.step_count = 200;
        obs.alive.retain(|a| *a != Item::Agent3);
        let mut out = vec![0.0; NUM_FEATURES];
        featurize(&obs, &mut out);
        assert_eq!(at(&out, "bomb_blast_strength", 2, 3), 0.4);
        assert_eq!(at(&out, "bomb_life", 2, 3), 1.0);
        assert_eq!(at(&out, "bomb_moving_left", 2, 3), 1.0);
        assert_eq!(at(&out, "bomb_moving_right", 2, 3), 0.0);
        assert_eq!(at(&out, "bomb_blast_strength", 5, 5), 0.2);
        assert_eq!(at(&out, "bomb_life", 5, 5), 3.0 / 9.0);
        assert_eq!(plane(&out, "bomb_moving_up").iter().sum::<f32>(), 0.0);
        assert_eq!(at(&out, "flame_life", 7, 1), 1.0);
        assert_eq!(plane(&out, "flame_life").iter().sum::<f32>(), 1.0);
        assert_eq!(scalar(&out, "ammo"), 0.3);
        assert_eq!(scalar(&out, "blast_strength"), 0.5);
        assert_eq!(scalar(&out, "can_kick"), 1.0);
        assert_eq!(scalar(&out, "step_fraction"), 0.25);
        assert_eq!(scalar(&out, "teammate_alive"), 0.0);
        assert_eq!(scalar(&out, "enemies_alive"), 2.0 / 3.0);
        assert_eq!(scalar(&out, "game_type_ffa"), 1.0);
        assert_eq!(scalar(&out, "game_type_team"), 0.0);
    }

    #[test]
    fn fog_is_its_own_plane() {
        let game = Game::new(Config::team()).unwrap();
        let obs = game.new_initial_state(9).observation(0);
        let mut out = vec![0.0; NUM_FEATURES];
        featurize(&obs, &mut out);
        let fogged = obs
            .board
            .cells()
            .iter()
            .filter(|&&c| c == Item::Fog as u8)
            .count();
        assert!(fogged > 0);
        assert_eq!(plane(&out, "fog").iter().sum::<f32>(), fogged as f32);
    }

    #[test]
    fn the_egocentric_window_is_the_board_around_the_observer() {
        let ego = Layout::Egocentric;
        assert_eq!(ego.row_len(), 20 * 81 + 11);
        assert_eq!(Layout::Board.row_len(), NUM_FEATURES);
        let mut board = vec![0.0; NUM_FEATURES];
        let mut window = vec![f32::NAN; ego.row_len()];
        for config in [Config::team(), Config::ffa(), Config::one_vs_one()] {
            let size = config.board_size as isize;
            for obs in random_game(config, 11) {
                featurize(&obs, &mut board);
                ego.featurize(&obs, &mut window);
                let (r0, c0) = (obs.position.row as isize, obs.position.col as isize);
                let center = EGO_RADIUS;
                assert_eq!(window[ego.plane_offset(P_SELF, center, center)], 1.0);
                for wr in 0..EGO_SIDE {
                    for wc in 0..EGO_SIDE {
                        let r = r0 + wr as isize - EGO_RADIUS as isize;
                        let c = c0 + wc as isize - EGO_RADIUS as isize;
                        let inside = (0..size).contains(&r) && (0..size).contains(&c);
                        for p in 0..NUM_PLANES {
                            let got = window[ego.plane_offset(p, wr, wc)];
                            let want = if inside {
                                board[Layout::Board.plane_offset(p, r as usize, c as usize)]
                            } else {
                                0.0
                            };
                            assert_eq!(got, want, "plane {} at window ({wr}, {wc})", PLANES[p]);
                        }
                    }
                }
                let (b, e) = (SCALAR_BASE, ego.scalar_base());
                assert_eq!(board[b..], window[e..e + NUM_SCALARS]);
                let last = (size - 1) as f32;
                assert_eq!(window[e + NUM_SCALARS], r0 as f32 / last);
                assert_eq!(window[e + NUM_SCALARS + 1], c0 as f32 / last);
            }
        }
    }

    #[test]
    fn the_memory_layout_adds_where_each_enemy_was_last_seen() {
        let mem = Layout::EgocentricMemory;
        let ego = Layout::Egocentric;
        assert_eq!(mem.row_len(), ego.row_len() + 12);
        let game = Game::new(Config::team()).unwrap();
        let mut rng = rand::rngs::SmallRng::seed_from_u64(4);
        let (mut in_view, mut out_of_view) = (0, 0);
        for seed in 0..6 {
            let mut state: State = game.new_initial_state(seed);
            let mut memory = Memory::new();
            // Seat 0's own record of its sightings: (row, col, step) per enemy slot.
            let mut last: [Option<(u8, u8, u32)>; 2] = [None; 2];
            let (mut row, mut plain) = (vec![f32::NAN; mem.row_len()], vec![0.0; ego.row_len()]);
            while state.agents[0].alive {
                let obs = state.observation(0);
                mem.featurize_remembering(&obs, &mut memory, &mut row);
                ego.featurize(&obs, &mut plain);
                assert_eq!(
                    row[..ego.row_len()],
                    plain[..],
                    "the egocentric part is unchanged"
                );
                // A team game's list ends with the AgentDummy, whose slot stays zero.
                for (k, e) in obs.enemies.iter().take(2).enumerate() {
                    let seat = e.agent_seat().unwrap();
                    let p = state.agents[seat].position;
                    if !state.agents[seat].alive {
                        last[k] = None;
                    } else if obs.board.get(p) == *e {
                        last[k] = Some((p.row, p.col, obs.step_count));
                        in_view += 1;
                    } else if last[k].is_some() {
                        out_of_view += 1;
                    }
                    let slot = &row[ego.row_len() + 4 * k..ego.row_len() + 4 * k + 4];
                    let want = match last[k] {
                        None => [0.0; 4],
                        Some((r, c, step)) => [
                            1.0,
                            (r as f32 - obs.position.row as f32) / 10.0,
                            (c as f32 - obs.position.col as f32) / 10.0,
                            ((obs.step_count - step) as f32 / MEMORY_AGE_SCALE).min(1.0),
                        ],
                    };
                    assert_eq!(
                        slot, want,
                        "seed {seed}, step {}, enemy {k}",
                        obs.step_count
                    );
                }
                assert_eq!(
                    row[ego.row_len() + 8..],
                    [0.0; 4],
                    "no third enemy in a team game"
                );
                let mut actions = [Action::Stop; 4];
                for a in &mut actions {
                    *a = ALL_ACTIONS[rng.random_range(0..ALL_ACTIONS.len())];
                }
                if state.step(&actions).done {
                    break;
                }
            }
        }
        assert!(
            in_view > 0 && out_of_view > 0,
            "{in_view} sightings, {out_of_view} remembered"
        );
        // Without a memory, only what is in view now.
        let obs = game.new_initial_state(0).observation(0);
        let mut row = vec![0.0; mem.row_len()];
        mem.featurize(&obs, &mut row);
        assert_eq!(
            row[ego.row_len()..],
            [0.0; 12],
            "no enemy in view at the start"
        );
    }

    #[test]
    fn the_bombers_layout_ends_with_whether_an_enemy_was_seen_laying_a_bomb() {
        let bombers = Layout::EgocentricMemoryBombers;
        let mem = Layout::EgocentricMemory;
        assert_eq!(bombers.row_len(), mem.row_len() + 1);
        assert!(bombers.extends(mem) && bombers.extends(Layout::Egocentric));
        assert!(!mem.extends(bombers) && !bombers.extends(Layout::Board));
        let game = Game::new(Config::team()).unwrap();
        let mut rng = rand::rngs::SmallRng::seed_from_u64(8);
        let (mut games_set, mut steps_unset) = (0, 0);
        for seed in 0..8 {
            let mut state: State = game.new_initial_state(seed);
            let (mut m1, mut m2) = (Memory::new(), Memory::new());
            let mut row = vec![f32::NAN; bombers.row_len()];
            let mut plain = vec![f32::NAN; mem.row_len()];
            // Seat 0's own count, from the true state: an enemy alive on a bomb it laid,
            // on a cell seat 0 sees.
            let mut seen_bombing = false;
            loop {
                let obs = state.observation(0);
                for seat in [1, 3] {
                    let a = state.agents[seat];
                    let on_own_bomb = state
                        .bombs
                        .iter()
                        .any(|b| b.position == a.position && b.bomber as usize == seat);
                    if a.alive && on_own_bomb && obs.board.get(a.position) == Item::agent(seat) {
                        seen_bombing = true;
                    }
                }
                bombers.featurize_remembering(&obs, &mut m1, &mut row);
                mem.featurize_remembering(&obs, &mut m2, &mut plain);
                assert_eq!(
                    row[..mem.row_len()],
                    plain[..],
                    "the memory row is unchanged"
                );
                let want = seen_bombing as u8 as f32;
                assert_eq!(
                    row[mem.row_len()],
                    want,
                    "seed {seed}, step {}",
                    obs.step_count
                );
                steps_unset += (!seen_bombing) as usize;
                let mut actions = [Action::Stop; 4];
                for a in &mut actions {
                    *a = ALL_ACTIONS[rng.random_range(0..ALL_ACTIONS.len())];
                }
                // Enemies that never bomb are never taken for bombers.
                if seed % 2 == 1 && actions[1] == Action::Bomb {
                    actions[1] = Action::Stop;
                }
                if seed % 2 == 1 && actions[3] == Action::Bomb {
                    actions[3] = Action::Stop;
                }
                if state.step(&actions).done || !state.agents[0].alive {
                    break;
                }
            }
            if seed % 2 == 1 {
                assert!(!seen_bombing, "seed {seed}: the enemies never bombed");
            }
            games_set += seen_bombing as usize;
        }
        assert!(
            games_set > 0 && steps_unset > 0,
            "{games_set} games, {steps_unset} steps"
        );
    }

    #[test]
    fn the_message_layout_ends_with_the_teammates_words() {
        let game = Game::new(Config::radio()).unwrap();
        let mut state = game.new_initial_state(4);
        state.send(&[Some([3, 7]), Some([1, 1]), None, Some([0, 0])]);
        state.step(&[Action::Stop; 4]);
        let layout = Layout::EgocentricMemoryMessage;
        let n = layout.row_len();
        assert_eq!(n, Layout::EgocentricMemory.row_len() + 16);
        let row = |seat: usize| {
            let mut row = vec![9.0; n];
            layout.featurize(&state.observation(seat), &mut row);
            row
        };
        // Seat 2 hears seat 0's [3, 7]: word 3 of the first block, word 7 of the second.
        let heard = row(2);
        let mut want = [0.0; 16];
        want[3] = 1.0;
        want[8 + 7] = 1.0;
        assert_eq!(heard[n - 16..], want);
        let mut memory_row = vec![0.0; Layout::EgocentricMemory.row_len()];
        Layout::EgocentricMemory.featurize(&state.observation(2), &mut memory_row);
        assert_eq!(
            heard[..n - 16],
            memory_row[..],
            "the rest is egocentric_memory"
        );
        // Seat 0 hears seat 2's silence, seat 1 seat 3's [0, 0]: nothing either way.
        assert_eq!(row(0)[n - 16..], [0.0; 16]);
        assert_eq!(row(1)[n - 16..], [0.0; 16]);
        // Seat 3 hears [1, 1].
        let mut want = [0.0; 16];
        want[1] = 1.0;
        want[9] = 1.0;
        assert_eq!(row(3)[n - 16..], want);
    }

    #[test]
    fn layouts_are_named_for_the_metadata() {
        for l in Layout::ALL {
            assert_eq!(Layout::from_name(l.name()), Ok(l));
        }
        let err = Layout::from_name("rotated").unwrap_err();
        assert!(
            err.contains("rotated") && err.contains("egocentric"),
            "{err}"
        );
        assert_eq!(Layout::default(), Layout::Board, "files without the key");
    }

    #[test]
    fn a_buffer_is_fully_overwritten() {
        let obs = Game::new(Config::one_vs_one())
            .unwrap()
            .new_initial_state(1)
            .observation(0);
        let mut a = vec![0.0; NUM_FEATURES];
        let mut b = vec![7.0; NUM_FEATURES];
        featurize(&obs, &mut a);
        featurize(&obs, &mut b);
        assert_eq!(a, b);
    }

    #[test]
    #[should_panic(expected = "a board row has 2429")]
    fn a_wrong_buffer_length_is_refused() {
        let obs = Observation::empty(11);
        featurize(&obs, &mut [0.0; 10]);
    }
}
