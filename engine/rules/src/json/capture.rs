//! JSON input read through serde into small captures — a scalar, a short list, a square
//! grid of small numbers — that keep what the checks need and nothing more. The same
//! captures read JSON text (no `serde_json::Value` is built: the observation hot path) and
//! already parsed `Value`s, so both give the same values and the same errors. A capture
//! takes every JSON value (a wrong kind is kept as its kind), so reading one fails only on
//! bad syntax; the checks here then turn captures into game values, each error naming the
//! field that is wrong.

use super::{bad, JsonError};
use crate::board::Board;
use crate::config::{MAX_BOARD_SIZE, MAX_CELLS};
use crate::item::{Item, ALL_ITEMS};
use crate::position::Position;
use arrayvec::ArrayVec;
use serde::de::{DeserializeSeed, Deserializer, IgnoredAny, MapAccess, SeqAccess, Visitor};
use serde_json::Value;
use std::borrow::Cow;
use std::fmt::{self, Display};
use std::marker::PhantomData;

/// A JSON value that is not a list or an object, kept; a list or an object only as its kind.
#[derive(Clone, Debug)]
pub(super) enum Scalar<'a> {
    Int(i64),
    /// Floats, and whole numbers beyond `i64` (as `Value::as_f64` reads them).
    Float(f64),
    Bool(bool),
    Str(Cow<'a, str>),
    /// Null, a list or an object, by the words the errors use.
    Other(&'static str),
}

/// What the number checks need of a value: its number, or the kind found in its place.
#[derive(Clone, Copy, Debug)]
pub(super) enum Num {
    Int(i64),
    Float(f64),
    Not(&'static str),
}

impl Scalar<'_> {
    /// What the value is, in the words the errors use.
    pub(super) fn kind(&self) -> &'static str {
        match self {
            Scalar::Int(_) | Scalar::Float(_) => "a number",
            Scalar::Bool(_) => "a boolean",
            Scalar::Str(_) => "a string",
            Scalar::Other(kind) => kind,
        }
    }

    /// The value as the number checks see it.
    pub(super) fn num(&self) -> Num {
        match *self {
            Scalar::Int(i) => Num::Int(i),
            Scalar::Float(f) => Num::Float(f),
            _ => Num::Not(self.kind()),
        }
    }
}

/// A JSON list: its length and its first `N` elements. Anything else: its kind.
#[derive(Clone, Debug)]
pub(super) enum List<'a, const N: usize> {
    Of(usize, ArrayVec<Scalar<'a>, N>),
    Not(&'static str),
}

/// One row of a grid: its length, its first [`MAX_BOARD_SIZE`] cells that are whole numbers
/// in `i16`'s range (bomb and flame lives may be negative), and the first cell that is not (kept as its [`Num`]: every grid check rejects
/// it, so no later cell of the row is ever read). Anything else: its kind.
#[derive(Clone, Copy, Debug)]
pub(super) enum Row {
    Cells {
        len: usize,
        cells: [i16; MAX_BOARD_SIZE],
        bad: Option<(usize, Num)>,
    },
    Not(&'static str),
}

/// A grid as nested lists: its number of rows and its first [`MAX_BOARD_SIZE`] rows.
/// Anything else: its kind.
// Grids are read in place (into the boxed fields of an observation); boxing the rows
// would cost an allocation per grid on the hot path.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
pub(super) enum Grid {
    Rows {
        len: usize,
        rows: [Row; MAX_BOARD_SIZE],
    },
    Not(&'static str),
}

/// What a capture makes of each shape of JSON value. A list or an object that the capture
/// does not read is skipped and kept as its kind.
pub(super) trait Capture<'de>: Sized {
    /// Any value that is not a list or an object, and lists and objects by default.
    fn scalar(value: Scalar<'de>) -> Self;

    fn list<A: SeqAccess<'de>>(mut seq: A) -> Result<Self, A::Error> {
        while seq.next_element::<IgnoredAny>()?.is_some() {}
        Ok(Self::scalar(Scalar::Other("a list")))
    }

    fn object<A: MapAccess<'de>>(mut map: A) -> Result<Self, A::Error> {
        while map.next_entry::<IgnoredAny, IgnoredAny>()?.is_some() {}
        Ok(Self::scalar(Scalar::Other("an object")))
    }
}

/// Reads one capture of type `T` (a seed, so that captures need no `Deserialize` impl each).
pub(super) struct Seed<T>(PhantomData<T>);

impl<T> Seed<T> {
    pub(super) fn new() -> Self {
        Seed(PhantomData)
    }
}

impl<'de, T: Capture<'de>> DeserializeSeed<'de> for Seed<T> {
    type Value = T;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<T, D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de, T: Capture<'de>> Visitor<'de> for Seed<T> {
    type Value = T;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("any JSON value")
    }
    fn visit_bool<E>(self, v: bool) -> Result<T, E> {
        Ok(T::scalar(Scalar::Bool(v)))
    }
    fn visit_i64<E>(self, v: i64) -> Result<T, E> {
        Ok(T::scalar(Scalar::Int(v)))
    }
    fn visit_u64<E>(self, v: u64) -> Result<T, E> {
        Ok(T::scalar(
            i64::try_from(v).map_or(Scalar::Float(v as f64), Scalar::Int),
        ))
    }
    fn visit_f64<E>(self, v: f64) -> Result<T, E> {
        Ok(T::scalar(Scalar::Float(v)))
    }
    fn visit_borrowed_str<E>(self, v: &'de str) -> Result<T, E> {
        Ok(T::scalar(Scalar::Str(Cow::Borrowed(v))))
    }
    fn visit_str<E>(self, v: &str) -> Result<T, E> {
        Ok(T::scalar(Scalar::Str(Cow::Owned(v.to_owned()))))
    }
    fn visit_unit<E>(self) -> Result<T, E> {
        Ok(T::scalar(Scalar::Other("null")))
    }
    fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<T, A::Error> {
        T::list(seq)
    }
    fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<T, A::Error> {
        T::object(map)
    }
}

