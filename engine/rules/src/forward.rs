//! The forward model: one step of the game, rule for rule and in the same order as the
//! reference's `ForwardModel.step` (flames, moves and bomb laying, collisions and kicks,
//! explosions, deaths). Allocates nothing: scratch space lives on the stack.

use crate::action::Action;
use crate::config::{MAX_AGENTS, MAX_AMMO, MAX_CELLS};
use crate::item::Item;
use crate::outcome::Outcome;
use crate::position::Position;
use crate::state::{Bomb, Flame, State, MAX_BOMBS};
use arrayvec::ArrayVec;

/// Life of a new bomb before the tick of the step that lays it (`DEFAULT_BOMB_LIFE + 1`).
const NEW_BOMB_LIFE: i16 = crate::config::DEFAULT_BOMB_LIFE as i16 + 1;
/// Life of a new flame.
const NEW_FLAME_LIFE: i16 = 2;

/// Plays one step: `actions[seat]` for every seat in play (later seats are ignored, dead
/// agents' actions too). Returns the rewards, done and info the reference reports.
pub fn step(state: &mut State, actions: &[Action; MAX_AGENTS]) -> Outcome {
    advance(state, actions);
    state.step_count += 1;
    Outcome::of(state)
}

/// The step's changes to the state, in the reference's order (the step count aside).
fn advance(state: &mut State, actions: &[Action; MAX_AGENTS]) {
    burn_flames(state);

    // Seats alive at the start of the step, in seat order; indices below refer to this list.
    let mut alive: ArrayVec<usize, MAX_AGENTS> = ArrayVec::new();
    alive.extend((0..state.num_agents as usize).filter(|&s| state.agents[s].alive));
    let mut desired_agent = [Position::default(); MAX_AGENTS];
    lay_bombs_and_aim(state, actions, &alive, &mut desired_agent);

    // Bombs' cells read as passage while things move (the reference clears them here).
    for i in 0..state.bombs.len() {
        let p = state.bombs[i].position;
        state.board.set(p, Item::Passage);
    }
    if !moves_without_conflict(state, &alive, &desired_agent) {
        resolve_collisions(state, actions, &alive, &mut desired_agent);
    }
    move_agents(state, &alive, &desired_agent);

    let flames_before_explosions = state.flames.len();
    explode(state);
    draw_bombs_and_new_flames(state, flames_before_explosions);
    burn_or_place_agents(state, &alive);
}

/// The agents' actions, in seat order: each agent's cell reads as passage from now on, a
/// bomb is laid where asked for and possible (ammo left, no bomb on the cell), and a move
/// sets the agent's desired cell unless a wall or the edge is in the way. `desired_agent`
/// is parallel to `alive`; its other entries are left as they are.
#[inline]
fn lay_bombs_and_aim(
    state: &mut State,
    actions: &[Action; MAX_AGENTS],
    alive: &[usize],
    desired_agent: &mut [Position; MAX_AGENTS],
) {
    let size = state.board.size();
    for (k, &seat) in alive.iter().enumerate() {
        let pos = state.agents[seat].position;
        state.board.set(pos, Item::Passage);
        let action = actions[seat];
        if action == Action::Bomb && !state.bomb_at(pos) && state.agents[seat].ammo > 0 {
            let agent = &mut state.agents[seat];
            agent.ammo -= 1;
            let bomb = Bomb {
                position: pos,
                bomber: seat as u8,
                life: NEW_BOMB_LIFE,
                blast_strength: agent.blast_strength,
                moving: None,
            };
            // Never full: bombs sit on distinct cells.
            let _ = state.bombs.try_push(bomb);
        }
        // The move without a branch on the action (what is hardest to predict): one cell
        // on, unless the edge or a wall is in the way. Stop and Bomb step onto the agent's
        // own cell, which now reads as passage.
        let (dr, dc) = action.delta();
        let (row, col) = (
            pos.row.wrapping_add_signed(dr),
            pos.col.wrapping_add_signed(dc),
        );
        let next = if (row < size) & (col < size) {
            Position::new(row, col)
        } else {
            pos
        };
        desired_agent[k] = if state.board.is_wall(next) { pos } else { next };
    }
}

