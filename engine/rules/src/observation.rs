//! What each agent sees (`ForwardModel.get_observations`): a compact value built every step
//! without allocating, and the reference's dense per-cell arrays, made only on demand.

use crate::action::Action;
use crate::board::{Board, BOARD_BYTES, STANDARD_BYTES};
use crate::config::{
    GameType, AGENT_VIEW_SIZE, GAME_ENV_V0, GAME_ENV_V2, MAX_AGENTS, MAX_BOARD_SIZE, MAX_CELLS,
};
use crate::item::Item;
use crate::position::Position;
use crate::state::{Message, State, MAX_BOMBS, MAX_FLAMES};
use arrayvec::ArrayVec;
use std::borrow::Cow;

/// A bomb as an observation shows it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ObsBomb {
    pub position: Position,
    pub blast_strength: u8,
    /// The state's life: 1..=9 in play, 0 or below for a loaded bomb that only flames set
    /// off (see [`Bomb::life`](crate::state::Bomb::life)).
    pub life: i16,
    pub moving: Option<Action>,
}

/// A flame as an observation shows it: `life` is the state's life plus one (3, 2, 1), as
/// the reference writes `flame_life` (a loaded flame's can be more, or 0 and below).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ObsFlame {
    pub position: Position,
    pub life: i16,
}

/// One agent's observation: the reference's dict, with bombs and flames as lists of what is
/// in view rather than per-cell arrays.
///
/// Lists keep the state's order and may name a cell twice (two flames can burn on one
/// cell); the per-cell arrays of [`DenseObservation`] keep the later entry, as the
/// reference's arrays do.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Observation {
    pub game_type: GameType,
    /// The env's module path, `pommerman.envs.v0:Pomme` for every game played here.
    pub game_env: Cow<'static, str>,
    pub step_count: u32,
    /// The board with cells out of view set to `Fog` when partially observable.
    pub board: Board,
    pub bombs: ArrayVec<ObsBomb, MAX_BOMBS>,
    pub flames: ArrayVec<ObsFlame, MAX_FLAMES>,
    /// Agent items of the agents alive, in seat order.
    pub alive: ArrayVec<Item, MAX_AGENTS>,
    pub position: Position,
    pub ammo: u8,
    pub blast_strength: u8,
    pub can_kick: bool,
    pub teammate: Item,
    pub enemies: ArrayVec<Item, 3>,
    /// In radio games, what the teammate sent with its last action (the reference's
    /// `message`); `None` in the other games, whose observations have no such key.
    pub message: Option<Message>,
}

impl Observation {
    /// An empty observation to fill with [`State::observe_into`].
    pub fn empty(board_size: u8) -> Observation {
        Observation {
            game_type: GameType::Team,
            game_env: Cow::Borrowed(GAME_ENV_V0),
            step_count: 0,
            board: Board::new(board_size),
            bombs: ArrayVec::new(),
            flames: ArrayVec::new(),
            alive: ArrayVec::new(),
            position: Position::default(),
            ammo: 0,
            blast_strength: 0,
            can_kick: false,
            teammate: Item::AgentDummy,
            enemies: ArrayVec::new(),
            message: None,
        }
    }

    /// The observer's seat: the one agent that is neither teammate nor enemy.
    pub fn seat(&self) -> usize {
        let n = self.game_type.num_agents();
        (0..n)
            .find(|&s| {
                let item = Item::agent(s);
                item != self.teammate && !self.enemies.contains(&item)
            })
            .unwrap_or(0)
    }

    /// The reference's per-cell arrays for this observation.
    pub fn to_dense(&self) -> DenseObservation {
        let mut d = DenseObservation {
            size: self.board.size(),
            bomb_blast_strength: [0; MAX_CELLS],
            bomb_life: [0; MAX_CELLS],
            bomb_moving_direction: [0; MAX_CELLS],
            flame_life: [0; MAX_CELLS],
        };
        self.scatter_maps(
            |i, strength, life, moving| {
                d.bomb_blast_strength[i] = strength;
                d.bomb_life[i] = life;
                d.bomb_moving_direction[i] = moving;
            },
            |i, life| d.flame_life[i] = life,
        );
        d
    }

