//! A byte scanner that fills the captures of `capture.rs` straight from JSON text, for the
//! observation hot path (`/act`): serde's generic visitor machinery cost most of an
//! observation's read. It takes only the plain shapes the reference sends — numbers
//! without exponents, strings without escapes, grids and lists within a capture's bounds
//! — and gives up ([`Bail`]) on anything else, valid or not; the caller then reads the
//! text through serde, so the values accepted and the errors given stay serde's. Whatever
//! it does take is valid JSON and yields the very captures serde's reading would.

use super::capture::{Grid, List, Row, Scalar};
use crate::config::MAX_BOARD_SIZE;
use arrayvec::ArrayVec;
use std::borrow::Cow;

/// The scanner met something it leaves to serde.
#[derive(Debug)]
pub(super) struct Bail;

/// Deepest nesting skipped in a value no capture reads (serde's own limit is 128).
const MAX_DEPTH: usize = 100;

/// A position in JSON text.
pub(super) struct Scanner<'a> {
    text: &'a str,
    at: usize,
}

impl<'a> Scanner<'a> {
    pub(super) fn new(text: &'a str) -> Self {
        Scanner { text, at: 0 }
    }

    fn bytes(&self) -> &'a [u8] {
        self.text.as_bytes()
    }

    /// The next byte after JSON whitespace, not consumed.
    fn peek(&mut self) -> Option<u8> {
        while let Some(&b) = self.bytes().get(self.at) {
            if !matches!(b, b' ' | b'\t' | b'\n' | b'\r') {
                return Some(b);
            }
            self.at += 1;
        }
        None
    }

    /// Consumes `b` if it comes next (after whitespace).
    fn eat(&mut self, b: u8) -> bool {
        let next = self.peek() == Some(b);
        self.at += next as usize;
        next
    }

    fn expect(&mut self, b: u8) -> Result<(), Bail> {
        self.eat(b).then_some(()).ok_or(Bail)
    }

    /// Only whitespace is left.
    pub(super) fn end(&mut self) -> Result<(), Bail> {
        self.peek().map_or(Ok(()), |_| Err(Bail))
    }

    /// The elements of a list, each read by `each`.
    fn list(&mut self, mut each: impl FnMut(&mut Self) -> Result<(), Bail>) -> Result<(), Bail> {
        self.expect(b'[')?;
        if self.eat(b']') {
            return Ok(());
        }
        loop {
            each(self)?;
            if !self.eat(b',') {
                return self.expect(b']');
            }
        }
    }

    /// The entries of an object, each value read by `each` given its key.
    pub(super) fn object(
        &mut self,
        mut each: impl FnMut(&mut Self, &'a str) -> Result<(), Bail>,
    ) -> Result<(), Bail> {
        self.expect(b'{')?;
        if self.eat(b'}') {
            return Ok(());
        }
        loop {
            let key = self.string()?;
            self.expect(b':')?;
            each(self, key)?;
            if !self.eat(b',') {
                return self.expect(b'}');
            }
        }
    }

    /// A string without escapes or control characters.
    fn string(&mut self) -> Result<&'a str, Bail> {
        if self.peek() != Some(b'"') {
            return Err(Bail);
        }
        let start = self.at + 1;
        let len = self.bytes()[start..]
            .iter()
            .position(|&b| b == b'"' || b == b'\\' || b < 0x20)
            .ok_or(Bail)?;
        if self.bytes()[start + len] != b'"' {
            return Err(Bail);
        }
        self.at = start + len + 1;
        // Both ends are ASCII quotes, so the slice lies on character boundaries.
        Ok(&self.text[start..start + len])
    }

    /// A number without an exponent, as serde_json reads it: an integer as `Int` (`-0` as
    /// the float `-0.0`), a fraction as `Float`. Fractions other than zeros (`9.0`) and
    /// integers of more than 15 digits are left to serde, whose float parsing they would
    /// need to match.
    fn number(&mut self) -> Result<Scalar<'a>, Bail> {
        self.peek();
        let b = self.bytes();
        let negative = b.get(self.at) == Some(&b'-');
        let start = self.at + negative as usize;
        let digits = b[start..].iter().take_while(|c| c.is_ascii_digit()).count();
        // JSON has no leading zeros; 15 digits keep the value exact in an f64.
        if digits == 0 || digits > 15 || (digits > 1 && b[start] == b'0') {
            return Err(Bail);
        }
        let magnitude = b[start..start + digits]
            .iter()
            .fold(0i64, |n, c| n * 10 + i64::from(c - b'0'));
        let (end, fraction) = zeros_after(b, start + digits)?;
        self.at = end;
        Ok(match (negative, fraction || (negative && magnitude == 0)) {
            (false, false) => Scalar::Int(magnitude),
            (true, false) => Scalar::Int(-magnitude),
            (false, true) => Scalar::Float(magnitude as f64),
            (true, true) => Scalar::Float(-(magnitude as f64)),
        })
    }

    /// A value that is not a list or an object.
    fn scalar(&mut self) -> Result<Scalar<'a>, Bail> {
        match self.peek().ok_or(Bail)? {
            b'"' => self.string().map(|s| Scalar::Str(Cow::Borrowed(s))),
            b'-' | b'0'..=b'9' => self.number(),
            b't' => self.word("true", Scalar::Bool(true)),
            b'f' => self.word("false", Scalar::Bool(false)),
            b'n' => self.word("null", Scalar::Other("null")),
            _ => Err(Bail),
        }
    }

    /// `value` if the literal `word` comes next.
    fn word(&mut self, word: &str, value: Scalar<'a>) -> Result<Scalar<'a>, Bail> {
        if !self.text[self.at..].starts_with(word) {
            return Err(Bail);
        }
        self.at += word.len();
        Ok(value)
    }

    /// A grid row of at most [`MAX_BOARD_SIZE`] whole numbers in `i16`'s range, into
    /// `cells`; its length (a row with any other cell is left to serde, which keeps the
    /// cell for its error).
    fn row(&mut self, cells: &mut [i16; MAX_BOARD_SIZE]) -> Result<usize, Bail> {
        if self.peek() == Some(b'[') {
            if let Some((len, end)) = self.uniform_row(cells) {
                self.at = end;
                return Ok(len);
            }
        }
        self.cells_one_by_one(cells)
    }

    /// A grid row read cell by cell, into `cells`: its length.
    fn cells_one_by_one(&mut self, cells: &mut [i16; MAX_BOARD_SIZE]) -> Result<usize, Bail> {
        let mut len = 0;
        self.list(|s| {
            *cells.get_mut(len).ok_or(Bail)? = s.cell()?;
            len += 1;
            Ok(())
        })?;
        Ok(len)
    }

    /// A grid cell: what [`Scanner::number`] reads, when it is a whole number in `i16`'s
    /// range (an integer, or a fraction of zeros such as `2.0`), in one pass over the
    /// digits; anything else is left to serde. (Six digits or more without a leading zero
    /// are out of range, so five bound the loop.)
    #[inline]
    fn cell(&mut self) -> Result<i16, Bail> {
        self.peek();
        let b = self.bytes();
        // Nearly every cell the reference writes is one digit, bare or with one zero after
        // the point (`5`, `0.0`), before a separator: taken in one look at four bytes.
        if let Some(&[d, n1, n2, n3]) = b.get(self.at..self.at + 4) {
            let sep = |c: u8| matches!(c, b',' | b']' | b' ');
            if d.is_ascii_digit() {
                let len = if sep(n1) {
                    1
                } else if n1 == b'.' && n2 == b'0' && sep(n3) {
                    3
                } else {
                    0
                };
                if len > 0 {
                    self.at += len;
                    return Ok(i16::from(d - b'0'));
                }
            }
        }
        let negative = b.get(self.at) == Some(&b'-');
        let start = self.at + negative as usize;
        let mut end = start;
        let mut magnitude = 0i32;
        while let Some(digit) = b.get(end).map(|c| c.wrapping_sub(b'0')).filter(|&d| d <= 9) {
            if end - start == 5 {
                return Err(Bail);
            }
            magnitude = magnitude * 10 + i32::from(digit);
            end += 1;
        }
        if end == start || (end - start > 1 && b[start] == b'0') {
            return Err(Bail);
        }
        let (end, _) = zeros_after(b, end)?;
        let cell =
            i16::try_from(if negative { -magnitude } else { magnitude }).map_err(|_| Bail)?;
        self.at = end;
        Ok(cell)
    }

    /// The row at `[` when all its cells are one digit written alike, the way the reference
    /// (`[0, 1, 0]`, `[0.0, 2.0]`) and serde (`[0,1,0]`, `[0.0,2.0]`) write nearly every
    /// row: its length and where it ends. The first cell's fraction and separator fix the
    /// stride, and every cell is then one look at its digit and the four bytes after it,
    /// instead of a cell, a separator and whitespace read in turn. `None` for any other row
    /// (nothing is consumed), which [`Scanner::row`] then reads cell by cell.
    #[inline]
    fn uniform_row(&self, cells: &mut [i16; MAX_BOARD_SIZE]) -> Option<(usize, usize)> {
        let b = self.bytes();
        // The four bytes from `at`, zeros past the end (which no form takes).
        let word = |at: usize| match b.get(at..at + 4) {
            Some(&[b0, b1, b2, b3]) => u32::from_le_bytes([b0, b1, b2, b3]),
            _ => {
                let mut w = [0; 4];
                for (w, &byte) in w.iter_mut().zip(b.get(at..).unwrap_or_default()) {
                    *w = byte;
                }
                u32::from_le_bytes(w)
            }
        };
        // (bytes after a digit, their mask, the same bytes before the row's end, mask),
        // longest first: `.0, ` also starts with `.0,`.
        const FORMS: [(&[u8; 4], u32, &[u8; 4], u32); 4] = [
            (b".0, ", 0xffff_ffff, b".0]\0", 0x00ff_ffff),
            (b".0,\0", 0x00ff_ffff, b".0]\0", 0x00ff_ffff),
            (b", \0\0", 0x0000_ffff, b"]\0\0\0", 0x0000_00ff),
            (b",\0\0\0", 0x0000_00ff, b"]\0\0\0", 0x0000_00ff),
        ];
        let first = self.at + 1;
        if first >= b.len() {
            return None;
        }
        let after_first = word(first + 1);
        let &(sep, sep_mask, end, end_mask) = FORMS
            .iter()
            .find(|(sep, mask, ..)| after_first & mask == u32::from_le_bytes(**sep))?;
        let (sep, end) = (u32::from_le_bytes(*sep), u32::from_le_bytes(*end));
        let stride = 1 + (sep_mask.count_ones() / 8) as usize;
        let end_len = (end_mask.count_ones() / 8) as usize;
        let mut at = first;
        for (len, cell) in cells.iter_mut().enumerate() {
            let digit = b[at].wrapping_sub(b'0');
            if digit > 9 {
                return None;
            }
            *cell = i16::from(digit);
            let after = word(at + 1);
            if after & sep_mask == sep {
                at += stride;
                // A separator that ends the text leaves no cell to read.
                if at >= b.len() {
                    return None;
                }
            } else if after & end_mask == end {
                return Some((len + 1, at + 1 + end_len));
            } else {
                return None;
            }
        }
        None
    }

    /// Skips any value, checking its syntax as far as this scanner reads.
    pub(super) fn skip(&mut self, depth: usize) -> Result<(), Bail> {
        if depth > MAX_DEPTH {
            return Err(Bail);
        }
        match self.peek().ok_or(Bail)? {
            b'[' => self.list(|s| s.skip(depth + 1)),
            b'{' => self.object(|s, _| s.skip(depth + 1)),
            _ => self.scalar().map(drop),
        }
    }
}