/// Moves each agent to its resolved cell, picking up the power-up there (an agent that
/// stays picks up nothing). The reference adds in Python ints and then caps (`incr_ammo`:
/// `min(ammo + 1, 10)`, `pick_up`: `min(blast_strength + 1, max_blast_strength)`); adding
/// with saturation first gives the same for every stat a state can hold (0..=255, caps at
/// most 255), 255 included. Ammo above 10 (a loaded state's) drops to 10 on a pickup.
#[inline]
fn move_agents(state: &mut State, alive: &[usize], desired_agent: &[Position; MAX_AGENTS]) {
    let max_blast_strength = state.rules.max_blast_strength;
    for (k, &seat) in alive.iter().enumerate() {
        let agent = &mut state.agents[seat];
        // Without a branch on what lies there: an agent that stays is on a cell that reads
        // as passage (its own, cleared when it acted), so it picks up nothing.
        agent.position = desired_agent[k];
        let item = state.board.id(agent.position);
        if item == Item::ExtraBomb as u8 {
            agent.ammo = agent.ammo.saturating_add(1).min(MAX_AMMO);
        }
        if item == Item::IncrRange as u8 {
            agent.blast_strength = agent
                .blast_strength
                .saturating_add(1)
                .min(max_blast_strength);
        }
        agent.can_kick |= item == Item::Kick as u8;
    }
}

/// Draws the bombs left after the explosions and the flames they lit, from
/// `state.flames[new_flames..]`.
#[inline]
fn draw_bombs_and_new_flames(state: &mut State, new_flames: usize) {
    for bomb in &state.bombs {
        state.board.set(bomb.position, Item::Bomb);
    }
    // The new flames; older ones were never drawn over (no bomb or agent stands on a flame).
    for flame in &state.flames[new_flames..] {
        state.board.set(flame.position, Item::Flames);
    }
}

/// Kills the agents standing on flames and draws the others on their cells.
#[inline]
fn burn_or_place_agents(state: &mut State, alive: &[usize]) {
    for &seat in alive {
        let pos = state.agents[seat].position;
        if state.board.get(pos) == Item::Flames {
            state.agents[seat].alive = false;
        } else {
            state.board.set(pos, Item::agent(seat));
        }
    }
}

/// Whether every agent can simply take its desired cell: no bomb is moving, no agent
/// walks onto a bomb or onto another agent's cell, and no two agents want the same cell.
/// The reference's collision rules then change nothing, so they can be skipped.
///
/// Every comparison is made and the answers or-ed together, without a branch on each,
/// over four places whatever the number alive (the empty ones hold cells off every
/// board, each its own, and neither move nor meet anything).
#[inline]
fn moves_without_conflict(
    state: &State,
    alive: &[usize],
    desired: &[Position; MAX_AGENTS],
) -> bool {
    let mut current = std::array::from_fn::<u16, MAX_AGENTS, _>(|k| u16::MAX - k as u16);
    let mut wanted = current;
    for (k, &seat) in alive.iter().enumerate() {
        current[k] = state.agents[seat].position.packed();
        wanted[k] = desired[k].packed();
    }
    let mut conflict = [false; MAX_AGENTS];
    let mut moving = false;
    for b in &state.bombs {
        moving |= b.moving.is_some();
        let at = b.position.packed();
        for k in 0..MAX_AGENTS {
            conflict[k] |= wanted[k] == at;
        }
    }
    for k in 0..MAX_AGENTS {
        for j in 0..MAX_AGENTS {
            // An agent's own cell only matters when it moves, which the end checks.
            conflict[k] |= ((j != k) & (wanted[j] == wanted[k])) | (current[j] == wanted[k]);
        }
    }
    let mut any = moving;
    for k in 0..MAX_AGENTS {
        any |= conflict[k] & (wanted[k] != current[k]);
    }
    !any
}

