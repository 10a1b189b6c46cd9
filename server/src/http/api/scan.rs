//! A fast split of JSON text into the raw text of an object's members or an array's items,
//! without parsing the values (each is parsed, strictly, by whoever reads it). An
//! observation is most of a request; skipping it with serde costs as much as reading it.
//! Also [`kind_of`]: what kind of JSON value a raw value is, for error messages.

/// What kind of JSON value `raw` holds, for error messages.
pub fn kind_of(raw: &str) -> &'static str {
    match raw.trim_start().as_bytes().first() {
        Some(b'"') => "a string",
        Some(b'{') => "an object",
        Some(b'[') => "a list",
        Some(b't' | b'f') => "a boolean",
        Some(b'n') => "null",
        _ => "a number",
    }
}

/// Bytes that open or close a nested value or a string.
static SPECIAL: [bool; 256] = {
    let mut t = [false; 256];
    t[b'"' as usize] = true;
    t[b'{' as usize] = true;
    t[b'}' as usize] = true;
    t[b'[' as usize] = true;
    t[b']' as usize] = true;
    t
};

fn ws(b: &[u8], mut i: usize) -> usize {
    while i < b.len() && matches!(b[i], b' ' | b'\t' | b'\n' | b'\r') {
        i += 1;
    }
    i
}

const EOF: &str = "invalid JSON body: it ends too early";

/// The index just past the string starting at `b[i] == '"'`.
fn string_end(b: &[u8], mut i: usize) -> Result<usize, String> {
    i += 1;
    while i < b.len() {
        match b[i] {
            b'"' => return Ok(i + 1),
            b'\\' => i += 2,
            _ => i += 1,
        }
    }
    Err(EOF.into())
}

/// The index of the first [`SPECIAL`] byte at or after `b[j]` (`b.len()` if none): with
/// SSE2 16 bytes at a time (an observation's grids hold one about every 50 bytes).
#[cfg(target_arch = "x86_64")]
#[inline]
fn next_special(b: &[u8], mut j: usize) -> usize {
    use std::arch::x86_64::*;
    while j + 16 <= b.len() {
        // SAFETY: every x86_64 target has SSE2, the intrinsics' only requirement, and the
        // unaligned load reads b[j..j + 16], which lies in `b`.
        let mask = unsafe {
            let v = _mm_loadu_si128(b.as_ptr().add(j).cast());
            let eq = |c: u8| _mm_cmpeq_epi8(v, _mm_set1_epi8(c as i8));
            let m = _mm_or_si128(
                _mm_or_si128(eq(b'"'), _mm_or_si128(eq(b'{'), eq(b'}'))),
                _mm_or_si128(eq(b'['), eq(b']')),
            );
            _mm_movemask_epi8(m)
        };
        if mask != 0 {
            return j + mask.trailing_zeros() as usize;
        }
        j += 16;
    }
    next_special_bytewise(b, j)
}

/// [`next_special`] a byte at a time (the tail, and targets without SSE2).
#[inline]
fn next_special_bytewise(b: &[u8], mut j: usize) -> usize {
    while j < b.len() && !SPECIAL[b[j] as usize] {
        j += 1;
    }
    j
}

#[cfg(not(target_arch = "x86_64"))]
use next_special_bytewise as next_special;

/// The index just past the value starting at `b[i]`.
fn value_end(b: &[u8], i: usize) -> Result<usize, String> {
    match b.get(i) {
        None => Err(EOF.into()),
        Some(b'"') => string_end(b, i),
        Some(b'{' | b'[') => {
            let mut depth = 0usize;
            let mut j = i;
            loop {
                j = next_special(b, j);
                let Some(&c) = b.get(j) else { break };
                match c {
                    b'"' => {
                        j = string_end(b, j)?;
                        continue;
                    }
                    b'{' | b'[' => depth += 1,
                    _ => {
                        depth -= 1;
                        if depth == 0 {
                            return Ok(j + 1);
                        }
                    }
                }
                j += 1;
            }
            Err(EOF.into())
        }
        Some(_) => {
            let mut j = i;
            while j < b.len() && !matches!(b[j], b',' | b'}' | b']' | b' ' | b'\t' | b'\n' | b'\r')
            {
                j += 1;
            }
            Ok(j)
        }
    }
}

fn unexpected(b: &[u8], i: usize, wanted: &str) -> String {
    match b.get(i) {
        Some(&c) => format!(
            "invalid JSON body: expected {wanted} at byte {i}, found '{}'",
            c.escape_ascii()
        ),
        None => EOF.into(),
    }
}

