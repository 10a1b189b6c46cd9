//! Sets of cells of SimpleAgent's padded board as bits, and the reading of a padded row's
//! item ids into such bits: what the search's far part and the queries on what it reached
//! work with, a whole board per handful of word operations.

use super::{BORDER, STRIDE};
use rules::item::Item;

/// A set of padded cells: cell `p` is bit `p % 64` of word `p / 64`, so that padded row `r`
/// is the 16 bits from bit `16 * (r % 4)` of word `r / 4`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(super) struct Cells(pub [u64; 4]);

const _: () = assert!(STRIDE == 16);

impl Cells {
    /// No cell.
    pub const EMPTY: Cells = Cells([0; 4]);

    /// The set of the one cell `p`.
    #[inline]
    pub fn single(p: u8) -> Cells {
        let mut c = Cells::EMPTY;
        c.insert_if(p, true);
        c
    }

    /// A set from its padded rows' bits, `row(r)` for row `r`.
    #[inline]
    pub fn from_row_fn(mut row: impl FnMut(usize) -> u16) -> Cells {
        Cells(std::array::from_fn(|w| {
            (0..4).fold(0, |word, k| word | (row(4 * w + k) as u64) << (16 * k))
        }))
    }

    /// Whether cell `p` is in the set.
    #[inline]
    pub fn has(&self, p: u8) -> bool {
        (self.0[p as usize >> 6] >> (p & 63)) & 1 != 0
    }

    /// Adds cell `p` when `yes`, without a branch.
    #[inline]
    pub fn insert_if(&mut self, p: u8, yes: bool) {
        self.0[p as usize >> 6] |= (yes as u64) << (p & 63);
    }

    /// The cells in both sets.
    #[inline]
    pub fn and(self, o: Cells) -> Cells {
        Cells(std::array::from_fn(|i| self.0[i] & o.0[i]))
    }

    /// The cells in either set.
    #[inline]
    pub fn or(self, o: Cells) -> Cells {
        Cells(std::array::from_fn(|i| self.0[i] | o.0[i]))
    }

    /// The cells of this set that are not in `o`.
    #[inline]
    pub fn and_not(self, o: Cells) -> Cells {
        Cells(std::array::from_fn(|i| self.0[i] & !o.0[i]))
    }

    /// Whether the set has no cell.
    #[inline]
    pub fn is_empty(self) -> bool {
        (self.0[0] | self.0[1] | self.0[2] | self.0[3]) == 0
    }

    /// How many cells the set has.
    #[inline]
    pub fn len(self) -> u32 {
        count(&self.0)
    }

    /// Every cell moved `k` cells on (towards higher indices: `k = 1` one column right,
    /// `k = STRIDE` one row down); what leaves the last word is dropped.
    #[inline]
    fn shifted_on(self, k: u32) -> Cells {
        let w = self.0;
        Cells([
            w[0] << k,
            w[1] << k | w[0] >> (64 - k),
            w[2] << k | w[1] >> (64 - k),
            w[3] << k | w[2] >> (64 - k),
        ])
    }

    /// Every cell moved `k` cells back; what leaves the first word is dropped.
    #[inline]
    fn shifted_back(self, k: u32) -> Cells {
        let w = self.0;
        Cells([
            w[0] >> k | w[1] << (64 - k),
            w[1] >> k | w[2] << (64 - k),
            w[2] >> k | w[3] << (64 - k),
            w[3] >> k,
        ])
    }

    /// The cells one step up, down, left or right of a cell of the set, which holds no
    /// border cell: a step off a row lands on the border, so a step right or left stays
    /// within its word (what would cross into the next is a border cell's).
    #[inline]
    pub fn neighbours(self) -> Cells {
        let (down, up) = (
            self.shifted_on(STRIDE as u32),
            self.shifted_back(STRIDE as u32),
        );
        Cells(std::array::from_fn(|i| {
            down.0[i] | up.0[i] | self.0[i] << 1 | self.0[i] >> 1
        }))
    }

    /// The cells with at least two neighbours in the set, which holds no border cell.
    #[inline]
    pub fn twice_neighboured(self) -> Cells {
        let (down, up) = (
            self.shifted_on(STRIDE as u32),
            self.shifted_back(STRIDE as u32),
        );
        Cells(std::array::from_fn(|i| {
            let (a, b) = (down.0[i], up.0[i]);
            let (c, d) = (self.0[i] << 1, self.0[i] >> 1);
            (a & b) | (c & d) | ((a | b) & (c | d))
        }))
    }

    /// How many pairs of cells of the set, which holds no border cell, are neighbours: two
    /// cells of one row next to each other, or of one column.
    #[inline]
    pub fn adjacent_pairs(self) -> u32 {
        let below = self.shifted_on(STRIDE as u32);
        let pairs: [u64; 8] = std::array::from_fn(|i| {
            if i < 4 {
                self.0[i] & self.0[i] << 1
            } else {
                self.0[i - 4] & below.0[i - 4]
            }
        });
        count(&pairs)
    }