/// Where a number whose digits end at `b[end]` ends, and whether it has a fraction: only a
/// fraction of zeros (`2.0`, `2.00`) and no exponent are taken.
#[inline]
fn zeros_after(b: &[u8], end: usize) -> Result<(usize, bool), Bail> {
    let mut end = end;
    let fraction = b.get(end) == Some(&b'.');
    if fraction {
        let zeros = b[end + 1..].iter().take_while(|&&c| c == b'0').count();
        end += 1 + zeros;
        if zeros == 0 || b.get(end).is_some_and(u8::is_ascii_digit) {
            return Err(Bail);
        }
    }
    if matches!(b.get(end), Some(b'e' | b'E')) {
        return Err(Bail);
    }
    Ok((end, fraction))
}

/// A capture the scanner reads.
pub(super) trait Scan<'a>: Sized {
    fn scan(s: &mut Scanner<'a>) -> Result<Self, Bail>;
}

impl<'a> Scan<'a> for Scalar<'a> {
    fn scan(s: &mut Scanner<'a>) -> Result<Self, Bail> {
        s.scalar()
    }
}

/// A list of at most `N` scalars.
impl<'a, const N: usize> Scan<'a> for List<'a, N> {
    fn scan(s: &mut Scanner<'a>) -> Result<Self, Bail> {
        let mut items = ArrayVec::new();
        s.list(|s| items.try_push(s.scalar()?).map_err(|_| Bail))?;
        Ok(List::Of(items.len(), items))
    }
}

