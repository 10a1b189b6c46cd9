//! Which actions are definitely suicidal, judged from an agent's own observation: the
//! action filter of SmartSimple.
//!
//! An action is *definitely suicidal* when, after taking it, no sequence of this agent's
//! own moves over the following steps keeps it alive until every bomb now in view has
//! exploded and its flames are gone — with the other agents standing still and the bombs
//! as they are (moving ones moving).
//!
//! How it is decided: the observation is turned into a state (fog read as open passage,
//! since "definitely" must not assume dangers it cannot see); the action is played by the
//! forward model itself (so laying, kicking and collisions are exact for that step); then
//! the rest of the bombs' and flames' future is played with the agent taken off the board
//! and everyone else still, which gives, for every later step, the burning cells and the
//! cells blocked by walls, bombs and agents. A breadth-first search over (cell, step) then
//! looks for a way to stand on unburnt cells until nothing burns any more. Afterwards the
//! agent only moves or stops: laying another bomb never helps it survive, and walking into
//! a bomb counts as blocked (a kick could change the bombs' future, so an escape that needs
//! one is not counted; that is the one way this check is stricter than its definition).

use rules::action::{Action, ALL_ACTIONS};
use rules::config::{Rules, MAX_AGENTS, MAX_CELLS};
use rules::item::Item;
use rules::observation::Observation;
use rules::state::{Agent as Bomber, Bomb, Flame, State};

/// Steps looked ahead at most: a bomb's life (9) plus its flames (3), with room for chains
/// and for bombs sliding before they blow.
const HORIZON: usize = 32;

/// The observer's world as a state: the observation's board with fog opened, its bombs and
/// flames, the observer and every visible agent.
pub fn state_of(obs: &Observation) -> State {
    let rules = Rules {
        game_type: obs.game_type,
        max_steps: u32::MAX,
        partially_observable: false,
        view_size: 0,
        max_blast_strength: u8::MAX,
    };
    let mut s = State::blank(rules, obs.board.size());
    s.board = obs.board;
    for cell in s.board.cells_mut() {
        if *cell == Item::Fog as u8 {
            *cell = Item::Passage as u8;
        }
    }
    let seat = obs.seat();
    for a in s.agents.iter_mut() {
        a.alive = false;
    }
    for p in obs.board.positions() {
        if let Some(other) = obs.board.get(p).agent_seat() {
            if other < s.num_agents as usize {
                s.agents[other] = Bomber {
                    position: p,
                    alive: true,
                    ammo: 0,
                    blast_strength: 2,
                    can_kick: false,
                };
            }
        }
    }
    s.agents[seat] = Bomber {
        position: obs.position,
        alive: true,
        ammo: obs.ammo,
        blast_strength: obs.blast_strength,
        can_kick: obs.can_kick,
    };
    for b in &obs.bombs {
        // Whose bomb it is only matters for giving ammo back.
        s.bombs.push(Bomb {
            position: b.position,
            bomber: seat as u8,
            life: b.life,
            blast_strength: b.blast_strength,
            moving: b.moving,
        });
    }
    for f in &obs.flames {
        // The observation shows a flame's life plus one.
        s.flames.push(Flame {
            position: f.position,
            life: f.life.saturating_sub(1).min(2),
            owners: 0,
        });
    }
    s
}

/// For each of the six actions, whether it is definitely suicidal for the observer.
pub fn suicidal_actions(obs: &Observation) -> [bool; 6] {
    let world = state_of(obs);
    let mut out = [false; 6];
    for a in ALL_ACTIONS {
        out[a.id() as usize] = is_suicidal_in(&world, obs.seat(), a);
    }
    out
}

/// How much a blocked action's logit is lowered: enough that softmax gives it no mass
/// (its exponential underflows to zero), yet finite, so log-probabilities and their
/// gradients stay finite in training.
pub const BLOCKED_LOGIT: f32 = -1e9;