/// Reads a capture from JSON text; fails only when the text is not JSON.
pub(super) fn from_text<'de, T: Capture<'de>>(text: &'de str) -> Result<T, serde_json::Error> {
    let mut d = serde_json::Deserializer::from_str(text);
    let capture = Seed::new().deserialize(&mut d)?;
    d.end()?;
    Ok(capture)
}

/// Reads a capture from a parsed value.
pub(super) fn from_value<'de, T: Capture<'de>>(value: &'de Value) -> T {
    Seed::new()
        .deserialize(value)
        .expect("a capture takes every JSON value")
}

impl<'de> Capture<'de> for Scalar<'de> {
    fn scalar(value: Scalar<'de>) -> Self {
        value
    }
}

impl<'de> Capture<'de> for Num {
    fn scalar(value: Scalar<'de>) -> Self {
        value.num()
    }
}

impl<'de, const N: usize> Capture<'de> for List<'de, N> {
    fn scalar(value: Scalar<'de>) -> Self {
        List::Not(value.kind())
    }
    fn list<A: SeqAccess<'de>>(mut seq: A) -> Result<Self, A::Error> {
        let mut first = ArrayVec::new();
        let mut len = 0;
        while len < N {
            match seq.next_element_seed(Seed::new())? {
                Some(item) => first.push(item),
                None => return Ok(List::Of(len, first)),
            }
            len += 1;
        }
        while seq.next_element::<IgnoredAny>()?.is_some() {
            len += 1;
        }
        Ok(List::Of(len, first))
    }
}

impl<'de> Capture<'de> for Row {
    fn scalar(value: Scalar<'de>) -> Self {
        Row::Not(value.kind())
    }
    fn list<A: SeqAccess<'de>>(mut seq: A) -> Result<Self, A::Error> {
        let mut cells = [0; MAX_BOARD_SIZE];
        let mut bad = None;
        let mut len = 0;
        while len < MAX_BOARD_SIZE {
            let Some(num) = seq.next_element_seed(Seed::<Num>::new())? else {
                return Ok(Row::Cells { len, cells, bad });
            };
            match small(num) {
                Some(v) => cells[len] = v,
                None => {
                    bad.get_or_insert((len, num));
                }
            }
            len += 1;
        }
        while seq.next_element::<IgnoredAny>()?.is_some() {
            len += 1;
        }
        Ok(Row::Cells { len, cells, bad })
    }
}

/// `num` when it is a whole number in `i16`'s range.
fn small(num: Num) -> Option<i16> {
    match num {
        Num::Int(i) => i16::try_from(i).ok(),
        Num::Float(f)
            if f.fract() == 0.0 && (f64::from(i16::MIN)..=f64::from(i16::MAX)).contains(&f) =>
        {
            Some(f as i16)
        }
        _ => None,
    }
}