/// A grid of at most [`MAX_BOARD_SIZE`] rows.
impl<'a> Scan<'a> for Grid {
    fn scan(s: &mut Scanner<'a>) -> Result<Self, Bail> {
        let mut rows = [Row::Not("missing"); MAX_BOARD_SIZE];
        let mut len = 0;
        s.list(|s| {
            // Read in place: a row built cell by cell and then copied whole is read back
            // before its small stores land.
            let row = rows.get_mut(len).ok_or(Bail)?;
            *row = Row::Cells {
                len: 0,
                cells: [0; MAX_BOARD_SIZE],
                bad: None,
            };
            if let Row::Cells { len, cells, .. } = row {
                *len = s.row(cells)?;
            }
            len += 1;
            Ok(())
        })?;
        Ok(Grid::Rows { len, rows })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The row at the start of `text` read at a fixed stride, with where it ends.
    fn uniform(text: &str) -> Option<(Vec<i16>, usize)> {
        let mut cells = [0; MAX_BOARD_SIZE];
        let (len, end) = Scanner::new(text).uniform_row(&mut cells)?;
        Some((cells[..len].to_vec(), end))
    }

    #[test]
    fn rows_written_alike_are_read_at_a_stride_and_others_cell_by_cell() {
        // The reference's two forms and serde's two, with what follows a row in a grid.
        for (text, row) in [
            ("[0, 1, 2]]", "[0, 1, 2]"),
            ("[0.0, 9.0, 2.0], [", "[0.0, 9.0, 2.0]"),
            ("[0,1,2],[", "[0,1,2]"),
            ("[0.0,9.0,2.0]]}", "[0.0,9.0,2.0]"),
            ("[3, 4]}", "[3, 4]"),
            ("[0,1]", "[0,1]"),
            ("[5.0, 6.0]", "[5.0, 6.0]"),
        ] {
            let (cells, end) = uniform(text).unwrap_or_else(|| panic!("{text}"));
            let mut slow = [0; MAX_BOARD_SIZE];
            let mut s = Scanner::new(text);
            let len = s.cells_one_by_one(&mut slow).unwrap();
            assert_eq!(cells, slow[..len].to_vec(), "{text}");
            assert_eq!(end, s.at, "{text}");
            assert_eq!(&text[..end], row);
        }
        // Anything else is left to the cell-by-cell reading: other numbers, mixed forms,
        // other whitespace, a row of one cell, more cells than a board has, a row cut
        // short.
        for text in [
            "[10, 1]]",
            "[0.5, 1.0]]",
            "[0.00, 1.00]]",
            "[0, 1.0]]",
            "[0.0, 1]]",
            "[0,1, 2]]",
            "[0, 1 ]]",
            "[0,  1]]",
            "[ 0, 1]]",
            "[0,\t1]]",
            "[-1, 1]]",
            "[1e0, 1]]",
            "[0]]]]]",
            "[0,0,0,0,0,0,0,0,0,0,0,0,0,0,0]]",
            "[0, 1",
            "[0, 1.",
            "[0,",
            "[",
        ] {
            assert_eq!(uniform(text), None, "{text}");
        }
    }
}