/// The action filter of SmartSimple applied to a policy: lowers the logit (one per action,
/// in action order) of each definitely suicidal action by [`BLOCKED_LOGIT`], unless every
/// action is suicidal (then the policy chooses as it would). Returns the blocked actions as
/// bits (bit `a` for action `a`).
pub fn block_suicidal(obs: &Observation, logits: &mut [f32]) -> u8 {
    let blocked = suicidal_actions(obs);
    if blocked.iter().all(|&b| b) {
        return 0;
    }
    let mut bits = 0;
    for (a, (&b, l)) in blocked.iter().zip(logits.iter_mut()).enumerate() {
        if b {
            *l += BLOCKED_LOGIT;
            bits |= 1 << a;
        }
    }
    bits
}

/// Whether `action` is definitely suicidal for the observer of `obs`.
pub fn is_suicidal(obs: &Observation, action: Action) -> bool {
    // Nothing in view can hurt: only a bomb laid now could, and there is room to run from it
    // unless the search says otherwise.
    if obs.bombs.is_empty() && obs.flames.is_empty() && action != Action::Bomb {
        return false;
    }
    is_suicidal_in(&state_of(obs), obs.seat(), action)
}

/// [`is_suicidal`] on a world already built by [`state_of`].
pub fn is_suicidal_in(world: &State, seat: usize, action: Action) -> bool {
    let mut s = world.clone();
    let mut actions = [Action::Stop; MAX_AGENTS];
    actions[seat] = action;
    s.step(&actions);
    if !s.agents[seat].alive {
        return true;
    }
    let start = s.agents[seat].position;

    // The future without the agent: what burns and what blocks at each step.
    s.agents[seat].alive = false;
    s.board.set(
        start,
        if s.bomb_at(start) {
            Item::Bomb
        } else {
            Item::Passage
        },
    );
    let size = s.board.size();
    let mut burning = [[false; MAX_CELLS]; HORIZON];
    let mut blocked = [[false; MAX_CELLS]; HORIZON];
    let mut horizon = 0;
    while horizon < HORIZON && (!s.bombs.is_empty() || !s.flames.is_empty()) {
        s.step(&[Action::Stop; MAX_AGENTS]);
        for (i, &id) in s.board.cells().iter().enumerate() {
            burning[horizon][i] = id == Item::Flames as u8;
            blocked[horizon][i] = id == Item::Rigid as u8
                || id == Item::Wood as u8
                || id == Item::Bomb as u8
                || Item::from_id(id).and_then(Item::agent_seat).is_some();
        }
        // A bomb hidden under a standing agent blocks too.
        for b in &s.bombs {
            blocked[horizon][s.board.index(b.position)] = true;
        }
        horizon += 1;
    }
    if horizon == 0 {
        return false;
    }

    // Cells the agent can be on after each step.
    let mut reach = [false; MAX_CELLS];
    reach[s.board.index(start)] = true;
    for t in 0..horizon {
        let mut next = [false; MAX_CELLS];
        let mut any = false;
        let cells = size as usize * size as usize;
        for (i, _) in reach[..cells].iter().enumerate().filter(|(_, &r)| r) {
            let p = s.board.position(i);
            for a in [
                Action::Stop,
                Action::Up,
                Action::Down,
                Action::Left,
                Action::Right,
            ] {
                let Some(q) = p.step(a, size) else { continue };
                let j = s.board.index(q);
                let stays = q == p;
                if (!stays && blocked[t][j]) || burning[t][j] {
                    continue;
                }
                next[j] = true;
                any = true;
            }
        }
        if !any {
            return true;
        }
        reach = next;
    }
    false
}

/// The first action of `preference` that is not definitely suicidal, or Stop when all are.
pub fn first_safe(obs: &Observation, preference: &[Action]) -> Action {
    let mut world = None;
    for &a in preference {
        let w = world.get_or_insert_with(|| state_of(obs));
        if !is_suicidal_in(w, obs.seat(), a) {
            return a;
        }
    }
    Action::Stop
}