impl<'de> Capture<'de> for Grid {
    fn scalar(value: Scalar<'de>) -> Self {
        Grid::Not(value.kind())
    }
    fn list<A: SeqAccess<'de>>(mut seq: A) -> Result<Self, A::Error> {
        let mut rows = [Row::Not("missing"); MAX_BOARD_SIZE];
        let mut len = 0;
        while len < MAX_BOARD_SIZE {
            match seq.next_element_seed(Seed::new())? {
                Some(row) => rows[len] = row,
                None => return Ok(Grid::Rows { len, rows }),
            }
            len += 1;
        }
        while seq.next_element::<IgnoredAny>()?.is_some() {
            len += 1;
        }
        Ok(Grid::Rows { len, rows })
    }
}

// ---------------------------------------------------------------------------------------
// Checks
// ---------------------------------------------------------------------------------------

/// The path `BASE[INDEX]` of a list's element, written out only for an error: every
/// observation checks a dozen elements.
#[derive(Clone, Copy)]
pub(super) struct At<'a>(pub &'a str, pub usize);

impl Display for At<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}[{}]", self.0, self.1)
    }
}

/// A whole number (the reference writes some as floats, e.g. `9.0`).
pub(super) fn int(num: Num, path: impl Display) -> Result<i64, JsonError> {
    match num {
        Num::Int(i) => Ok(i),
        Num::Float(f) if f.fract() == 0.0 && f.abs() < 1e15 => Ok(f as i64),
        Num::Float(f) => Err(bad(path.to_string(), format!("{f} is not a whole number"))),
        Num::Not(kind) => Err(bad(
            path.to_string(),
            format!("expected a number, found {kind}"),
        )),
    }
}

/// `i` when it lies in `lo..=hi`. The path is made only for an error: grids check every
/// cell.
pub(super) fn in_range(
    i: i64,
    path: impl FnOnce() -> String,
    lo: i64,
    hi: i64,
) -> Result<i64, JsonError> {
    if i < lo || i > hi {
        return Err(bad(path(), format!("{i} is outside {lo}..={hi}")));
    }
    Ok(i)
}

/// A whole number in `lo..=hi`.
pub(super) fn int_in(
    value: &Scalar,
    path: impl Display + Copy,
    lo: i64,
    hi: i64,
) -> Result<i64, JsonError> {
    in_range(int(value.num(), path)?, || path.to_string(), lo, hi)
}

/// A flag: `true` or `false`, or the numbers 0 and 1 (numpy bools and ints both mean one).
pub(super) fn boolean(value: &Scalar, path: &str) -> Result<bool, JsonError> {
    match value {
        Scalar::Bool(b) => Ok(*b),
        Scalar::Int(_) | Scalar::Float(_) => Ok(int_in(value, path, 0, 1)? == 1),
        _ => Err(bad(
            path,
            format!("expected true or false, found {}", value.kind()),
        )),
    }
}

/// An item as its id or its name (`"Agent1"`, or `"Item.Agent1"`).
pub(super) fn item(value: &Scalar, path: impl Display + Copy) -> Result<Item, JsonError> {
    if let Scalar::Str(s) = value {
        let name = s.strip_prefix("Item.").unwrap_or(s);
        return Item::from_name(name)
            .ok_or_else(|| bad(path.to_string(), format!("unknown item name '{s}'")));
    }
    let id = int(value.num(), path)?;
    u8::try_from(id)
        .ok()
        .and_then(Item::from_id)
        .ok_or_else(|| bad(path.to_string(), format!("unknown item id {id}")))
}

impl<'a, const N: usize> List<'a, N> {
    /// The list's length and its first `N` elements.
    pub(super) fn items(&self, path: &str) -> Result<(usize, &[Scalar<'a>]), JsonError> {
        match self {
            List::Of(len, first) => Ok((*len, first)),
            List::Not(kind) => Err(bad(path, format!("expected a list, found {kind}"))),
        }
    }
}

/// A cell `[row, col]` of a `size`×`size` board.
pub(super) fn position(list: &List<2>, path: &str, size: u8) -> Result<Position, JsonError> {
    let (len, xy) = list.items(path)?;
    if len != 2 {
        return Err(bad(
            path,
            format!("a position has 2 coordinates, found {len}"),
        ));
    }
    let r = int(xy[0].num(), At(path, 0))?;
    let c = int(xy[1].num(), At(path, 1))?;
    if r < 0 || c < 0 || r >= size as i64 || c >= size as i64 {
        return Err(bad(
            path,
            format!("[{r}, {c}] is off the {size}x{size} board"),
        ));
    }
    Ok(Position::new(r as u8, c as u8))
}

impl Grid {
    /// The number of rows.
    pub(super) fn rows(&self, path: &str) -> Result<usize, JsonError> {
        match self {
            Grid::Rows { len, .. } => Ok(*len),
            Grid::Not(kind) => Err(bad(path, format!("expected a list, found {kind}"))),
        }
    }

