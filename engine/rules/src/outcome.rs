//! What a step reports: rewards, done and info, by the reference's rules for each game type
//! (`ForwardModel.get_rewards`, `get_done`, `get_info`).

use crate::config::{GameType, MAX_AGENTS};
use crate::state::State;
use arrayvec::ArrayVec;

/// The reference's `Result`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum GameResult {
    Win = 0,
    Loss = 1,
    Tie = 2,
    Incomplete = 3,
}

/// Serialized by its name (`Win`, `Loss`, `Tie`, `Incomplete`).
impl serde::Serialize for GameResult {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl GameResult {
    /// The result with the reference's id.
    pub fn from_id(id: u8) -> Option<GameResult> {
        [
            GameResult::Win,
            GameResult::Loss,
            GameResult::Tie,
            GameResult::Incomplete,
        ]
        .get(id as usize)
        .copied()
    }

    /// The reference's name (`Result.name`).
    pub fn name(self) -> &'static str {
        match self {
            GameResult::Win => "Win",
            GameResult::Loss => "Loss",
            GameResult::Tie => "Tie",
            GameResult::Incomplete => "Incomplete",
        }
    }
}

/// The reference's `info` dict: the result and, for a win, the winning seats.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Info {
    pub result: GameResult,
    /// Seats whose reward is +1; empty unless `result` is `Win`.
    pub winners: ArrayVec<u8, MAX_AGENTS>,
}

/// Rewards, done and info after one step.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Outcome {
    rewards: [i8; MAX_AGENTS],
    num_agents: u8,
    pub done: bool,
    pub info: Info,
}

impl Outcome {
    /// One reward per seat in play: +1 win, -1 loss, dead or tie, 0 while the game runs.
    pub fn rewards(&self) -> &[i8] {
        &self.rewards[..self.num_agents as usize]
    }

    /// Rewards, done and info of `state` as the reference computes them after a step.
    pub fn of(state: &State) -> Outcome {
        let n = state.num_agents as usize;
        let game_type = state.rules.game_type;
        let timed_out = state.step_count >= state.rules.max_steps;
        let mut alive_mask = 0u8;
        for (s, a) in state.agents().iter().enumerate() {
            alive_mask |= (a.alive as u8) << s;
        }
        let num_alive = alive_mask.count_ones();

        let mut rewards = [0i8; MAX_AGENTS];
        let each = |f: &dyn Fn(bool) -> i8, rewards: &mut [i8; MAX_AGENTS]| {
            for (s, r) in rewards.iter_mut().enumerate().take(n) {
                *r = f(alive_mask & (1 << s) != 0);
            }
        };
        match game_type {
            GameType::Ffa | GameType::OneVsOne => {
                if num_alive == 1 {
                    each(&|alive| if alive { 1 } else { -1 }, &mut rewards);
                } else if timed_out {
                    each(&|_| -1, &mut rewards);
                } else if game_type == GameType::Ffa {
                    each(&|alive| if alive { 0 } else { -1 }, &mut rewards);
                }
            }
            GameType::Team | GameType::TeamRadio => {
                // Team 0 is seats 0 and 2 (mask 0b0101), team 1 seats 1 and 3 (0b1010).
                let team0 = alive_mask != 0 && alive_mask & 0b1010 == 0;
                let team1 = alive_mask != 0 && alive_mask & 0b0101 == 0;
                if team0 {
                    rewards = [1, -1, 1, -1];
                } else if team1 {
                    rewards = [-1, 1, -1, 1];
                } else if timed_out || alive_mask == 0 {
                    rewards = [-1; 4];
                }
            }
        }

        let done = timed_out
            || match game_type {
                GameType::Ffa | GameType::OneVsOne => num_alive <= 1,
                GameType::Team | GameType::TeamRadio => {
                    num_alive <= 1 || alive_mask == 0b0101 || alive_mask == 0b1010
                }
            };

        let mut winners = ArrayVec::new();
        let result = if !done {
            GameResult::Incomplete
        } else {
            let tie = match game_type {
                GameType::Ffa | GameType::OneVsOne => num_alive != 1,
                GameType::Team | GameType::TeamRadio => rewards == [-1; 4],
            };
            if tie {
                GameResult::Tie
            } else {
                winners.extend((0..n as u8).filter(|&s| rewards[s as usize] == 1));
                GameResult::Win
            }
        };
        Outcome {
            rewards,
            num_agents: n as u8,
            done,
            info: Info { result, winners },
        }
    }
}