/// The raw values of the members `names` of the JSON object `text` (`None` where
/// absent). With `strict`, another member is an error; a repeated one always is.
pub fn object_fields<'a, const N: usize>(
    text: &'a str,
    names: [&str; N],
    strict: bool,
) -> Result<[Option<&'a str>; N], String> {
    let b = text.as_bytes();
    let mut out = [None; N];
    let mut i = ws(b, 0);
    if b.get(i) != Some(&b'{') {
        return Err(unexpected(b, i, "'{'"));
    }
    i = ws(b, i + 1);
    if b.get(i) == Some(&b'}') {
        i += 1;
    } else {
        loop {
            if b.get(i) != Some(&b'"') {
                return Err(unexpected(b, i, "a member name"));
            }
            let end = string_end(b, i)?;
            let raw_key = &text[i..end];
            let key: std::borrow::Cow<str> = if raw_key.contains('\\') {
                serde_json::from_str(raw_key).map_err(|e| format!("invalid JSON body: {e}"))?
            } else {
                raw_key[1..raw_key.len() - 1].into()
            };
            i = ws(b, end);
            if b.get(i) != Some(&b':') {
                return Err(unexpected(b, i, "':'"));
            }
            i = ws(b, i + 1);
            let vend = value_end(b, i)?;
            if vend == i {
                return Err(unexpected(b, i, "a value"));
            }
            match names.iter().position(|n| *n == key) {
                Some(k) if out[k].is_some() => {
                    return Err(format!("duplicate field `{key}`"));
                }
                Some(k) => out[k] = Some(&text[i..vend]),
                None if strict => {
                    let all: Vec<String> = names.iter().map(|n| format!("`{n}`")).collect();
                    return Err(format!(
                        "unknown field `{key}`, expected one of {}",
                        all.join(", ")
                    ));
                }
                None => {}
            }
            i = ws(b, vend);
            match b.get(i) {
                Some(b',') => i = ws(b, i + 1),
                Some(b'}') => {
                    i += 1;
                    break;
                }
                _ => return Err(unexpected(b, i, "',' or '}'")),
            }
        }
    }
    i = ws(b, i);
    if i != b.len() {
        return Err(unexpected(b, i, "the end of the body"));
    }
    Ok(out)
}

/// The raw items of the JSON array `text`.
pub fn array_items(text: &str) -> Result<Vec<&str>, String> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = ws(b, 0);
    if b.get(i) != Some(&b'[') {
        return Err(unexpected(b, i, "'['"));
    }
    i = ws(b, i + 1);
    if b.get(i) == Some(&b']') {
        return Ok(out);
    }
    loop {
        let end = value_end(b, i)?;
        if end == i {
            return Err(unexpected(b, i, "a value"));
        }
        out.push(&text[i..end]);
        i = ws(b, end);
        match b.get(i) {
            Some(b',') => i = ws(b, i + 1),
            Some(b']') => return Ok(out),
            _ => return Err(unexpected(b, i, "',' or ']'")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn members_and_items_are_split_raw() {
        let t = r#" { "agent" : "a\"b", "obs": {"x": [1, {"y": "}]"}], "z": null},
            "n\u0061me": 3 } "#;
        let [agent, obs, name, none] =
            object_fields(t, ["agent", "obs", "name", "none"], true).unwrap();
        assert_eq!(agent, Some(r#""a\"b""#));
        assert_eq!(obs, Some(r#"{"x": [1, {"y": "}]"}], "z": null}"#));
        assert_eq!(name, Some("3"));
        assert_eq!(none, None);
        assert_eq!(object_fields("{}", ["a"], true).unwrap(), [None]);
        assert_eq!(
            array_items(r#"[1, "a,]", [2, 3], {"b": []}]"#).unwrap(),
            ["1", r#""a,]""#, "[2, 3]", r#"{"b": []}"#]
        );
        assert!(array_items("[]").unwrap().is_empty());
    }

    #[test]
    fn the_vector_scan_finds_what_the_bytewise_one_does() {
        // Specials at every place of a 16-byte block and across blocks, and long runs
        // without any.
        let mut text = String::new();
        for gap in 0..40 {
            text.push_str(&"0.0, ".repeat(gap / 5));
            text.push_str(&" 7".repeat(gap % 5));
            text.push(['"', '{', '}', '[', ']'][gap % 5]);
        }
        text.push_str(&"1".repeat(37));
        let b = text.as_bytes();
        for j in 0..=b.len() {
            assert_eq!(next_special(b, j), next_special_bytewise(b, j), "from {j}");
        }
    }

    #[test]
    fn broken_text_is_refused() {
        for t in [
            "{",
            "{\"a\"",
            "{\"a\": }",
            "{\"a\" 1}",
            "{\"a\": 1,}",
            "{\"a\": 1} x",
            "{\"a\": [1, 2}",
            "{\"a\": \"x}",
            "{a: 1}",
        ] {
            assert!(object_fields(t, ["a"], true).is_err(), "{t}");
        }
        assert_eq!(
            object_fields("{\"a\": 1, \"a\": 2}", ["a"], true).unwrap_err(),
            "duplicate field `a`"
        );
        assert!(object_fields("{\"b\": 1}", ["a"], true)
            .unwrap_err()
            .starts_with("unknown field `b`"));
        assert_eq!(object_fields("{\"b\": 1}", ["a"], false).unwrap(), [None]);
        for t in ["[", "[1,", "[1 2]", "[,]"] {
            assert!(array_items(t).is_err(), "{t}");
        }
    }
}