    /// The cells of the set, in increasing order.
    #[inline]
    pub fn iter(self) -> impl Iterator<Item = u8> {
        (0..4).flat_map(move |w| {
            let mut word = self.0[w];
            std::iter::from_fn(move || {
                (word != 0).then(|| {
                    let bit = word.trailing_zeros();
                    word &= word - 1;
                    (64 * w as u32 + bit) as u8
                })
            })
        })
    }

    /// The cells of padded row `row` and of padded column `col`.
    #[inline]
    pub fn cross(row: usize, col: usize) -> Cells {
        let mut rows = [1u16 << col; 16];
        rows[row] = u16::MAX;
        Cells::from_row_fn(|r| rows[r])
    }
}

/// The bits set in `words` (at most 31: each byte of the sum below counts at most 8 per
/// word), with one multiplication in all rather than a count per word (the targets'
/// baseline has no population-count instruction).
#[inline]
fn count(words: &[u64]) -> u32 {
    debug_assert!(words.len() < 32);
    let bytes = words.iter().fold(0u64, |sum, &w| {
        let w = w - (w >> 1 & 0x5555_5555_5555_5555);
        let w = (w & 0x3333_3333_3333_3333) + (w >> 2 & 0x3333_3333_3333_3333);
        sum + ((w + (w >> 4)) & 0x0f0f_0f0f_0f0f_0f0f)
    });
    // Pairs of bytes into 16-bit lanes, so that the total may pass 255.
    let lanes = (bytes & 0x00ff_00ff_00ff_00ff) + (bytes >> 8 & 0x00ff_00ff_00ff_00ff);
    (lanes.wrapping_mul(0x0001_0001_0001_0001) >> 48) as u32
}

/// What one padded row's cells are to the search, one bit per cell: whether it holds them
/// (not fog, a rigid wall, flames or the border), whether an agent may walk onto them
/// (passage, power-ups and agents other than the enemies), whether they are passage, and
/// whether the decision may head for them (an enemy, a power-up or wood).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct RowClasses {
    pub held: u16,
    pub open: u16,
    pub passage: u16,
    pub sought: u16,
}

/// The classes of the 16 ids of a padded row; `enemies` are the enemies' ids (padded with
/// any id that is not walkable). Over the whole row at once with SSE2, which every x86_64
/// target has.
#[cfg(target_arch = "x86_64")]
#[inline]
pub(super) fn classify(ids: &[u8; 16], enemies: [u8; 3]) -> RowClasses {
    use std::arch::x86_64::*;
    let c = class_bytes(ids, enemies);
    // SAFETY: every x86_64 target has SSE2, the intrinsics' only requirement.
    let bits = |m: __m128i| unsafe { _mm_movemask_epi8(m) } as u16;
    RowClasses {
        held: bits(c.held),
        open: bits(c.open),
        passage: bits(c.passage),
        sought: bits(c.sought),
    }
}

/// The search's marks of the 16 cells of a padded row (`ABSENT`, `BLOCKED` or `OPEN`,
/// see `simple`), with SSE2.
#[cfg(target_arch = "x86_64")]
#[inline]
pub(super) fn marks(ids: &[u8; 16], enemies: [u8; 3]) -> [u8; 16] {
    use std::arch::x86_64::*;
    // Not held: all bits clear.
    const _: () = assert!(super::ABSENT == 0);
    let c = class_bytes(ids, enemies);
    let mut out = [0u8; 16];
    // SAFETY: as in `classify`; the store writes the 16 bytes of `out`.
    unsafe {
        let blocked = _mm_set1_epi8(super::BLOCKED as i8);
        let open_bit = _mm_and_si128(c.open, _mm_set1_epi8((super::OPEN ^ super::BLOCKED) as i8));
        let m = _mm_and_si128(c.held, _mm_or_si128(blocked, open_bit));
        _mm_storeu_si128(out.as_mut_ptr().cast(), m);
    }
    out
}

/// [`RowClasses`] as byte masks (all ones or 0 per cell).
#[cfg(target_arch = "x86_64")]
struct ClassBytes {
    held: std::arch::x86_64::__m128i,
    open: std::arch::x86_64::__m128i,
    passage: std::arch::x86_64::__m128i,
    sought: std::arch::x86_64::__m128i,
}