    /// Visits each cell of a grid of `size` rows of `size` whole numbers, row-major, with
    /// its row, column, number and path; `whose` names where the size comes from in errors.
    /// `visit` must reject numbers outside `i16`'s range (a [`Row`] keeps no cell after one).
    pub(super) fn each_cell(
        &self,
        path: &str,
        size: u8,
        whose: &str,
        mut visit: impl FnMut(usize, usize, i64, &dyn Fn() -> String) -> Result<(), JsonError>,
    ) -> Result<(), JsonError> {
        let size = size as usize;
        let rows = match self {
            Grid::Rows { len, .. } if *len != size => {
                return Err(bad(path, format!("has {len} rows, {whose} {size}")))
            }
            Grid::Rows { rows, .. } => &rows[..size],
            Grid::Not(kind) => return Err(bad(path, format!("expected a list, found {kind}"))),
        };
        for (r, row) in rows.iter().enumerate() {
            let row_path = || format!("{path}[{r}]");
            let (cells, bad_cell) = match *row {
                Row::Not(kind) => {
                    return Err(bad(row_path(), format!("expected a list, found {kind}")))
                }
                Row::Cells { len, .. } if len != size => {
                    return Err(bad(row_path(), format!("has {len} cells, {whose} {size}")))
                }
                Row::Cells { cells, bad, .. } => (cells, bad),
            };
            for (c, &cell) in cells[..size].iter().enumerate() {
                let cell_path = || format!("{path}[{r}][{c}]");
                let value = match bad_cell {
                    Some((at, num)) if at == c => int(num, cell_path())?,
                    _ => cell as i64,
                };
                visit(r, c, value, &cell_path)?;
            }
        }
        Ok(())
    }

    /// The cells of a `size`×`size` grid, row-major, when every row has `size` whole
    /// numbers in `lo..=hi` (nearly every grid a client sends): one pass without a path or
    /// a check per cell that can fail. `None` otherwise, for [`Grid::each_cell`] to find
    /// and name what is wrong.
    pub(super) fn plain_cells(&self, size: u8, lo: i64, hi: i64) -> Option<[i16; MAX_CELLS]> {
        let size = size as usize;
        let Grid::Rows { len, rows } = self else {
            return None;
        };
        if *len != size {
            return None;
        }
        let mut out = [0; MAX_CELLS];
        let mut in_range = true;
        for (row, dst) in rows[..size].iter().zip(out.chunks_exact_mut(size)) {
            let Row::Cells {
                len,
                cells,
                bad: None,
            } = row
            else {
                return None;
            };
            if *len != size {
                return None;
            }
            for (d, &v) in dst.iter_mut().zip(&cells[..size]) {
                in_range &= (lo..=hi).contains(&i64::from(v));
                *d = v;
            }
        }
        in_range.then_some(out)
    }
}

/// A board of item ids, `size` rows of `size` cells.
pub(super) fn board(grid: &Grid, path: &str, size: u8, whose: &str) -> Result<Board, JsonError> {
    let mut board = Board::new(size);
    let last_id = ALL_ITEMS.len() as i64 - 1;
    if let Some(ids) = grid.plain_cells(size, 0, last_id) {
        for (cell, &id) in board.cells_mut().iter_mut().zip(&ids) {
            *cell = id as u8;
        }
        return Ok(board);
    }
    grid.each_cell(path, size, whose, |r, c, id, cell_path| {
        let item = u8::try_from(id)
            .ok()
            .and_then(Item::from_id)
            .ok_or_else(|| {
                bad(
                    cell_path(),
                    format!("unknown item id {id} (ids are 0..=13)"),
                )
            })?;
        board.set(Position::new(r as u8, c as u8), item);
        Ok(())
    })?;
    Ok(board)
}
