//! Board coordinates, `(row, col)` as the reference writes them.

use crate::action::Action;
use std::fmt;

/// A cell of the board: row first, as in the reference's `(row, col)` tuples.
#[derive(Clone, Copy, Debug, Eq, Default, PartialOrd, Ord)]
pub struct Position {
    pub row: u8,
    pub col: u8,
}

/// Both halves in one comparison: a derived `==` tests the column only when the rows
/// agree, a branch that the forward model's searches of its lists cannot predict.
impl PartialEq for Position {
    #[inline]
    fn eq(&self, other: &Position) -> bool {
        self.packed() == other.packed()
    }
}

/// As derived (row, then column), consistent with `==`.
impl std::hash::Hash for Position {
    fn hash<H: std::hash::Hasher>(&self, h: &mut H) {
        self.row.hash(h);
        self.col.hash(h);
    }
}

impl Position {
    /// The cell at `row`, `col`.
    pub const fn new(row: u8, col: u8) -> Position {
        Position { row, col }
    }

    /// The cell one step in `action`'s direction, or `None` when it falls off a board of
    /// `size` cells a side. Stop and Bomb give the cell itself.
    #[inline]
    pub fn step(self, action: Action, size: u8) -> Option<Position> {
        let (dr, dc) = action.delta();
        let row = self.row as i16 + dr as i16;
        let col = self.col as i16 + dc as i16;
        (row >= 0 && col >= 0 && row < size as i16 && col < size as i16)
            .then(|| Position::new(row as u8, col as u8))
    }

    /// Whether the cell lies on a board of `size` cells a side.
    pub fn on_board(self, size: u8) -> bool {
        self.row < size && self.col < size
    }

    /// Whether `other` lies in the square of half-width `radius` around this cell (the
    /// reference's `in_view_range`).
    #[inline]
    pub fn sees(self, other: Position, radius: u8) -> bool {
        self.row.abs_diff(other.row) <= radius && self.col.abs_diff(other.col) <= radius
    }

    /// Row and column in one number, so that comparing cells is one comparison (and no
    /// branch between the two halves).
    #[inline]
    pub(crate) fn packed(self) -> u16 {
        (self.row as u16) << 8 | self.col as u16
    }

    /// Manhattan distance.
    pub fn manhattan(self, other: Position) -> u32 {
        self.row.abs_diff(other.row) as u32 + self.col.abs_diff(other.col) as u32
    }
}

impl fmt::Display for Position {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "[{}, {}]", self.row, self.col)
    }
}
