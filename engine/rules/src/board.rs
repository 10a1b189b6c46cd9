//! The square grid of item ids that the state and every observation carry.

use crate::config::{MAX_BOARD_SIZE, MAX_CELLS};
use crate::item::{Item, ALL_ITEMS};
use crate::position::Position;

/// Item by id for every byte value; boards only hold valid ids, so the tail is never read.
static ITEM_OF_ID: [Item; 256] = {
    let mut t = [Item::Passage; 256];
    let mut i = 0;
    while i < ALL_ITEMS.len() {
        t[i] = ALL_ITEMS[i];
        i += 1;
    }
    t
};

/// Bytes of a board's array: the cells rounded up to whole 16-byte vectors.
pub(crate) const BOARD_BYTES: usize = MAX_CELLS.div_ceil(16) * 16;

/// Bytes of the boards up to 11x11 (the standard ones), rounded up to whole 16-byte
/// vectors: the prefix of the array that whole-array loops over them cover.
pub(crate) const STANDARD_BYTES: usize = 128;
const _: () = assert!(STANDARD_BYTES <= BOARD_BYTES);

/// A square board of item ids, row-major, in a fixed-size array (no heap, cheap to copy).
#[derive(Clone, Copy, Eq)]
pub struct Board {
    size: u8,
    cells: [u8; BOARD_BYTES],
}

impl Board {
    /// A board of `size` cells a side, all passage. `size` must be at most [`MAX_BOARD_SIZE`].
    pub fn new(size: u8) -> Board {
        assert!(
            size as usize <= MAX_BOARD_SIZE,
            "board size {size} exceeds {MAX_BOARD_SIZE}"
        );
        Board {
            size,
            cells: [0; BOARD_BYTES],
        }
    }

    /// Cells per side.
    #[inline]
    pub fn size(&self) -> u8 {
        self.size
    }

    /// The index of `p` in [`Board::cells`].
    #[inline]
    pub fn index(&self, p: Position) -> usize {
        p.row as usize * self.size as usize + p.col as usize
    }

    /// The position of cell index `i`.
    #[inline]
    pub fn position(&self, i: usize) -> Position {
        Position::new(
            (i / self.size as usize) as u8,
            (i % self.size as usize) as u8,
        )
    }

    /// The raw item id at `p`.
    #[inline]
    pub fn id(&self, p: Position) -> u8 {
        self.cells[self.index(p)]
    }

    /// The item at `p`. Boards only ever hold valid ids (JSON input is checked).
    #[inline]
    pub fn get(&self, p: Position) -> Item {
        ITEM_OF_ID[self.id(p) as usize]
    }

    /// Whether a rigid or wood wall stands at `p` (from the id, without going through
    /// [`Item`]).
    #[inline]
    pub fn is_wall(&self, p: Position) -> bool {
        self.id(p).wrapping_sub(Item::Rigid as u8) < 2
    }

    /// Makes this board a copy of `other`, copying a fixed-length prefix of the array when
    /// it holds the board (no call for the standard boards).
    #[inline]
    pub fn copy_from(&mut self, other: &Board) {
        self.size = other.size;
        if other.size as usize * other.size as usize <= STANDARD_BYTES {
            self.cells[..STANDARD_BYTES].copy_from_slice(&other.cells[..STANDARD_BYTES]);
        } else {
            self.cells = other.cells;
        }
    }

    /// Puts `item` at `p`.
    #[inline]
    pub fn set(&mut self, p: Position, item: Item) {
        let i = self.index(p);
        self.cells[i] = item as u8;
    }

    /// Whether `p` is on this board.
    #[inline]
    pub fn contains(&self, p: Position) -> bool {
        p.on_board(self.size)
    }

    /// The cells in use, row-major, as item ids.
    #[inline]
    pub fn cells(&self) -> &[u8] {
        &self.cells[..self.size as usize * self.size as usize]
    }

    /// Mutable access to the cells in use.
    #[inline]
    pub fn cells_mut(&mut self) -> &mut [u8] {
        let n = self.size as usize * self.size as usize;
        &mut self.cells[..n]
    }

    /// All cells of the fixed-size array, the tail beyond `size * size` included (its content
    /// is unspecified); for whole-array loops the compiler can vectorize.
    #[inline]
    pub(crate) fn raw(&self) -> &[u8; BOARD_BYTES] {
        &self.cells
    }

    /// Mutable [`Board::raw`].
    #[inline]
    pub(crate) fn raw_mut(&mut self) -> &mut [u8; BOARD_BYTES] {
        &mut self.cells
    }

    /// One row of cells.
    pub fn row(&self, row: u8) -> &[u8] {
        let s = self.size as usize;
        &self.cells[row as usize * s..(row as usize + 1) * s]
    }

    /// Every position of the board, row-major.
    pub fn positions(&self) -> impl Iterator<Item = Position> + '_ {
        let s = self.size;
        (0..s).flat_map(move |r| (0..s).map(move |c| Position::new(r, c)))
    }

    /// The board as rows of ids (the reference's nested-list form).
    pub fn to_rows(&self) -> Vec<Vec<u8>> {
        (0..self.size).map(|r| self.row(r).to_vec()).collect()
    }
}

impl PartialEq for Board {
    fn eq(&self, other: &Board) -> bool {
        self.size == other.size && self.cells() == other.cells()
    }
}

impl std::hash::Hash for Board {
    fn hash<H: std::hash::Hasher>(&self, h: &mut H) {
        self.size.hash(h);
        self.cells().hash(h);
    }
}

impl std::fmt::Debug for Board {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list()
            .entries((0..self.size).map(|r| self.row(r)))
            .finish()
    }
}