/// The reference's resolution of who ends where: swaps, several things wanting one cell,
/// kicks and their undoing (the part of `ForwardModel.step` between gathering the desired
/// positions and moving). Updates `desired_agent` and the bombs' positions and directions.
fn resolve_collisions(
    state: &mut State,
    actions: &[Action; MAX_AGENTS],
    alive: &[usize],
    desired_agent: &mut [Position; MAX_AGENTS],
) {
    let mut c = Collisions::new(state, alive, desired_agent);
    c.aim_bombs(state);
    c.revert_swaps(state);
    c.count_wanted_cells();
    c.revert_contested(state);
    if c.kick_or_bounce(state, actions) {
        c.undo_blocked(state);
    }
    c.move_bombs(state);
}

/// The working state of [`resolve_collisions`]. The desired positions are arrays parallel
/// to the agent (`alive`) and bomb lists, indexed as the reference indexes them.
struct Collisions<'a> {
    size: u8,
    alive: &'a [usize],
    desired_agent: &'a mut [Position; MAX_AGENTS],
    /// The bombs' desired cells (filled by `aim_bombs`).
    desired_bomb: ArrayVec<Position, MAX_BOMBS>,
    num_bombs: usize,
    /// Per cell, how many agents / bombs want it. Reverted ones add to their own cell and
    /// never leave the cell they wanted, as in the reference.
    agent_occ: [u8; MAX_CELLS],
    bomb_occ: [u8; MAX_CELLS],
    /// Kicks not undone: (bomb index, agent index) pairs.
    kicks: ArrayVec<(u16, u8), MAX_BOMBS>,
}

/// The border between two adjacent cells, the key under which the reference detects two
/// things swapping cells (`crossing`).
#[inline]
fn border(from: Position, to: Position) -> u16 {
    if from.row != to.row {
        (1 << 15) | ((from.row.min(to.row) as u16) << 8) | from.col as u16
    } else {
        ((from.row as u16) << 8) | from.col.min(to.col) as u16
    }
}

/// A move across a border, remembered so that a move across it the other way is seen.
#[derive(Clone, Copy)]
struct Crossing {
    border: u16,
    index: u16,
    is_agent: bool,
}