    /// The non-zero cells of the reference's per-cell maps, in the order it fills them
    /// (a later entry on a cell wins): `bomb(cell, blast_strength, life, moving
    /// direction id)` per bomb in view, then `flame(cell, flame_life)` per flame. For
    /// writers of the maps in other forms (the Python package's float64 arrays).
    pub fn scatter_maps(
        &self,
        mut bomb: impl FnMut(usize, u8, i16, u8),
        mut flame: impl FnMut(usize, i16),
    ) {
        for b in &self.bombs {
            let moving = b.moving.map_or(0, Action::id);
            bomb(
                self.board.index(b.position),
                b.blast_strength,
                b.life,
                moving,
            );
        }
        for f in &self.flames {
            flame(self.board.index(f.position), f.life);
        }
    }
}

/// The per-cell bomb and flame arrays of the reference's observation dict (row-major; the
/// reference holds them as floats, all whole numbers).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DenseObservation {
    pub size: u8,
    pub bomb_blast_strength: [u8; MAX_CELLS],
    pub bomb_life: [i16; MAX_CELLS],
    pub bomb_moving_direction: [u8; MAX_CELLS],
    pub flame_life: [i16; MAX_CELLS],
}

impl State {
    /// The observation of `seat` after the last step.
    pub fn observation(&self, seat: usize) -> Observation {
        let mut obs = Observation::empty(self.board.size());
        self.observe_into(seat, &mut obs);
        obs
    }

    /// Fills `obs` with the observation of `seat`, reusing its storage (no allocation).
    pub fn observe_into(&self, seat: usize, obs: &mut Observation) {
        let agent = &self.agents[seat];
        let rules = &self.rules;
        obs.game_type = rules.game_type;
        let env = if rules.game_type.has_radio() {
            GAME_ENV_V2
        } else {
            GAME_ENV_V0
        };
        // By address: the observation usually holds this very string already.
        if !matches!(obs.game_env, Cow::Borrowed(held) if std::ptr::eq(held, env)) {
            obs.game_env = Cow::Borrowed(env);
        }
        obs.message = rules.game_type.has_radio().then(|| {
            // The teammate is seat (seat + 2) % 4, its item Agent0 + that seat.
            self.radio[(seat + 2) % MAX_AGENTS]
        });
        obs.step_count = self.step_count;
        obs.position = agent.position;
        obs.ammo = agent.ammo;
        obs.blast_strength = agent.blast_strength;
        obs.can_kick = agent.can_kick;
        obs.teammate = self.teammate(seat);
        obs.enemies = self.enemies(seat);
        // Lists are filled without a branch per entry (whether an agent is alive, or a
        // bomb or flame in view, is what is hard to predict): each entry is pushed, then
        // kept or dropped by the length.
        obs.alive.clear();
        for (s, a) in self.agents().iter().enumerate() {
            let len = obs.alive.len();
            obs.alive.push(Item::agent(s));
            obs.alive.truncate(len + a.alive as usize);
        }
        let (fogged, v) = (rules.partially_observable, rules.view_size);
        if fogged {
            fog_into(&self.board, &mut obs.board, agent.position, v);
        } else {
            obs.board.copy_from(&self.board);
        }
        let me = agent.position;
        let visible =
            |p: Position| !fogged | ((me.row.abs_diff(p.row) <= v) & (me.col.abs_diff(p.col) <= v));
        obs.bombs.clear();
        for b in &self.bombs {
            let len = obs.bombs.len();
            obs.bombs.push(ObsBomb {
                position: b.position,
                blast_strength: b.blast_strength,
                life: b.life,
                moving: b.moving,
            });
            obs.bombs.truncate(len + visible(b.position) as usize);
        }
        obs.flames.clear();
        for f in &self.flames {
            let len = obs.flames.len();
            obs.flames.push(ObsFlame {
                position: f.position,
                // The reader keeps loaded lives below i16::MAX.
                life: f.life + 1,
            });
            obs.flames.truncate(len + visible(f.position) as usize);
        }
    }

    /// The observations of every seat in play, into `out[..num_agents]`.
    pub fn observe_all(&self, out: &mut [Observation]) {
        for (seat, obs) in out.iter_mut().enumerate().take(self.num_agents as usize) {
            self.observe_into(seat, obs);
        }
    }
}