/// The [`ClassBytes`] of a padded row.
#[cfg(target_arch = "x86_64")]
#[inline]
fn class_bytes(ids: &[u8; 16], enemies: [u8; 3]) -> ClassBytes {
    use std::arch::x86_64::*;
    // SAFETY: every x86_64 target has SSE2 (the intrinsics' only requirement), and the
    // load reads the 16 bytes of `ids` (an unaligned load takes any address).
    unsafe {
        let v = _mm_loadu_si128(ids.as_ptr().cast());
        let eq = |id: u8| _mm_cmpeq_epi8(v, _mm_set1_epi8(id as i8));
        // Item ids are below 16: signed comparisons order them as numbers.
        let between = |lo: u8, hi: u8| {
            _mm_and_si128(
                _mm_cmpgt_epi8(v, _mm_set1_epi8(lo as i8 - 1)),
                _mm_cmpgt_epi8(_mm_set1_epi8(hi as i8 + 1), v),
            )
        };
        let not_held = _mm_or_si128(
            _mm_or_si128(eq(Item::Fog as u8), eq(Item::Rigid as u8)),
            _mm_or_si128(eq(Item::Flames as u8), eq(BORDER)),
        );
        let passage = eq(Item::Passage as u8);
        let powerup = between(Item::ExtraBomb as u8, Item::Kick as u8);
        let walkable = _mm_or_si128(
            passage,
            _mm_or_si128(powerup, between(Item::Agent0 as u8, Item::Agent3 as u8)),
        );
        let enemy = _mm_or_si128(eq(enemies[0]), _mm_or_si128(eq(enemies[1]), eq(enemies[2])));
        ClassBytes {
            held: _mm_andnot_si128(not_held, _mm_set1_epi8(-1)),
            open: _mm_andnot_si128(enemy, walkable),
            passage,
            sought: _mm_or_si128(_mm_or_si128(enemy, powerup), eq(Item::Wood as u8)),
        }
    }
}

/// [`classify`] one cell at a time: the definition, for targets without SSE2 (and for the
/// test that the two agree).
#[cfg(any(test, not(target_arch = "x86_64")))]
pub(super) fn classify_cells(ids: &[u8; 16], enemies: [u8; 3]) -> RowClasses {
    let mut c = RowClasses {
        held: 0,
        open: 0,
        passage: 0,
        sought: 0,
    };
    for (i, &id) in ids.iter().enumerate() {
        let held = !matches!(
            Item::from_id(id),
            Some(Item::Fog | Item::Rigid | Item::Flames)
        ) && id != BORDER;
        let walkable = matches!(id, 0 | 6..=8 | 10..=13);
        c.held |= (held as u16) << i;
        c.open |= ((walkable && !enemies.contains(&id)) as u16) << i;
        c.passage |= ((id == Item::Passage as u8) as u16) << i;
        let sought = enemies.contains(&id) || matches!(id, 2 | 6..=8);
        c.sought |= (sought as u16) << i;
    }
    c
}

#[cfg(not(target_arch = "x86_64"))]
pub(super) use classify_cells as classify;

/// [`marks`] from [`classify_cells`]: the definition, for targets without SSE2 (and for
/// the test that the two agree).
#[cfg(any(test, not(target_arch = "x86_64")))]
pub(super) fn marks_of_cells(ids: &[u8; 16], enemies: [u8; 3]) -> [u8; 16] {
    let c = classify_cells(ids, enemies);
    std::array::from_fn(|i| match ((c.held >> i) & 1, (c.open >> i) & 1) {
        (0, _) => super::ABSENT,
        (_, 0) => super::BLOCKED,
        _ => super::OPEN,
    })
}

#[cfg(not(target_arch = "x86_64"))]
pub(super) use marks_of_cells as marks;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classify_and_marks_agree_with_their_definitions_on_every_id_in_every_lane() {
        let enemy_sets = [[11, 13, 9], [10, 12, 9], [11, 12, 13], [10, 9, 9]];
        for enemies in enemy_sets {
            for shift in 0..16 {
                let ids: [u8; 16] = std::array::from_fn(|i| ((i + shift) % 16) as u8);
                assert_eq!(
                    classify(&ids, enemies),
                    classify_cells(&ids, enemies),
                    "{ids:?} {enemies:?}"
                );
                assert_eq!(marks(&ids, enemies), marks_of_cells(&ids, enemies));
            }
        }
    }

    #[test]
    fn shifts_cross_words_and_neighbours_are_the_four_steps() {
        // Cells off the border, next to word boundaries among them (rows 3/4, 7/8, 11/12).
        for p in [17u8, 30, 49, 62, 65, 78, 113, 142, 190, 193, 238] {
            let n = Cells::single(p).neighbours();
            let expected: Vec<u8> = {
                let mut v = vec![p - 16, p - 1, p + 1, p + 16];
                v.sort();
                v
            };
            assert_eq!(n.iter().collect::<Vec<_>>(), expected, "{p}");
        }
        let row: Cells = [20u8, 21, 22, 36]
            .into_iter()
            .fold(Cells::EMPTY, |c, p| c.or(Cells::single(p)));
        // 20-21, 21-22 side by side; 20-36 one above the other.
        assert_eq!(row.adjacent_pairs(), 3);
        assert_eq!(row.len(), 4);
        let all = Cells([u64::MAX; 4]);
        assert_eq!(all.len(), 256);
        // The largest board, every cell held: more pairs than a byte counts.
        let mut rows = [0u16; 16];
        rows[1..15].fill(0x7ffe);
        let board = Cells::from_row_fn(|r| rows[r]);
        assert_eq!(board.len(), 196);
        assert_eq!(board.adjacent_pairs(), 2 * 14 * 13);
        assert_eq!(Cells([u64::MAX, 0, 1, 1 << 63]).len(), 66);
        assert!(Cells::cross(3, 5).has(3 * 16 + 9) && Cells::cross(3, 5).has(7 * 16 + 5));
        assert!(!Cells::cross(3, 5).has(7 * 16 + 6));
    }
}
