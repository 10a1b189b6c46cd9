//! What a seat plays in one step of a radio game as the network protocols carry it: an
//! action id alone, or `[action, word, word]` — the form of the reference's radio action
//! space `Tuple(Discrete(6), Discrete(8), Discrete(8))` — read from and written to JSON in
//! one place for the WebSocket and HTTP protocols and `/act`.

use crate::action::Action;
use crate::config::{RADIO_NUM_WORDS, RADIO_VOCAB_SIZE};
use crate::state::Message;
use serde_json::Value;

/// One seat's play of one step: its action and, in radio games, the words it sends.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Move {
    pub action: Action,
    /// `None`: the seat sent a bare action id (silence).
    pub message: Option<Message>,
}

impl Move {
    /// A move without words.
    pub fn silent(action: Action) -> Move {
        Move {
            action,
            message: None,
        }
    }

    /// Reads a move as clients write one: an action id 0..=5 (an integer, or a whole
    /// float as some JSON encoders write it), `[action]` (silence, as the reference takes
    /// a one-item action), or `[action, word, word]` with words 0..=7. The error says what
    /// is wrong.
    pub fn from_json(v: &Value) -> Result<Move, String> {
        match v {
            Value::Array(items) => {
                let Some(first) = items.first() else {
                    return Err("an empty list is not an action".into());
                };
                let action =
                    action_of(first).ok_or_else(|| format!("{first} is not an action id 0..=5"))?;
                match &items[1..] {
                    [] => Ok(Move::silent(action)),
                    [w1, w2] => Ok(Move {
                        action,
                        message: Some([word_of(w1)?, word_of(w2)?]),
                    }),
                    rest => Err(format!(
                        "a radio action is [action, word, word]: {} words given, {RADIO_NUM_WORDS} expected",
                        rest.len()
                    )),
                }
            }
            other => action_of(other).map(Move::silent).ok_or_else(|| {
                format!("{other} is not an action id 0..=5 or [action, word, word]")
            }),
        }
    }

    /// The move as the reference's agents answer: the bare id when silent, else
    /// `[action, word, word]`.
    pub fn to_json(self) -> Value {
        match self.message {
            None => Value::from(self.action.id()),
            Some([w1, w2]) => Value::from(vec![self.action.id(), w1, w2]),
        }
    }
}

/// An integer (or whole float) as an id below `n`.
fn id_below(v: &Value, n: u8) -> Option<u8> {
    let id = match v.as_u64() {
        Some(i) => i,
        None => {
            let f = v.as_f64()?;
            if f.fract() != 0.0 || f < 0.0 {
                return None;
            }
            f as u64
        }
    };
    u8::try_from(id).ok().filter(|&i| i < n)
}

/// An action id 0..=5.
pub fn action_of(v: &Value) -> Option<Action> {
    id_below(v, 6).and_then(Action::from_id)
}

fn word_of(v: &Value) -> Result<u8, String> {
    id_below(v, RADIO_VOCAB_SIZE)
        .ok_or_else(|| format!("{v} is not a word 0..={}", RADIO_VOCAB_SIZE - 1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn ids_lists_and_words_are_read_and_bad_ones_named() {
        assert_eq!(Move::from_json(&json!(5)), Ok(Move::silent(Action::Bomb)));
        assert_eq!(Move::from_json(&json!(2.0)), Ok(Move::silent(Action::Down)));
        assert_eq!(Move::from_json(&json!([3])), Ok(Move::silent(Action::Left)));
        let talk = Move {
            action: Action::Up,
            message: Some([7, 0]),
        };
        assert_eq!(Move::from_json(&json!([1, 7, 0])), Ok(talk));
        assert_eq!(talk.to_json(), json!([1, 7, 0]));
        assert_eq!(Move::silent(Action::Right).to_json(), json!(4));
        for (bad, says) in [
            (json!(6), "6 is not an action id"),
            (json!(-1), "-1 is not an action id"),
            (json!(1.5), "1.5 is not an action id"),
            (json!("1"), "\"1\" is not an action id"),
            (json!([]), "empty list"),
            (json!([1, 8, 0]), "8 is not a word 0..=7"),
            (json!([1, 2]), "1 words given"),
            (json!([1, 2, 3, 4]), "3 words given"),
            (json!([9, 1, 1]), "9 is not an action id"),
        ] {
            let e = Move::from_json(&bad).unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }
}
