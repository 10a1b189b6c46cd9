//! The order in which CPython iterates a `set` of pairs of ints, which the reference's
//! boards depend on: `utility.make_board` keeps its free cells in a set of `(row, col)`
//! tuples and `random.sample` turns that set into a tuple, in iteration order, before it
//! draws an index.
//!
//! What this follows, as CPython 3.8 to 3.10 behave on 64-bit builds (written from their
//! documented hash and set rules, not from their code):
//! - `hash(int)` is the int itself, reduced modulo 2**61 - 1 with its sign, and -1 becomes
//!   -2; ints and tuples of ints are not randomized by `PYTHONHASHSEED`.
//! - `hash(tuple)` is the xxHash-style accumulation of 3.8 onwards (before 3.8 it was a
//!   different function, and so were the boards).
//! - `set(list)` adds the list's items one by one into a table of 8 slots; a new key goes
//!   to the first empty slot of its probe sequence: the slot `hash & mask`, then, when they
//!   fit below the table's end, the 9 slots after it, then the next slot
//!   `(i * 5 + 1 + perturb) & mask` with `perturb` (the hash as unsigned) shifted right 5
//!   bits each round. When the filled slots reach 3/5 of the mask, the table is remade at
//!   the smallest power of two above four times the keys (twice beyond 50,000 keys), and
//!   the keys go in again in the old table's slot order (the same probe sequence).
//! - Iteration walks the table's slots in order. `remove` leaves a dummy in its slot and
//!   never moves or resizes anything, so removing keys keeps the others' order.

/// The modulus of CPython's int hash on 64-bit builds, 2**61 - 1.
const HASH_MODULUS: u64 = (1 << 61) - 1;
const XXPRIME_1: u64 = 11_400_714_785_074_694_791;
const XXPRIME_2: u64 = 14_029_467_366_897_019_727;
const XXPRIME_5: u64 = 2_870_177_450_012_600_261;
/// Slots probed one after another before the probe jumps.
const LINEAR_PROBES: usize = 9;
const PERTURB_SHIFT: u32 = 5;
/// The slots of a new set's table.
const MIN_SIZE: usize = 8;

/// CPython's `hash(v)` of an int.
pub fn int_hash(v: i64) -> i64 {
    let reduced = (v.unsigned_abs() % HASH_MODULUS) as i64;
    let h = if v < 0 { -reduced } else { reduced };
    // -1 is CPython's error value for hashes.
    if h == -1 {
        -2
    } else {
        h
    }
}

/// CPython's `hash((a, b))` of a pair of ints (3.8 onwards, 64-bit builds).
pub fn pair_hash(a: i64, b: i64) -> i64 {
    let mut acc = XXPRIME_5;
    for lane in [int_hash(a), int_hash(b)] {
        acc = acc.wrapping_add((lane as u64).wrapping_mul(XXPRIME_2));
        acc = acc.rotate_left(31);
        acc = acc.wrapping_mul(XXPRIME_1);
    }
    // The length, mixed so that `hash(())` kept its historical value.
    acc = acc.wrapping_add(2 ^ (XXPRIME_5 ^ 3_527_539));
    if acc == u64::MAX {
        return 1_546_275_796;
    }
    acc as i64
}

/// The order in which `set(keys)` iterates, as indices into `keys`: each distinct pair
/// once, where CPython's table puts it (a repeated pair keeps its first index, as a set
/// keeps the first of equal keys).
pub fn iteration_order(keys: &[(i64, i64)]) -> Vec<usize> {
    let mut table = Table::new();
    for (index, &(a, b)) in keys.iter().enumerate() {
        table.add(keys, index, pair_hash(a, b));
    }
    table
        .slots
        .iter()
        .filter_map(|s| s.map(|(k, _)| k))
        .collect()
}

/// A set's table: each slot empty or a key's index with its hash. No dummies: the table
/// is only added to here.
struct Table {
    slots: Vec<Option<(usize, i64)>>,
    fill: usize,
}

