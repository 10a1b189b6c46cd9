//! New games: boards with the reference's properties (`utility.make_board`, `make_items`,
//! `Pomme.reset`). The walls are laid by our own RNG, so boards are not the reference's,
//! but they have its shape: symmetric about the main diagonal, the same wall counts, agents
//! in their corners with cleared passages and wooden corridors between them, items only
//! under wood, and passages reachable.
//!
//! This is the fast generator, for training and play ([`BoardTemplate`], behind
//! [`crate::Game::new_initial_state`]). The reference's own board for a seed, the one
//! `random.seed(N); env.reset()` gives, comes from [`reference`]
//! ([`crate::Game::reference_initial_state`]).

pub mod reference;

use crate::board::Board;
use crate::config::{Config, MAX_CELLS};
use crate::item::Item;
use crate::position::Position;
use crate::state::{Agent, HiddenItem, State};
use arrayvec::ArrayVec;
use rand::Rng;

/// The starting corner of each seat: Agent0 top left, Agent1 bottom left, Agent2 bottom
/// right, Agent3 top right; with two agents, top left and bottom right.
pub fn start_positions(size: u8, num_agents: usize) -> ArrayVec<Position, 4> {
    let far = size - 2;
    let mut out = ArrayVec::new();
    if num_agents == 2 {
        out.extend([Position::new(1, 1), Position::new(far, far)]);
    } else {
        out.extend([
            Position::new(1, 1),
            Position::new(far, 1),
            Position::new(far, far),
            Position::new(1, far),
        ]);
    }
    out
}

/// What every board of one config shares: the agents, the wooden corridors, and the cells
/// where walls may go (one per mirrored pair, the upper triangle), computed once.
#[derive(Clone, Debug)]
pub struct BoardTemplate {
    base: Board,
    /// Upper-triangle cells (row < col) free for walls, each with its mirror, as board
    /// indices.
    pairs: ArrayVec<[u8; 2], MAX_CELLS>,
    /// Wood walls still to lay after the corridors.
    wood_left: u16,
    num_rigid: u16,
    starts: ArrayVec<Position, 4>,
    /// Bit sets over cells: the corridors' wood, the agents, one agent, every cell, and the
    /// cells off the first and last column (for flood fills).
    base_wood: u128,
    agents: u128,
    start_bit: u128,
    all: u128,
    not_first_col: u128,
    not_last_col: u128,
}

impl BoardTemplate {
    /// The template of `config`'s boards (`make` inside `utility.make_board`, up to the
    /// random walls).
    pub fn new(config: &Config) -> BoardTemplate {
        let size = config.board_size;
        let n = config.num_agents();
        let starts = start_positions(size, n);
        let mut base = Board::new(size);
        let mut excluded = [false; MAX_CELLS];
        let mut exclude = |p: Position| {
            excluded[base_index(size, p)] = true;
            excluded[base_index(size, Position::new(p.col, p.row))] = true;
        };
        for (seat, &p) in starts.iter().enumerate() {
            base.set(p, Item::agent(seat));
            exclude(p);
        }
        // Breathing room beside each agent.
        for i in 2..4u8 {
            exclude(Position::new(1, i));
            exclude(Position::new(size - 2, size - i - 1));
            if n == 4 {
                exclude(Position::new(1, size - i - 1));
                exclude(Position::new(size - 2, i));
            }
        }
        // Wooden corridors guarantee a way to the other agents.
        let mut wood_left = config.num_wood;
        if n == 4 {
            for i in 4..size.saturating_sub(4) {
                for p in [
                    Position::new(1, i),
                    Position::new(size - i - 1, 1),
                    Position::new(size - 2, size - i - 1),
                    Position::new(size - i - 1, size - 2),
                ] {
                    base.set(p, Item::Wood);
                    exclude(p);
                }
                wood_left = wood_left.saturating_sub(4);
            }
        }
        let mut pairs = ArrayVec::new();
        for r in 0..size {
            for c in r + 1..size {
                let p = Position::new(r, c);
                if !excluded[base_index(size, p)] {
                    let mirror = Position::new(c, r);
                    pairs.push([base_index(size, p) as u8, base_index(size, mirror) as u8]);
                }
            }
        }
        let mut t = BoardTemplate {
            base,
            pairs,
            wood_left,
            num_rigid: config.num_rigid,
            starts: starts.clone(),
            base_wood: 0,
            agents: 0,
            start_bit: bit(size, starts[0]),
            all: 0,
            not_first_col: 0,
            not_last_col: 0,
        };
        for p in base.positions() {
            let b = bit(size, p);
            t.all |= b;
            match base.get(p) {
                Item::Wood => t.base_wood |= b,
                item if item.agent_seat().is_some() => t.agents |= b,
                _ => {}
            }
            if p.col > 0 {
                t.not_first_col |= b;
            }
            if p.col + 1 < size {
                t.not_last_col |= b;
            }
        }
        t
    }