/// Plays `agent` in `seat` from `state` with everyone else standing still, until no bomb
/// or flame is left (or `max_steps` pass): whether it is alive then. The situation the
/// definition of "definitely suicidal" assumes, for testing agents against it.
pub fn survives_standing_opponents(
    state: &State,
    seat: usize,
    agent: &mut dyn super::Agent,
    max_steps: usize,
) -> bool {
    let mut s = state.clone();
    for _ in 0..max_steps {
        let mut actions = [Action::Stop; MAX_AGENTS];
        actions[seat] = agent.act(&s.observation(seat));
        s.step(&actions);
        if !s.agents[seat].alive {
            return false;
        }
        if s.bombs.is_empty() && s.flames.is_empty() {
            break;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use rules::config::Config;
    use rules::position::Position;

    fn p(r: u8, c: u8) -> Position {
        Position::new(r, c)
    }

    /// Agent 0 in a corridor closed at the left, on its bomb (3 steps left, reach 2).
    fn corridor_on_own_bomb() -> Observation {
        let mut s = State::from_picture(
            Config::ffa().rules,
            &[
                "# # # # # #",
                "# . 0 . . #",
                "# # # # . #",
                "# . . . . #",
                "# . . 1 . #",
                "# # # # # #",
            ],
        )
        .unwrap();
        s.add_bomb(p(1, 2), 0, 3, 3);
        s.observation(0)
    }

    #[test]
    fn walking_into_a_dead_end_beside_ones_own_bomb_is_suicidal() {
        let obs = corridor_on_own_bomb();
        assert!(
            is_suicidal(&obs, Action::Left),
            "the dead end at (1, 1) is in the blast"
        );
        assert!(
            !is_suicidal(&obs, Action::Right),
            "running right then down escapes"
        );
        assert!(is_suicidal(&obs, Action::Stop));
    }

    /// Agent 0 in a two-cell pocket walled in on every side.
    fn closed_pocket() -> State {
        State::from_picture(
            Config::ffa().rules,
            &[
                "# # # # #",
                "# 0 . # #",
                "# # # # #",
                "# . . 1 #",
                "# # # # #",
            ],
        )
        .unwrap()
    }

    #[test]
    fn a_bomb_in_a_closed_pocket_is_suicidal_and_in_the_open_is_not() {
        let rules = Config::ffa().rules;
        let closed = closed_pocket();
        assert!(is_suicidal(&closed.observation(0), Action::Bomb));
        let open = State::from_picture(
            rules,
            &[
                ". . . . .",
                ". 0 . . .",
                ". . . . .",
                ". . . 1 .",
                ". . . . .",
            ],
        )
        .unwrap();
        assert!(!is_suicidal(&open.observation(0), Action::Bomb));
        assert!(!is_suicidal(&open.observation(0), Action::Stop));
    }

    #[test]
    fn the_filter_blocks_suicidal_logits_unless_every_action_is_suicidal() {
        let obs = corridor_on_own_bomb();
        let mut logits = [0.5; 6];
        let bits = block_suicidal(&obs, &mut logits);
        let stop = Action::Stop.id() as usize;
        let right = Action::Right.id() as usize;
        assert_ne!(bits & (1 << stop), 0, "standing on the bomb is blocked");
        assert_eq!(bits & (1 << right), 0, "the escape is open");
        for (a, &l) in logits.iter().enumerate() {
            let blocked = bits & (1 << a) != 0;
            assert_eq!(blocked, l < -1e8, "action {a}");
            assert_eq!(
                blocked,
                is_suicidal(&obs, Action::from_id(a as u8).unwrap())
            );
        }
        // Closed in with its own bomb: every action dies, so none is blocked.
        let mut closed = closed_pocket();
        closed.add_bomb(p(1, 1), 0, 2, 2);
        let mut logits = [0.5; 6];
        assert_eq!(block_suicidal(&closed.observation(0), &mut logits), 0);
        assert_eq!(logits, [0.5; 6]);
    }

    #[test]
    fn stepping_into_flames_is_suicidal() {
        let mut s = State::from_picture(
            Config::ffa().rules,
            &[
                ". . . . .",
                ". 0 . . .",
                ". . . . .",
                ". . . 1 .",
                ". . . . .",
            ],
        )
        .unwrap();
        s.add_flame(p(1, 2), 2);
        let obs = s.observation(0);
        assert!(is_suicidal(&obs, Action::Right));
        assert!(!is_suicidal(&obs, Action::Left));
        assert_eq!(
            first_safe(&obs, &[Action::Right, Action::Down]),
            Action::Down
        );
    }
}
