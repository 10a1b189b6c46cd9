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
const NEW_BOMB_LIFE: u8 = crate::config::DEFAULT_BOMB_LIFE + 1;
/// Life of a new flame.
const NEW_FLAME_LIFE: u8 = 2;

/// Plays one step: `actions[seat]` for every seat in play (later seats are ignored, dead
/// agents' actions too). Returns the rewards, done and info the reference reports.
pub fn step(state: &mut State, actions: &[Action; MAX_AGENTS]) -> Outcome {
    advance(state, actions);
    state.step_count += 1;
    Outcome::of(state)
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

#[derive(Clone, Copy)]
struct Crossing {
    border: u16,
    index: u16,
    is_agent: bool,
}

fn advance(state: &mut State, actions: &[Action; MAX_AGENTS]) {
    let size = state.board.size();
    let rules = state.rules;

    burn_flames(state);

    // Seats alive at the start of the step, in seat order; indices below refer to this list.
    let mut alive: ArrayVec<usize, MAX_AGENTS> = ArrayVec::new();
    alive.extend((0..state.num_agents as usize).filter(|&s| state.agents[s].alive));
    let mut desired_agent = [Position::default(); MAX_AGENTS];

    for (k, &seat) in alive.iter().enumerate() {
        let pos = state.agents[seat].position;
        desired_agent[k] = pos;
        state.board.set(pos, Item::Passage);
        let action = actions[seat];
        match action {
            Action::Stop => {}
            Action::Bomb => {
                if !state.bomb_at(pos) && state.agents[seat].ammo > 0 {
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
            }
            _ => {
                if let Some(next) = pos.step(action, size) {
                    if !state.board.get(next).is_wall() {
                        desired_agent[k] = next;
                    }
                }
            }
        }
    }

    // Bombs' cells read as passage while things move (the reference clears them here).
    for i in 0..state.bombs.len() {
        let p = state.bombs[i].position;
        state.board.set(p, Item::Passage);
    }
    if !moves_without_conflict(state, &alive, &desired_agent) {
        resolve_collisions(state, actions, &alive, &mut desired_agent);
    }

    for (k, &seat) in alive.iter().enumerate() {
        let agent = &mut state.agents[seat];
        if desired_agent[k] != agent.position {
            agent.position = desired_agent[k];
            match state.board.get(agent.position) {
                Item::ExtraBomb => agent.ammo = (agent.ammo + 1).min(MAX_AMMO),
                Item::IncrRange => {
                    agent.blast_strength = (agent.blast_strength + 1).min(rules.max_blast_strength)
                }
                Item::Kick => agent.can_kick = true,
                _ => {}
            }
        }
    }

    let flames_before_explosions = state.flames.len();
    explode(state);

    for bomb in &state.bombs {
        state.board.set(bomb.position, Item::Bomb);
    }
    // The new flames; older ones were never drawn over (no bomb or agent stands on a flame).
    for flame in &state.flames[flames_before_explosions..] {
        state.board.set(flame.position, Item::Flames);
    }
    for &seat in &alive {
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
#[inline]
fn moves_without_conflict(
    state: &State,
    alive: &[usize],
    desired: &[Position; MAX_AGENTS],
) -> bool {
    if state.bombs.iter().any(|b| b.moving.is_some()) {
        return false;
    }
    for (k, &seat) in alive.iter().enumerate() {
        let d = desired[k];
        if d == state.agents[seat].position {
            continue;
        }
        if state.bomb_at(d) {
            return false;
        }
        for (j, &other) in alive.iter().enumerate() {
            if j != k && (desired[j] == d || state.agents[other].position == d) {
                return false;
            }
        }
    }
    true
}

// The desired positions are arrays parallel to the agent and bomb lists, indexed as the
// reference indexes them.
#[allow(clippy::needless_range_loop)]
/// The reference's resolution of who ends where: swaps, several things wanting one cell,
/// kicks and their undoing (the part of `ForwardModel.step` between gathering the desired
/// positions and moving). Updates `desired_agent` and the bombs' positions and directions.
fn resolve_collisions(
    state: &mut State,
    actions: &[Action; MAX_AGENTS],
    alive: &[usize],
    desired_agent: &mut [Position; MAX_AGENTS],
) {
    let size = state.board.size();
    let num_bombs = state.bombs.len();
    let mut desired_bomb = [Position::default(); MAX_BOMBS];
    for i in 0..num_bombs {
        let bomb = state.bombs[i];
        desired_bomb[i] = bomb.position;
        if let Some(dir) = bomb.moving {
            if let Some(next) = bomb.position.step(dir, size) {
                let item = state.board.get(next);
                if !item.is_powerup() && !item.is_wall() {
                    desired_bomb[i] = next;
                }
            }
        }
    }

    // Swaps: agent<->agent reverts both, bomb<->bomb reverts both, agent<->bomb reverts the bomb.
    let mut crossings: ArrayVec<Crossing, { MAX_AGENTS + MAX_BOMBS }> = ArrayVec::new();
    for k in 0..alive.len() {
        let current = state.agents[alive[k]].position;
        if desired_agent[k] != current {
            let b = border(current, desired_agent[k]);
            if let Some(c) = crossings.iter().find(|c| c.border == b) {
                desired_agent[k] = current;
                desired_agent[c.index as usize] = state.agents[alive[c.index as usize]].position;
            } else {
                crossings.push(Crossing {
                    border: b,
                    index: k as u16,
                    is_agent: true,
                });
            }
        }
    }
    for i in 0..num_bombs {
        let current = state.bombs[i].position;
        if desired_bomb[i] != current {
            let b = border(current, desired_bomb[i]);
            if let Some(c) = crossings.iter().find(|c| c.border == b) {
                desired_bomb[i] = current;
                if !c.is_agent {
                    desired_bomb[c.index as usize] = state.bombs[c.index as usize].position;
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

    // How many agents / bombs want each cell. Reverted ones add to their own cell and never
    // leave the cell they wanted, as in the reference.
    let mut agent_occ = [0u8; MAX_CELLS];
    let mut bomb_occ = [0u8; MAX_CELLS];
    let idx = |p: Position| p.row as usize * size as usize + p.col as usize;
    for &p in &desired_agent[..alive.len()] {
        agent_occ[idx(p)] += 1;
    }
    for &p in &desired_bomb[..num_bombs] {
        bomb_occ[idx(p)] += 1;
    }

    let mut change = true;
    while change {
        change = false;
        for k in 0..alive.len() {
            let d = desired_agent[k];
            let current = state.agents[alive[k]].position;
            if d != current && (agent_occ[idx(d)] > 1 || bomb_occ[idx(d)] > 1) {
                desired_agent[k] = current;
                agent_occ[idx(current)] += 1;
                change = true;
            }
        }
        for i in 0..num_bombs {
            let d = desired_bomb[i];
            let current = state.bombs[i].position;
            if d != current && (bomb_occ[idx(d)] > 1 || agent_occ[idx(d)] > 1) {
                desired_bomb[i] = current;
                bomb_occ[idx(current)] += 1;
                change = true;
            }
        }
    }

    // Kicks and agent-bomb collisions. A kick is a (bomb, agent) pair until it is undone.
    let mut kicks: ArrayVec<(u16, u8), MAX_BOMBS> = ArrayVec::new();
    let mut delayed_bombs: ArrayVec<(u16, Position), MAX_BOMBS> = ArrayVec::new();
    let mut delayed_agents: ArrayVec<(u8, Position), MAX_BOMBS> = ArrayVec::new();
    for i in 0..num_bombs {
        let d = desired_bomb[i];
        if agent_occ[idx(d)] == 0 {
            continue;
        }
        let Some(k) = (0..alive.len()).find(|&k| desired_agent[k] == d) else {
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
        let target = d.step(direction, size);
        let free = target.is_some_and(|t| {
            let item = state.board.get(t);
            agent_occ[idx(t)] == 0 && bomb_occ[idx(t)] == 0 && !item.is_powerup() && !item.is_wall()
        });
        if let (true, Some(t)) = (free, target) {
            bomb_occ[idx(d)] = 0;
            delayed_bombs.push((i as u16, t));
            kicks.push((i as u16, k as u8));
            state.bombs[i].moving = Some(direction);
        } else {
            delayed_bombs.push((i as u16, bomb_pos));
            delayed_agents.push((k as u8, agent.position));
        }
    }

    let mut change = !delayed_bombs.is_empty() || !delayed_agents.is_empty();
    for &(i, p) in &delayed_bombs {
        desired_bomb[i as usize] = p;
        bomb_occ[idx(p)] += 1;
    }
    for &(k, p) in &delayed_agents {
        desired_agent[k as usize] = p;
        agent_occ[idx(p)] += 1;
    }

    while change {
        change = false;
        for k in 0..alive.len() {
            let d = desired_agent[k];
            let current = state.agents[alive[k]].position;
            // An agent shares a cell with a bomb only when neither moved (it just laid it).
            if d != current && (agent_occ[idx(d)] > 1 || bomb_occ[idx(d)] != 0) {
                if let Some(j) = kicks.iter().position(|&(_, a)| a as usize == k) {
                    let (b, _) = kicks.remove(j);
                    let bp = state.bombs[b as usize].position;
                    desired_bomb[b as usize] = bp;
                    bomb_occ[idx(bp)] += 1;
                }
                desired_agent[k] = current;
                agent_occ[idx(current)] += 1;
                change = true;
            }
        }
        for i in 0..num_bombs {
            let d = desired_bomb[i];
            let current = state.bombs[i].position;
            let kick = kicks.iter().position(|&(b, _)| b as usize == i);
            // A bomb kicked back to where it came from is still checked.
            if d == current && kick.is_none() {
                continue;
            }
            if bomb_occ[idx(d)] > 1 || agent_occ[idx(d)] != 0 {
                desired_bomb[i] = current;
                bomb_occ[idx(current)] += 1;
                if let Some(j) = kick {
                    let (_, k) = kicks.remove(j);
                    let ap = state.agents[alive[k as usize]].position;
                    desired_agent[k as usize] = ap;
                    agent_occ[idx(ap)] += 1;
                }
                change = true;
            }
        }
    }

    for i in 0..num_bombs {
        let kicked = kicks.iter().any(|&(b, _)| b as usize == i);
        let bomb = &mut state.bombs[i];
        if desired_bomb[i] == bomb.position && !kicked {
            bomb.moving = None;
        } else {
            bomb.position = desired_bomb[i];
        }
    }
}

/// Puts out flames whose life is over (revealing what they hid) and ticks the others.
fn burn_flames(state: &mut State) {
    let mut kept = 0;
    let mut any_out = false;
    for i in 0..state.flames.len() {
        let flame = state.flames[i];
        if flame.life == 0 {
            // A hidden item shows once; a second flame on the cell leaves a passage after it.
            let revealed = match state
                .items
                .iter()
                .position(|h| h.position == flame.position)
            {
                Some(j) => state.items.remove(j).item,
                None => Item::Passage,
            };
            state.board.set(flame.position, revealed);
            any_out = true;
        } else {
            state.flames[kept] = Flame {
                life: flame.life - 1,
                ..flame
            };
            kept += 1;
        }
    }
    state.flames.truncate(kept);
    // Flames that still burn keep their cells; only a cell shared with a flame that went out
    // needs drawing again (the board always shows every flame at the start of a step).
    if any_out {
        for flame in &state.flames {
            state.board.set(flame.position, Item::Flames);
        }
    }
}

/// Ticks bombs, explodes those due or on fire, chains explosions, and lights the flames.
fn explode(state: &mut State) {
    let size = state.board.size() as i16;
    // Per cell, the seats whose blasts reached it this step (0: not reached).
    let mut exploded = [0u8; MAX_CELLS];
    let mut any_exploded = false;
    let mut pending = false;
    for bomb in state.bombs.iter_mut() {
        bomb.life = bomb.life.saturating_sub(1);
        if bomb.life == 0 {
            pending = true;
        } else if state.board.get(bomb.position) == Item::Flames {
            bomb.life = 0;
            pending = true;
        }
    }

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
            let bomber = &mut state.agents[bomb.bomber as usize];
            bomber.ammo = (bomber.ammo + 1).min(MAX_AMMO);
            any_exploded = true;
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

    if any_exploded {
        let n = state.board.cells().len();
        for (cell, &owners) in exploded[..n].iter().enumerate().filter(|(_, &e)| e != 0) {
            let position = state.board.position(cell);
            // Never full: at most one new flame per cell and three generations alive.
            let _ = state.flames.try_push(Flame {
                position,
                life: NEW_FLAME_LIFE,
                owners,
            });
        }
    }
}