    /// One attempt at a board: rigid walls, then wood, each laid on a random free cell and
    /// its mirror (a partial shuffle of the free pairs).
    fn lay(&self, rng: &mut impl Rng) -> Laid {
        let mut laid = Laid {
            board: self.base,
            rigid: 0,
            wood: self.base_wood,
        };
        // Copied whole (a derived clone pushes entry by entry).
        let mut free: ArrayVec<[u8; 2], MAX_CELLS> = ArrayVec::new();
        let _ = free.try_extend_from_slice(&self.pairs);
        let mut taken = 0;
        for (item, count) in [(Item::Rigid, self.num_rigid), (Item::Wood, self.wood_left)] {
            for _ in 0..count.div_ceil(2) {
                if taken == free.len() {
                    break;
                }
                let j = rng.random_range(taken..free.len());
                free.swap(taken, j);
                let [cell, mirror] = free[taken];
                taken += 1;
                let cells = laid.board.cells_mut();
                cells[cell as usize] = item as u8;
                cells[mirror as usize] = item as u8;
                let bits = (1u128 << cell) | (1u128 << mirror);
                match item {
                    Item::Rigid => laid.rigid |= bits,
                    _ => laid.wood |= bits,
                }
            }
        }
        laid
    }

    /// A board re-laid until it is acceptable, as the reference does, with its wood cells.
    fn make(&self, rng: &mut impl Rng) -> Laid {
        loop {
            let laid = self.lay(rng);
            if self.acceptable(&laid) {
                return laid;
            }
        }
    }

    /// A board re-laid until it is acceptable.
    pub fn make_board(&self, rng: &mut impl Rng) -> Board {
        self.make(rng).board
    }

    /// The reference's check (at most 4 passages cut off from the agents by rigid walls) and
    /// ours (every agent reachable from every other). Flood fill on bit sets.
    fn acceptable(&self, laid: &Laid) -> bool {
        let size = self.base.size() as u32;
        let open = self.all & !laid.rigid;
        let mut reached = self.start_bit;
        loop {
            let next = (reached
                | (reached & self.not_last_col) << 1
                | (reached & self.not_first_col) >> 1
                | reached << size
                | reached >> size)
                & open;
            if next == reached {
                break;
            }
            reached = next;
        }
        let passages = open & !laid.wood & !self.agents;
        (passages & !reached).count_ones() <= 4 && self.agents & !reached == 0
    }
}

/// A laid board with its walls as bit sets (bit `row * size + col`).
struct Laid {
    board: Board,
    rigid: u128,
    wood: u128,
}

const _: () = assert!(
    crate::config::MAX_GENERATED_BOARD_SIZE * crate::config::MAX_GENERATED_BOARD_SIZE <= 128,
    "boards are flood-filled as 128-bit sets"
);

fn bit(size: u8, p: Position) -> u128 {
    1u128 << (p.row as u32 * size as u32 + p.col as u32)
}

fn base_index(size: u8, p: Position) -> usize {
    p.row as usize * size as usize + p.col as usize
}

/// A board for `config` (see [`BoardTemplate`]).
pub fn make_board(config: &Config, rng: &mut impl Rng) -> Board {
    BoardTemplate::new(config).make_board(rng)
}

/// Hides `num_items` power-ups under distinct wood cells (the set bits of `wood`), each
/// uniformly one of extra bomb, range and kick, as the list `items` (written in place: a
/// state's list is most of its bytes).
fn make_items(
    items: &mut ArrayVec<HiddenItem, MAX_CELLS>,
    board: &Board,
    mut wood: u128,
    num_items: usize,
    rng: &mut impl Rng,
) {
    let mut cells: ArrayVec<u8, MAX_CELLS> = ArrayVec::new();
    while wood != 0 {
        cells.push(wood.trailing_zeros() as u8);
        wood &= wood - 1;
    }
    items.clear();
    for _ in 0..num_items.min(cells.len()) {
        let cell = cells.swap_remove(rng.random_range(0..cells.len()));
        let item = [Item::ExtraBomb, Item::IncrRange, Item::Kick][rng.random_range(0..3)];
        items.push(HiddenItem {
            position: board.position(cell as usize),
            item,
        });
    }
}

/// Sets `state` to a new game of `config` drawn from `rng`, reusing its storage.
pub fn reset(state: &mut State, config: &Config, template: &BoardTemplate, rng: &mut impl Rng) {
    state.rules = config.rules;
    let laid = template.make(rng);
    make_items(
        &mut state.items,
        &laid.board,
        laid.wood,
        config.num_items as usize,
        rng,
    );
    state.board = laid.board;
    state.num_agents = config.num_agents() as u8;
    state.bombs.clear();
    state.flames.clear();
    state.step_count = 0;
    // A new game starts silent, whatever the last one's agents said.
    state.radio = [[0; crate::config::RADIO_NUM_WORDS]; crate::config::MAX_AGENTS];
    for (seat, &p) in template.starts.iter().enumerate() {
        let s = config.start[seat];
        state.agents[seat] = Agent {
            position: p,
            alive: true,
            ammo: s.ammo,
            blast_strength: s.blast_strength,
            can_kick: s.can_kick,
        };
    }
}
