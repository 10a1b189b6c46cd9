//! New games: boards with the reference's properties (`utility.make_board`, `make_items`,
//! `Pomme.reset`). The walls are laid by our own RNG, so boards are not the reference's,
//! but they have its shape: symmetric about the main diagonal, the same wall counts, agents
//! in their corners with cleared passages and wooden corridors between them, items only
//! under wood, and passages reachable.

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

/// The cells still free for walls, removable in mirrored pairs.
struct Candidates {
    cells: ArrayVec<u8, MAX_CELLS>,
    slot: [u8; MAX_CELLS],
    size: u8,
}

const ABSENT: u8 = u8::MAX;

impl Candidates {
    fn off_diagonal(size: u8) -> Candidates {
        let mut c = Candidates {
            cells: ArrayVec::new(),
            slot: [ABSENT; MAX_CELLS],
            size,
        };
        for r in 0..size {
            for col in 0..size {
                if r != col {
                    let cell = r * size + col;
                    c.slot[cell as usize] = c.cells.len() as u8;
                    c.cells.push(cell);
                }
            }
        }
        c
    }

    fn remove(&mut self, p: Position) {
        let cell = (p.row * self.size + p.col) as usize;
        let slot = self.slot[cell];
        if slot == ABSENT {
            return;
        }
        let last = *self.cells.last().expect("non-empty");
        self.cells.swap_remove(slot as usize);
        if last as usize != cell {
            self.slot[last as usize] = slot;
        }
        self.slot[cell] = ABSENT;
    }

    fn take_pair(&mut self, rng: &mut impl Rng) -> Option<Position> {
        if self.cells.is_empty() {
            return None;
        }
        let cell = self.cells[rng.random_range(0..self.cells.len())];
        let p = Position::new(cell / self.size, cell % self.size);
        self.remove(p);
        self.remove(Position::new(p.col, p.row));
        Some(p)
    }
}

/// One attempt at a board (`make` inside `utility.make_board`).
fn lay_board(config: &Config, rng: &mut impl Rng) -> Board {
    let size = config.board_size;
    let n = config.num_agents();
    let mut board = Board::new(size);
    let mut free = Candidates::off_diagonal(size);
    for (seat, &p) in start_positions(size, n).iter().enumerate() {
        board.set(p, Item::agent(seat));
        free.remove(p);
    }
    // Breathing room beside each agent.
    for i in 2..4u8 {
        free.remove(Position::new(1, i));
        free.remove(Position::new(i, 1));
        free.remove(Position::new(size - 2, size - i - 1));
        free.remove(Position::new(size - i - 1, size - 2));
        if n == 4 {
            free.remove(Position::new(1, size - i - 1));
            free.remove(Position::new(size - i - 1, 1));
            free.remove(Position::new(i, size - 2));
            free.remove(Position::new(size - 2, i));
        }
    }
    // Wooden corridors guarantee a way to the other agents.
    let mut wood_left = config.num_wood as i32;
    if n == 4 {
        for i in 4..size.saturating_sub(4) {
            for p in [
                Position::new(1, i),
                Position::new(size - i - 1, 1),
                Position::new(size - 2, size - i - 1),
                Position::new(size - i - 1, size - 2),
            ] {
                board.set(p, Item::Wood);
                free.remove(p);
            }
            wood_left -= 4;
        }
    }
    for (item, mut left) in [
        (Item::Rigid, config.num_rigid as i32),
        (Item::Wood, wood_left),
    ] {
        while left > 0 {
            let Some(p) = free.take_pair(rng) else { break };
            board.set(p, item);
            board.set(Position::new(p.col, p.row), item);
            left -= 2;
        }
    }
    board
}

/// Cells reachable from `from` through anything but rigid walls.
fn reachable(board: &Board, from: Position) -> [bool; MAX_CELLS] {
    let size = board.size();
    let mut seen = [false; MAX_CELLS];
    let mut stack: ArrayVec<Position, MAX_CELLS> = ArrayVec::new();
    seen[board.index(from)] = true;
    stack.push(from);
    while let Some(p) = stack.pop() {
        for dir in [
            crate::Action::Up,
            crate::Action::Down,
            crate::Action::Left,
            crate::Action::Right,
        ] {
            if let Some(q) = p.step(dir, size) {
                let i = board.index(q);
                if !seen[i] && board.get(q) != Item::Rigid {
                    seen[i] = true;
                    stack.push(q);
                }
            }
        }
    }
    seen
}

/// Whether a board passes the reference's check (at most 4 passages cut off from the last
/// agent) and ours (every agent reachable from every other).
fn acceptable(board: &Board, starts: &[Position]) -> bool {
    let seen = reachable(board, *starts.last().expect("agents"));
    let cut_off = board
        .cells()
        .iter()
        .zip(seen.iter())
        .filter(|(&id, &s)| id == Item::Passage as u8 && !s)
        .count();
    cut_off <= 4 && starts.iter().all(|&p| seen[board.index(p)])
}

/// A board for `config`, re-laid until it is acceptable, as the reference does.
pub fn make_board(config: &Config, rng: &mut impl Rng) -> Board {
    let starts = start_positions(config.board_size, config.num_agents());
    loop {
        let board = lay_board(config, rng);
        if acceptable(&board, &starts) {
            return board;
        }
    }
}

/// Hides `config.num_items` power-ups under distinct wood cells, each uniformly one of
/// extra bomb, range and kick.
pub fn make_items(
    board: &Board,
    num_items: usize,
    rng: &mut impl Rng,
) -> ArrayVec<HiddenItem, MAX_CELLS> {
    let mut wood: ArrayVec<Position, MAX_CELLS> = board
        .positions()
        .filter(|&p| board.get(p) == Item::Wood)
        .collect();
    let mut items = ArrayVec::new();
    for _ in 0..num_items.min(wood.len()) {
        let p = wood.swap_remove(rng.random_range(0..wood.len()));
        let item = [Item::ExtraBomb, Item::IncrRange, Item::Kick][rng.random_range(0..3)];
        items.push(HiddenItem { position: p, item });
    }
    items
}

/// A new game of `config`: board, hidden items and agents at their starts.
pub fn new_state(config: &Config, rng: &mut impl Rng) -> State {
    let board = make_board(config, rng);
    let items = make_items(&board, config.num_items as usize, rng);
    let mut state = State::blank(config.rules, config.board_size);
    state.board = board;
    state.items = items;
    for (seat, &p) in start_positions(config.board_size, config.num_agents())
        .iter()
        .enumerate()
    {
        let s = config.start[seat];
        state.agents[seat] = Agent {
            position: p,
            alive: true,
            ammo: s.ammo,
            blast_strength: s.blast_strength,
            can_kick: s.can_kick,
        };
    }
    state
}