/// Row and column of every cell index, per board size (`COORDS[size][0][i]` is the row of
/// cell `i`), so that fogging needs no division.
static COORDS: [[[u8; BOARD_BYTES]; 2]; MAX_BOARD_SIZE + 1] = {
    let mut t = [[[u8::MAX; BOARD_BYTES]; 2]; MAX_BOARD_SIZE + 1];
    let mut size = 1;
    while size <= MAX_BOARD_SIZE {
        let mut i = 0;
        while i < size * size {
            t[size][0][i] = (i / size) as u8;
            t[size][1][i] = (i % size) as u8;
            i += 1;
        }
        size += 1;
    }
    t
};

/// Copies `src` into `dst` with every cell farther than `view` (in either axis) from
/// `center` set to `Fog`.
fn fog_into(src: &Board, dst: &mut Board, center: Position, view: u8) {
    let size = src.size();
    if dst.size() != size {
        *dst = Board::new(size);
    }
    let r0 = center.row.saturating_sub(view);
    let c0 = center.col.saturating_sub(view);
    let r_span = center.row.saturating_add(view) - r0;
    let c_span = center.col.saturating_add(view) - c0;
    let [rows, cols] = &COORDS[size as usize];
    let window = Window {
        r0,
        c0,
        r_span,
        c_span,
    };
    let (src, dst) = (src.raw(), dst.raw_mut());
    if size as usize == STANDARD_SIZE && view == AGENT_VIEW_SIZE {
        // Every game's board and view: the cells in view are those of two table rows.
        let rows = &STANDARD_VIEW[0][center.row as usize];
        let cols = &STANDARD_VIEW[1][center.col as usize];
        let fog = Item::Fog as u8;
        for i in 0..STANDARD_BYTES {
            let keep = rows[i] & cols[i];
            dst[i] = (src[i] & keep) | (fog & !keep);
        }
        return;
    }
    // Over a whole fixed-length prefix of the arrays, branch-free, so that it vectorizes:
    // the bytes of boards up to 11x11, or all of them.
    if (size as usize) * (size as usize) <= STANDARD_BYTES {
        fog_cells::<STANDARD_BYTES>(src, dst, rows, cols, window);
    } else {
        fog_cells::<BOARD_BYTES>(src, dst, rows, cols, window);
    }
}

/// The side of every configured game's board.
const STANDARD_SIZE: usize = 11;
const _: () = assert!(STANDARD_SIZE * STANDARD_SIZE <= STANDARD_BYTES);

/// On the standard board with the standard view: `STANDARD_VIEW[0][r][i]` is all ones
/// when cell `i` lies within [`AGENT_VIEW_SIZE`] rows of row `r`, else 0;
/// `STANDARD_VIEW[1][c][i]` the same for columns (cells past the board: 0).
static STANDARD_VIEW: [[[u8; STANDARD_BYTES]; STANDARD_SIZE]; 2] = {
    let mut t = [[[0; STANDARD_BYTES]; STANDARD_SIZE]; 2];
    let v = AGENT_VIEW_SIZE as usize;
    let mut center = 0;
    while center < STANDARD_SIZE {
        let mut i = 0;
        while i < STANDARD_SIZE * STANDARD_SIZE {
            let (row, col) = (i / STANDARD_SIZE, i % STANDARD_SIZE);
            if row.abs_diff(center) <= v {
                t[0][center][i] = u8::MAX;
            }
            if col.abs_diff(center) <= v {
                t[1][center][i] = u8::MAX;
            }
            i += 1;
        }
        center += 1;
    }
    t
};

/// The cells an agent sees: rows `r0..=r0 + r_span`, columns `c0..=c0 + c_span`.
#[derive(Clone, Copy)]
struct Window {
    r0: u8,
    c0: u8,
    r_span: u8,
    c_span: u8,
}

/// [`fog_into`] over the first `N` bytes; cells past the board have row 255 and come out
/// as fog, which nothing reads.
#[inline(always)]
fn fog_cells<const N: usize>(
    src: &[u8; BOARD_BYTES],
    dst: &mut [u8; BOARD_BYTES],
    rows: &[u8; BOARD_BYTES],
    cols: &[u8; BOARD_BYTES],
    w: Window,
) {
    let fog = Item::Fog as u8;
    let (src, dst, rows, cols) = (&src[..N], &mut dst[..N], &rows[..N], &cols[..N]);
    for i in 0..N {
        let inside = ((rows[i].wrapping_sub(w.r0) <= w.r_span)
            & (cols[i].wrapping_sub(w.c0) <= w.c_span)) as u8;
        let keep = 0u8.wrapping_sub(inside);
        dst[i] = (src[i] & keep) | (fog & !keep);
    }
}