impl Table {
    fn new() -> Table {
        Table {
            slots: vec![None; MIN_SIZE],
            fill: 0,
        }
    }

    /// `set.add`: nothing when an equal key is in the table, else the first empty slot of
    /// the key's probe sequence, and a bigger table once the filled slots reach 3/5.
    fn add(&mut self, keys: &[(i64, i64)], index: usize, hash: i64) {
        let mask = self.slots.len() - 1;
        let found = probe(mask, hash, |slot| match self.slots[slot] {
            None => Some(slot),
            Some((k, h)) if h == hash && keys[k] == keys[index] => Some(usize::MAX),
            Some(_) => None,
        });
        if found == usize::MAX {
            return;
        }
        self.slots[found] = Some((index, hash));
        self.fill += 1;
        if self.fill * 5 >= mask * 3 {
            let used = self.fill;
            self.resize(if used > 50_000 { used * 2 } else { used * 4 });
        }
    }

    /// The table remade with the smallest power of two above `min_used` slots (at least
    /// 8), its keys inserted again in slot order.
    fn resize(&mut self, min_used: usize) {
        let mut size = MIN_SIZE;
        while size <= min_used {
            size <<= 1;
        }
        let old = std::mem::replace(&mut self.slots, vec![None; size]);
        let mask = size - 1;
        for (k, h) in old.into_iter().flatten() {
            let slot = probe(mask, h, |slot| self.slots[slot].is_none().then_some(slot));
            self.slots[slot] = Some((k, h));
        }
    }
}

/// Walks the probe sequence of `hash` in a table of `mask + 1` slots until `stop` answers
/// for a slot, and returns that answer. The table always has empty slots, so it ends.
fn probe(mask: usize, hash: i64, mut stop: impl FnMut(usize) -> Option<usize>) -> usize {
    let mut perturb = hash as u64;
    let mut i = (hash as u64 as usize) & mask;
    loop {
        let run = if i + LINEAR_PROBES <= mask {
            LINEAR_PROBES
        } else {
            0
        };
        for slot in i..=i + run {
            if let Some(answer) = stop(slot) {
                return answer;
            }
        }
        perturb >>= PERTURB_SHIFT;
        i = ((i as u64)
            .wrapping_mul(5)
            .wrapping_add(1)
            .wrapping_add(perturb) as usize)
            & mask;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hashes_are_cpythons() {
        // `hash(...)` in CPython 3.9 (64-bit).
        assert_eq!(int_hash(5), 5);
        assert_eq!(int_hash(-1), -2);
        assert_eq!(int_hash(-7), -7);
        assert_eq!(int_hash(1 << 61), 1);
        assert_eq!(int_hash(i64::MIN), -4);
        assert_eq!(pair_hash(0, 1), -1_950_498_447_580_522_560);
        assert_eq!(pair_hash(1, 2), -3_550_055_125_485_641_917);
        assert_eq!(pair_hash(10, 3), 342_195_869_984_854_295);
        assert_eq!(pair_hash(-1, 5), 7_913_930_892_179_122_687);
    }

    #[test]
    fn small_sets_iterate_as_cpython() {
        // `list(set([(x, y) for x in range(4) for y in range(4) if x != y]))` in CPython
        // 3.9 (and 3.11), and a set with repeats.
        let keys: Vec<(i64, i64)> = (0..4)
            .flat_map(|x| (0..4).map(move |y| (x, y)))
            .filter(|(x, y)| x != y)
            .collect();
        let order: Vec<(i64, i64)> = iteration_order(&keys).iter().map(|&i| keys[i]).collect();
        assert_eq!(order, CPYTHON_4X4);
        let repeats = [(1, 2), (3, 4), (1, 2)];
        assert_eq!(iteration_order(&repeats).len(), 2);
    }

    #[rustfmt::skip]
    const CPYTHON_4X4: [(i64, i64); 12] = [(0, 1), (1, 2), (2, 1), (3, 1), (0, 3), (2, 0), (3, 0), (2, 3), (0, 2), (1, 0), (3, 2), (1, 3)];
}
