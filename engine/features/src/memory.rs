//! What one observer remembers between its observations: where each other agent was last
//! seen, and when, and which agents it saw laying a bomb. Under partial observability an
//! enemy that walks out of the 9×9 view vanishes from the observation; the
//! [`crate::Layout::EgocentricMemory`] features give the policy this memory so it can go
//! back for it.
//!
//! A [`Memory`] is a small `Copy` value (no allocation), built only from what the observer
//! was shown: no hidden state of the game leaks into it.

use rules::config::MAX_AGENTS;
use rules::observation::Observation;
use rules::position::Position;

/// The last sighting of one agent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sighting {
    /// Where it stood.
    pub position: Position,
    /// The observation's `step_count` when it stood there.
    pub step: u32,
}

/// One observer's memory of the other agents, fed one observation per step with
/// [`Memory::observe`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Memory {
    seen: [Option<Sighting>; MAX_AGENTS],
    /// Bit `seat`: the agent in `seat` was seen standing on a bomb this game. Only the
    /// agent that laid a bomb can stand on it (others cannot walk onto one; a kick moves
    /// the bomb on), so this is "seen laying a bomb".
    bombers: u8,
    /// The step of the last observation, to notice a new game (the step count goes back).
    last_step: Option<u32>,
}

impl Memory {
    /// A memory with nothing in it.
    pub const fn new() -> Memory {
        Memory {
            seen: [None; MAX_AGENTS],
            bombers: 0,
            last_step: None,
        }
    }

    /// Takes in `obs`: every agent on its board is seen where it stands now (and as a
    /// bomber when it stands on a bomb), and agents no longer alive are forgotten (not
    /// their bombs). An observation from an earlier step than the last one
    /// starts a new game and clears the memory first.
    pub fn observe(&mut self, obs: &Observation) {
        if self.last_step.is_some_and(|s| obs.step_count < s) {
            *self = Memory::new();
        }
        self.last_step = Some(obs.step_count);
        let size = obs.board.size() as usize;
        for (i, &cell) in obs.board.cells().iter().enumerate() {
            if let Some(seat) = rules::Item::from_id(cell).and_then(|it| it.agent_seat()) {
                self.seen[seat] = Some(Sighting {
                    position: Position::new((i / size) as u8, (i % size) as u8),
                    step: obs.step_count,
                });
            }
        }
        for b in &obs.bombs {
            if let Some(seat) = obs.board.get(b.position).agent_seat() {
                self.bombers |= 1 << seat;
            }
        }
        for (seat, s) in self.seen.iter_mut().enumerate() {
            if !obs.alive.contains(&rules::Item::agent(seat)) {
                *s = None;
            }
        }
    }

    /// Where and when the agent in `seat` was last seen alive, if ever.
    pub fn last_seen(&self, seat: usize) -> Option<Sighting> {
        self.seen.get(seat).copied().flatten()
    }

    /// Whether the agent in `seat` was seen laying a bomb this game.
    pub fn bombed(&self, seat: usize) -> bool {
        seat < MAX_AGENTS && self.bombers & (1 << seat) != 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rules::config::Config;
    use rules::item::Item;
    use rules::{Action, Game};

    #[test]
    fn an_agent_out_of_view_is_remembered_where_it_was_last_seen() {
        let game = Game::new(Config::team()).unwrap();
        let mut state = game.new_initial_state(3);
        // Seat 0 starts at (1, 1) and sees rows and columns 0..=5; seat 1 starts at (9, 1).
        let mut memory = Memory::new();
        let obs = state.observation(0);
        memory.observe(&obs);
        assert_eq!(memory.last_seen(1), None, "seat 1 starts out of view");
        assert_eq!(
            memory.last_seen(0).map(|s| s.position),
            Some(obs.position),
            "the observer sees itself"
        );

        // Put seat 1 in view, then out of it again.
        state.agents[1].position = Position::new(4, 1);
        let mut board = state.board;
        board.set(Position::new(9, 1), Item::Passage);
        board.set(Position::new(4, 1), Item::agent(1));
        state.board = board;
        state.step(&[Action::Stop; 4]);
        memory.observe(&state.observation(0));
        let seen = memory.last_seen(1).expect("seat 1 was in view");
        assert_eq!((seen.position, seen.step), (Position::new(4, 1), 1));

        let mut board = state.board;
        board.set(Position::new(4, 1), Item::Passage);
        board.set(Position::new(8, 1), Item::agent(1));
        state.board = board;
        state.agents[1].position = Position::new(8, 1);
        state.step(&[Action::Stop; 4]);
        let obs = state.observation(0);
        assert_eq!(obs.board.get(Position::new(8, 1)), Item::Fog);
        memory.observe(&obs);
        assert_eq!(memory.last_seen(1), Some(seen), "kept while out of view");

        // A dead agent is forgotten.
        state.agents[1].alive = false;
        memory.observe(&state.observation(0));
        assert_eq!(memory.last_seen(1), None);
    }

    #[test]
    fn an_earlier_step_starts_a_new_game() {
        let game = Game::new(Config::team()).unwrap();
        let mut state = game.new_initial_state(5);
        let mut memory = Memory::new();
        state.step(&[Action::Stop; 4]);
        memory.observe(&state.observation(0));
        assert!(memory.last_seen(0).is_some());
        let fresh = game.new_initial_state(6);
        let obs = fresh.observation(2);
        memory.observe(&obs);
        let mut expected = Memory::new();
        expected.observe(&obs);
        assert_eq!(memory, expected, "nothing of the first game is left");
    }
}
