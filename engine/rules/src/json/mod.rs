//! The reference's JSON forms: the game state of `Pomme.get_json_info()` (each value a JSON
//! string) and its decoded form (`state.rs`), and observations as `PommermanJSONEncoder`
//! writes them for HTTP agents (`observation.rs`). Output is formatted as Python's
//! `json.dumps` formats it (`", "` and `": "`), so it matches the reference byte for byte.
//! Input is read through the captures of `capture.rs`, from text and from parsed values
//! alike (observation text through the byte scanner of `scan.rs` where it can), and every
//! error names the field that is wrong.

mod capture;
mod observation;
mod scan;
mod state;

pub use observation::ItemNames;
pub use state::STATE_KEYS;

use crate::position::Position;
use serde::Serialize;
use std::io;

/// Bad JSON input: the text does not parse, or a field holds a value the game cannot take.
#[derive(Debug, thiserror::Error)]
pub enum JsonError {
    #[error("invalid JSON: {0}")]
    Syntax(#[from] serde_json::Error),
    #[error("{field}: {problem}")]
    Field { field: String, problem: String },
}

fn bad(field: impl Into<String>, problem: impl Into<String>) -> JsonError {
    JsonError::Field {
        field: field.into(),
        problem: problem.into(),
    }
}

/// The formatting of Python's `json.dumps` with default separators.
#[derive(Clone, Copy, Default)]
pub struct PyFormatter;

impl serde_json::ser::Formatter for PyFormatter {
    fn begin_array_value<W: ?Sized + io::Write>(
        &mut self,
        w: &mut W,
        first: bool,
    ) -> io::Result<()> {
        if first {
            Ok(())
        } else {
            w.write_all(b", ")
        }
    }
    fn begin_object_key<W: ?Sized + io::Write>(
        &mut self,
        w: &mut W,
        first: bool,
    ) -> io::Result<()> {
        if first {
            Ok(())
        } else {
            w.write_all(b", ")
        }
    }
    fn begin_object_value<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        w.write_all(b": ")
    }
}

/// `value` as Python's `json.dumps(value)` writes it.
pub fn to_py_string<T: Serialize + ?Sized>(value: &T) -> String {
    let mut out = Vec::with_capacity(256);
    let mut ser = serde_json::Serializer::with_formatter(&mut out, PyFormatter);
    value
        .serialize(&mut ser)
        .expect("serializing to memory cannot fail");
    String::from_utf8(out).expect("serde_json writes UTF-8")
}

/// A position as the reference writes one: `[row, col]`.
fn pos(p: Position) -> [u8; 2] {
    [p.row, p.col]
}
