//! The six actions (`constants.Action`) and the geometry of moving one cell.

use std::fmt;

/// What an agent does in one step. The discriminants are the reference's action ids.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default, PartialOrd, Ord)]
#[repr(u8)]
pub enum Action {
    #[default]
    Stop = 0,
    Up = 1,
    Down = 2,
    Left = 3,
    Right = 4,
    Bomb = 5,
}

/// Every action, indexed by id.
pub const ALL_ACTIONS: [Action; 6] = [
    Action::Stop,
    Action::Up,
    Action::Down,
    Action::Left,
    Action::Right,
    Action::Bomb,
];

impl Action {
    /// The action with this id, `None` outside 0..=5.
    pub fn from_id(id: u8) -> Option<Action> {
        ALL_ACTIONS.get(id as usize).copied()
    }

    /// The reference's id of this action.
    pub fn id(self) -> u8 {
        self as u8
    }

    /// Up, Down, Left or Right.
    pub fn is_move(self) -> bool {
        matches!(
            self,
            Action::Up | Action::Down | Action::Left | Action::Right
        )
    }

    /// The (row, column) change of this action; zero for Stop and Bomb. A table, not a
    /// branch per action (the forward model steps every agent's action through it).
    #[inline]
    pub fn delta(self) -> (i8, i8) {
        const DELTAS: [(i8, i8); 6] = [(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1), (0, 0)];
        DELTAS[self as usize]
    }

    /// The reference's name of the action.
    pub fn name(self) -> &'static str {
        match self {
            Action::Stop => "Stop",
            Action::Up => "Up",
            Action::Down => "Down",
            Action::Left => "Left",
            Action::Right => "Right",
            Action::Bomb => "Bomb",
        }
    }
}

impl fmt::Display for Action {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}