// The loops index several parallel arrays at once, as the reference does.
#[allow(clippy::needless_range_loop)]
impl<'a> Collisions<'a> {
    /// Starts from the agents' desired cells; the bombs' are still to be aimed.
    #[inline]
    fn new(
        state: &State,
        alive: &'a [usize],
        desired_agent: &'a mut [Position; MAX_AGENTS],
    ) -> Collisions<'a> {
        Collisions {
            size: state.board.size(),
            alive,
            desired_agent,
            desired_bomb: ArrayVec::new(),
            num_bombs: state.bombs.len(),
            agent_occ: [0; MAX_CELLS],
            bomb_occ: [0; MAX_CELLS],
            kicks: ArrayVec::new(),
        }
    }

    /// Each bomb's desired cell: one cell on if it is moving and neither a power-up nor a
    /// wall (nor the edge) is in the way.
    #[inline]
    fn aim_bombs(&mut self, state: &State) {
        for bomb in &state.bombs {
            let mut desired = bomb.position;
            if let Some(dir) = bomb.moving {
                if let Some(next) = bomb.position.step(dir, self.size) {
                    let item = state.board.get(next);
                    if !item.is_powerup() && !item.is_wall() {
                        desired = next;
                    }
                }
            }
            // Never full: one per bomb.
            let _ = self.desired_bomb.try_push(desired);
        }
    }

    /// The index of cell `p` in the occupancy counts.
    #[inline]
    fn idx(&self, p: Position) -> usize {
        p.row as usize * self.size as usize + p.col as usize
    }

    /// Sends agent `k` back to its cell, counting it there.
    #[inline]
    fn revert_agent(&mut self, state: &State, k: usize) {
        let current = state.agents[self.alive[k]].position;
        self.desired_agent[k] = current;
        let cell = self.idx(current);
        self.agent_occ[cell] += 1;
    }

    /// Sends bomb `i` back to its cell, counting it there.
    #[inline]
    fn revert_bomb(&mut self, state: &State, i: usize) {
        let current = state.bombs[i].position;
        self.desired_bomb[i] = current;
        let cell = self.idx(current);
        self.bomb_occ[cell] += 1;
    }

    /// Swaps: agent<->agent reverts both, bomb<->bomb reverts both, agent<->bomb reverts the
    /// bomb. (Nothing is counted yet: the counts start from the positions this leaves.)
    fn revert_swaps(&mut self, state: &State) {
        let alive = self.alive;
        let mut crossings: ArrayVec<Crossing, { MAX_AGENTS + MAX_BOMBS }> = ArrayVec::new();
        for k in 0..alive.len() {
            let current = state.agents[alive[k]].position;
            if self.desired_agent[k] != current {
                let b = border(current, self.desired_agent[k]);
                if let Some(c) = crossings.iter().find(|c| c.border == b) {
                    self.desired_agent[k] = current;
                    self.desired_agent[c.index as usize] =
                        state.agents[alive[c.index as usize]].position;
                } else {
                    crossings.push(Crossing {
                        border: b,
                        index: k as u16,
                        is_agent: true,
                    });
                }
            }
        }
        for i in 0..self.num_bombs {
            let current = state.bombs[i].position;
            if self.desired_bomb[i] != current {
                let b = border(current, self.desired_bomb[i]);
                if let Some(c) = crossings.iter().find(|c| c.border == b) {
                    self.desired_bomb[i] = current;
                    if !c.is_agent {
                        self.desired_bomb[c.index as usize] =
                            state.bombs[c.index as usize].position;
                    }
                } else {
                    crossings.push(Crossing {
                        border: b,
                        index: i as u16,
                        is_agent: false,
                    });
                }
            }
        }
    }

    /// Counts how many agents and bombs want each cell.
    fn count_wanted_cells(&mut self) {
        for k in 0..self.alive.len() {
            let cell = self.idx(self.desired_agent[k]);
            self.agent_occ[cell] += 1;
        }
        for i in 0..self.num_bombs {
            let cell = self.idx(self.desired_bomb[i]);
            self.bomb_occ[cell] += 1;
        }
    }

    /// Reverts, until nothing changes, every agent or bomb that wants a cell more than one
    /// agent or more than one bomb wants.
    fn revert_contested(&mut self, state: &State) {
        let mut change = true;
        while change {
            change = false;
            for k in 0..self.alive.len() {
                let d = self.idx(self.desired_agent[k]);
                let moving = self.desired_agent[k] != state.agents[self.alive[k]].position;
                if moving && (self.agent_occ[d] > 1 || self.bomb_occ[d] > 1) {
                    self.revert_agent(state, k);
                    change = true;
                }
            }
            for i in 0..self.num_bombs {
                let d = self.idx(self.desired_bomb[i]);
                let moving = self.desired_bomb[i] != state.bombs[i].position;
                if moving && (self.bomb_occ[d] > 1 || self.agent_occ[d] > 1) {
                    self.revert_bomb(state, i);
                    change = true;
                }
            }
        }
    }

    /// Kicks and agent-bomb collisions: per bomb wanting an agent's desired cell, the agent
    /// kicks it on (if it can and the cell beyond is free) or both bounce back; a bomb
    /// moving onto an agent that stays bounces back. The changes are made once every bomb
    /// is decided, as in the reference. Returns whether there were any.
    fn kick_or_bounce(&mut self, state: &mut State, actions: &[Action; MAX_AGENTS]) -> bool {
        let alive = self.alive;
        let mut delayed_bombs: ArrayVec<(u16, Position), MAX_BOMBS> = ArrayVec::new();
        let mut delayed_agents: ArrayVec<(u8, Position), MAX_BOMBS> = ArrayVec::new();
        for i in 0..self.num_bombs {
            let d = self.desired_bomb[i];
            if self.agent_occ[self.idx(d)] == 0 {
                continue;
            }
            let Some(k) = (0..alive.len()).find(|&k| self.desired_agent[k] == d) else {
                continue;
            };
            let bomb_pos = state.bombs[i].position;
            let agent = state.agents[alive[k]];
            if d == agent.position {
                // The agent stays; a bomb moving onto it bounces back and stops.
                if d != bomb_pos {
                    delayed_bombs.push((i as u16, bomb_pos));
                }
                continue;
            }
            if !agent.can_kick {
                delayed_bombs.push((i as u16, bomb_pos));
                delayed_agents.push((k as u8, agent.position));
                continue;
            }
            let direction = actions[alive[k]];
            let target = d.step(direction, self.size);
            let free = target.is_some_and(|t| {
                let item = state.board.get(t);
                self.agent_occ[self.idx(t)] == 0
                    && self.bomb_occ[self.idx(t)] == 0
                    && !item.is_powerup()
                    && !item.is_wall()
            });
            if let (true, Some(t)) = (free, target) {
                let cell = self.idx(d);
                self.bomb_occ[cell] = 0;
                delayed_bombs.push((i as u16, t));
                self.kicks.push((i as u16, k as u8));
                state.bombs[i].moving = Some(direction);
            } else {
                delayed_bombs.push((i as u16, bomb_pos));
                delayed_agents.push((k as u8, agent.position));
            }
        }

        for &(i, p) in &delayed_bombs {
            self.desired_bomb[i as usize] = p;
            let cell = self.idx(p);
            self.bomb_occ[cell] += 1;
        }
        for &(k, p) in &delayed_agents {
            self.desired_agent[k as usize] = p;
            let cell = self.idx(p);
            self.agent_occ[cell] += 1;
        }
        !delayed_bombs.is_empty() || !delayed_agents.is_empty()
    }

    /// Reverts, until nothing changes, agents and bombs whose cell is still taken, undoing
    /// the kick of each (a reverted kicker's bomb goes back, and a reverted kicked bomb's
    /// kicker).
    fn undo_blocked(&mut self, state: &State) {
        let mut change = true;
        while change {
            change = false;
            for k in 0..self.alive.len() {
                let d = self.idx(self.desired_agent[k]);
                let moving = self.desired_agent[k] != state.agents[self.alive[k]].position;
                // An agent shares a cell with a bomb only when neither moved (it just laid it).
                if moving && (self.agent_occ[d] > 1 || self.bomb_occ[d] != 0) {
                    if let Some(j) = self.kicks.iter().position(|&(_, a)| a as usize == k) {
                        let (b, _) = self.kicks.remove(j);
                        self.revert_bomb(state, b as usize);
                    }
                    self.revert_agent(state, k);
                    change = true;
                }
            }
            for i in 0..self.num_bombs {
                let d = self.idx(self.desired_bomb[i]);
                let moving = self.desired_bomb[i] != state.bombs[i].position;
                let kick = self.kicks.iter().position(|&(b, _)| b as usize == i);
                // A bomb kicked back to where it came from is still checked.
                if !moving && kick.is_none() {
                    continue;
                }
                if self.bomb_occ[d] > 1 || self.agent_occ[d] != 0 {
                    self.revert_bomb(state, i);
                    if let Some(j) = kick {
                        let (_, k) = self.kicks.remove(j);
                        self.revert_agent(state, k as usize);
                    }
                    change = true;
                }
            }
        }
    }

    /// Moves the bombs to their resolved cells; a bomb that stays and was not kicked stops.
    fn move_bombs(&self, state: &mut State) {
        for i in 0..self.num_bombs {
            let kicked = self.kicks.iter().any(|&(b, _)| b as usize == i);
            let bomb = &mut state.bombs[i];
            if self.desired_bomb[i] == bomb.position && !kicked {
                bomb.moving = None;
            } else {
                bomb.position = self.desired_bomb[i];
            }
        }
    }
}

/// Puts out flames whose life is over (revealing what they hid) and ticks the others.
fn burn_flames(state: &mut State) {
    let mut kept = 0;
    // Per cell, how many hidden items lie there: counted at the first flame that goes
    // out, so that the others are looked up in the list only where one is.
    let mut hidden: Option<[u8; MAX_CELLS]> = None;
    for i in 0..state.flames.len() {
        let flame = state.flames[i];
        if flame.life == 0 {
            let cell = state.board.index(flame.position);
            let hidden = hidden.get_or_insert_with(|| {
                let mut counts = [0; MAX_CELLS];
                for h in &state.items {
                    counts[state.board.index(h.position)] += 1;
                }
                counts
            });
            // A hidden item shows once; a second flame on the cell leaves a passage after it.
            let revealed = if hidden[cell] == 0 {
                Item::Passage
            } else {
                hidden[cell] -= 1;
                let j = state
                    .items
                    .iter()
                    .position(|h| h.position == flame.position)
                    .expect("counted");
                state.items.remove(j).item
            };
            state.board.set(flame.position, revealed);
        } else {
            // Lives below 0 (loaded ones) never reach 0 again: such a flame never goes out.
            state.flames[kept] = Flame {
                life: flame.life.saturating_sub(1),
                ..flame
            };
            kept += 1;
        }
    }
    state.flames.truncate(kept);
    // Flames that still burn keep their cells; only a cell shared with a flame that went out
    // needs drawing again (the board always shows every flame at the start of a step).
    if hidden.is_some() {
        for flame in &state.flames {
            state.board.set(flame.position, Item::Flames);
        }
    }
}

/// Bytes of [`explode`]'s per-cell array: the cells in whole 8-byte words.
const EXPLODED_BYTES: usize = MAX_CELLS.div_ceil(8) * 8;

/// Ticks bombs, explodes those due or on fire, chains explosions, and lights the flames.
fn explode(state: &mut State) {
    let size = state.board.size() as i16;
    let mut pending = false;
    for bomb in state.bombs.iter_mut() {
        // A bomb loaded with life 0 or less ticks on below 0: only flames set it off.
        let life = bomb.life.saturating_sub(1);
        let on_fire = state.board.id(bomb.position) == Item::Flames as u8;
        bomb.life = if on_fire { 0 } else { life };
        pending |= bomb.life == 0;
    }
    if !pending {
        return;
    }
    // Per cell, the seats whose blasts reached it this step (0: not reached); whole
    // words, for the scan below.
    let mut exploded = [0u8; EXPLODED_BYTES];

    while pending {
        pending = false;
        let mut kept = 0;
        for i in 0..state.bombs.len() {
            let bomb = state.bombs[i];
            if bomb.life != 0 {
                state.bombs[kept] = bomb;
                kept += 1;
                continue;
            }
            // `incr_ammo` as for a pickup (see `move_agents`).
            let bomber = &mut state.agents[bomb.bomber as usize];
            bomber.ammo = bomber.ammo.saturating_add(1).min(MAX_AMMO);
            let (r, c) = (bomb.position.row as i16, bomb.position.col as i16);
            let bs = bomb.blast_strength as i16;
            // The reference's ranges: up, left and right start one cell away; down starts at
            // the bomb itself, which is how the bomb's own cell burns.
            let arms: [(i16, i16, i16); 4] = [(-1, 0, 1), (1, 0, 0), (0, -1, 1), (0, 1, 1)];
            for (dr, dc, start) in arms {
                for dist in start..bs {
                    let (rr, cc) = (r + dr * dist, c + dc * dist);
                    if rr < 0 || cc < 0 || rr >= size || cc >= size {
                        break;
                    }
                    let cell = (rr * size + cc) as usize;
                    let item = state.board.cells()[cell];
                    if item == Item::Rigid as u8 {
                        break;
                    }
                    exploded[cell] |= 1 << bomb.bomber;
                    if item == Item::Wood as u8 {
                        break;
                    }
                }
            }
        }
        state.bombs.truncate(kept);
        for bomb in state.bombs.iter_mut() {
            if exploded[state.board.index(bomb.position)] != 0 {
                bomb.life = 0;
                pending = true;
            }
        }
    }

    // The reached cells in order, eight at a time: a word's bytes that are not 0 have
    // their top bits set in `reached`, which is walked bit by bit.
    let n = state.board.cells().len();
    for (w, word) in exploded[..n.div_ceil(8) * 8].chunks_exact(8).enumerate() {
        let word = u64::from_le_bytes(word.try_into().expect("8 bytes"));
        const LOW7: u64 = 0x7f7f_7f7f_7f7f_7f7f;
        let mut reached = ((word & LOW7).wrapping_add(LOW7) | word) & !LOW7;
        while reached != 0 {
            let cell = 8 * w + reached.trailing_zeros() as usize / 8;
            reached &= reached - 1;
            // Never full: at most one new flame per cell and step, three steps' alive, and
            // the reader leaves room for them beside a loaded state's flames.
            let _ = state.flames.try_push(Flame {
                position: state.board.position(cell),
                life: NEW_FLAME_LIFE,
                owners: exploded[cell],
            });
        }
    }
}
