//! Python-compatible `random` (MT19937), for reproducing what the reference draws: its
//! boards ([`crate::boardgen::reference`]) and its agents' decisions (the `agents` crate).
//!
//! [`PyRandom`] seeds and draws exactly as CPython's `random` module does (3.8 onwards, for
//! the calls implemented here): `random.seed(int)`, `random.random()`,
//! `random.getrandbits(k)`, `_randbelow`, `randrange(start, stop)`, `randint`, `choice`
//! and `sample`.

const N: usize = 624;
const M: usize = 397;
const MATRIX_A: u32 = 0x9908_b0df;
const UPPER_MASK: u32 = 0x8000_0000;
const LOWER_MASK: u32 = 0x7fff_ffff;

/// The Mersenne Twister behind Python's `random` module, seeded and drawn as CPython does.
#[derive(Clone)]
pub struct PyRandom {
    mt: [u32; N],
    index: usize,
}

impl std::fmt::Debug for PyRandom {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PyRandom")
            .field("index", &self.index)
            .finish_non_exhaustive()
    }
}

impl Default for PyRandom {
    /// The generator after `random.seed(0)`.
    fn default() -> Self {
        PyRandom::seeded(0)
    }
}

impl PyRandom {
    /// A generator in the state `random.seed(s)` leaves it in.
    pub fn seeded(s: u64) -> PyRandom {
        let mut r = PyRandom {
            mt: [0; N],
            index: N,
        };
        r.seed(s);
        r
    }

    /// `random.seed(s)` for a non-negative int: `init_by_array` over the 32-bit words of
    /// `s`, least significant first (the single word 0 for `s == 0`).
    pub fn seed(&mut self, s: u64) {
        let lo = s as u32;
        let hi = (s >> 32) as u32;
        if hi == 0 {
            self.init_by_array(&[lo]);
        } else {
            self.init_by_array(&[lo, hi]);
        }
    }

    fn init_genrand(&mut self, s: u32) {
        self.mt[0] = s;
        for i in 1..N {
            let prev = self.mt[i - 1];
            self.mt[i] = 1_812_433_253u32
                .wrapping_mul(prev ^ (prev >> 30))
                .wrapping_add(i as u32);
        }
        self.index = N;
    }

    fn init_by_array(&mut self, key: &[u32]) {
        self.init_genrand(19_650_218);
        let mut i = 1usize;
        let mut j = 0usize;
        for _ in 0..N.max(key.len()) {
            let prev = self.mt[i - 1];
            self.mt[i] = (self.mt[i] ^ (prev ^ (prev >> 30)).wrapping_mul(1_664_525))
                .wrapping_add(key[j])
                .wrapping_add(j as u32);
            i += 1;
            j += 1;
            if i >= N {
                self.mt[0] = self.mt[N - 1];
                i = 1;
            }
            if j >= key.len() {
                j = 0;
            }
        }
        for _ in 0..N - 1 {
            let prev = self.mt[i - 1];
            self.mt[i] = (self.mt[i] ^ (prev ^ (prev >> 30)).wrapping_mul(1_566_083_941))
                .wrapping_sub(i as u32);
            i += 1;
            if i >= N {
                self.mt[0] = self.mt[N - 1];
                i = 1;
            }
        }
        self.mt[0] = 0x8000_0000;
        self.index = N;
    }

    fn twist(&mut self) {
        let mag = |y: u32| if y & 1 == 0 { 0 } else { MATRIX_A };
        for k in 0..N - M {
            let y = (self.mt[k] & UPPER_MASK) | (self.mt[k + 1] & LOWER_MASK);
            self.mt[k] = self.mt[k + M] ^ (y >> 1) ^ mag(y);
        }
        for k in N - M..N - 1 {
            let y = (self.mt[k] & UPPER_MASK) | (self.mt[k + 1] & LOWER_MASK);
            self.mt[k] = self.mt[k + M - N] ^ (y >> 1) ^ mag(y);
        }
        let y = (self.mt[N - 1] & UPPER_MASK) | (self.mt[0] & LOWER_MASK);
        self.mt[N - 1] = self.mt[M - 1] ^ (y >> 1) ^ mag(y);
        self.index = 0;
    }

    /// One tempered 32-bit output (`genrand_uint32`).
    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        if self.index >= N {
            self.twist();
        }
        let mut y = self.mt[self.index];
        self.index += 1;
        y ^= y >> 11;
        y ^= (y << 7) & 0x9d2c_5680;
        y ^= (y << 15) & 0xefc6_0000;
        y ^ (y >> 18)
    }

    /// `random.random()`: 53 random bits from two outputs, as a float in [0, 1).
    #[inline]
    pub fn random(&mut self) -> f64 {
        let a = (self.next_u32() >> 5) as f64;
        let b = (self.next_u32() >> 6) as f64;
        (a * 67_108_864.0 + b) * (1.0 / 9_007_199_254_740_992.0)
    }

    /// `random.getrandbits(k)` for `k <= 64`: whole 32-bit outputs fill the low words
    /// first, the last one shifted down to the bits still needed.
    pub fn getrandbits(&mut self, k: u32) -> u64 {
        assert!(k <= 64, "getrandbits({k}): at most 64 bits are supported");
        if k == 0 {
            return 0;
        }
        if k <= 32 {
            return (self.next_u32() >> (32 - k)) as u64;
        }
        let lo = self.next_u32() as u64;
        let hi = (self.next_u32() >> (64 - k)) as u64;
        lo | (hi << 32)
    }

    /// CPython's `_randbelow_with_getrandbits(n)`: draws `n.bit_length()` bits until the
    /// value is below `n` (0 without drawing when `n == 0`). `random.choice(seq)` is
    /// `seq[below(len(seq))]`; note that it draws even when `len(seq) == 1`.
    #[inline]
    pub fn below(&mut self, n: usize) -> usize {
        self.below_u64(n as u64) as usize
    }

    /// [`PyRandom::below`] over the whole `u64` range.
    #[inline]
    fn below_u64(&mut self, n: u64) -> u64 {
        if n == 0 {
            return 0;
        }
        let k = 64 - n.leading_zeros();
        loop {
            let r = self.getrandbits(k);
            if r < n {
                return r;
            }
        }
    }

    /// `random.randrange(start, stop)` (step 1): `start + _randbelow(stop - start)`.
    /// `None`, without drawing, for an empty range (where Python raises `ValueError`).
    pub fn randrange(&mut self, start: i64, stop: i64) -> Option<i64> {
        let width = i128::from(stop) - i128::from(start);
        if width <= 0 {
            return None;
        }
        // `width` fits in a u64: both ends are i64s.
        let offset = self.below_u64(width as u64);
        Some((i128::from(start) + i128::from(offset)) as i64)
    }

    /// `random.randint(a, b)`: `randrange(a, b + 1)`. `None`, without drawing, for `b < a`
    /// and for `b == i64::MAX` (whose `b + 1` is beyond what is implemented).
    pub fn randint(&mut self, a: i64, b: i64) -> Option<i64> {
        self.randrange(a, b.checked_add(1)?)
    }

    /// `random.choice(seq)`: `seq[_randbelow(len(seq))]`. `None`, without drawing, for an
    /// empty `seq` (where Python raises `IndexError`).
    pub fn choice<'a, T>(&mut self, seq: &'a [T]) -> Option<&'a T> {
        if seq.is_empty() {
            return None;
        }
        Some(&seq[self.below(seq.len())])
    }

    /// `random.sample(population, k)` for a population of `n`: the indices of the `k`
    /// elements it picks, in its order. CPython draws in one of two ways, followed here:
    /// from a shrinking pool when `n` is small next to `k` (each draw `_randbelow(n - i)`,
    /// the last element moved into the gap), otherwise `_randbelow(n)` drawn again while
    /// it repeats an index already picked. `None`, without drawing, for `k > n` (where
    /// Python raises `ValueError`).
    pub fn sample(&mut self, n: usize, k: usize) -> Option<Vec<usize>> {
        if k > n {
            return None;
        }
        // CPython's `setsize`: 21, plus for k > 5 the table size of a k-element set,
        // 4 ** ceil(log(3k, 4)) (3k is never a power of 4, so the smallest power of 4
        // above it).
        let mut setsize = 21usize;
        if k > 5 {
            let mut table = 1usize;
            while table < 3 * k {
                table = table.saturating_mul(4);
            }
            setsize = setsize.saturating_add(table);
        }
        let mut result = Vec::with_capacity(k);
        if n <= setsize {
            let mut pool: Vec<usize> = (0..n).collect();
            for i in 0..k {
                let j = self.below(n - i);
                result.push(pool[j]);
                pool[j] = pool[n - i - 1];
            }
        } else if k <= 32 {
            // The same membership test as CPython's `selected` set, by a scan: cheaper
            // than hashing for the few picks the boards make.
            for _ in 0..k {
                let mut j = self.below(n);
                while result.contains(&j) {
                    j = self.below(n);
                }
                result.push(j);
            }
        } else {
            let mut selected = std::collections::HashSet::with_capacity(k);
            for _ in 0..k {
                let mut j = self.below(n);
                while !selected.insert(j) {
                    j = self.below(n);
                }
                result.push(j);
            }
        }
        Some(result)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What CPython 3.9 (and 3.11) gives after `random.seed(seed)` for, in order,
    /// `random()`, `getrandbits(32)`, `choice(range(5))`, `getrandbits(1)`,
    /// `getrandbits(64)`, `choice(range(1000))`, `getrandbits(40)`.
    struct Expected {
        seed: u64,
        random: f64,
        bits32: u64,
        choice5: usize,
        bits1: u64,
        bits64: u64,
        choice1000: usize,
        bits40: u64,
    }

    #[allow(clippy::too_many_arguments)]
    const fn e(
        seed: u64,
        random: f64,
        bits32: u64,
        choice5: usize,
        bits1: u64,
        bits64: u64,
        choice1000: usize,
        bits40: u64,
    ) -> Expected {
        Expected {
            seed,
            random,
            bits32,
            choice5,
            bits1,
            bits64,
            choice1000,
            bits40,
        }
    }

    #[rustfmt::skip]
    const CPYTHON: [Expected; 7] = [
        e(0, 0.8444218515250481, 3255389356, 3, 0, 17809683713383489082, 523, 444468675045),
        e(1, 0.13436424411240122, 3639700191, 0, 0, 9139164268605729673, 779, 517326624931),
        e(5, 0.6229016948897019, 3185950873, 2, 1, 17385139117288923102, 861, 716142411305),
        e(42, 0.6394267984578837, 107420369, 2, 0, 2574020394472462046, 754, 743469555623),
        e(4294967295, 0.6353574441341173, 872737089, 1, 1, 5374191867040357844, 617, 1058022363142),
        e(4294967303, 0.22550888929893187, 1540179448, 2, 1, 17715447165082429118, 392, 721220457554),
        e(12345678901234567, 0.09702702310935107, 4242510269, 4, 1, 5083844673479257239, 668, 220436861408),
    ];

    #[test]
    fn draws_as_cpython_does() {
        for x in &CPYTHON {
            let seed = x.seed;
            let mut r = PyRandom::seeded(seed);
            assert_eq!(r.random(), x.random, "seed {seed}: random()");
            assert_eq!(r.getrandbits(32), x.bits32, "seed {seed}: getrandbits(32)");
            assert_eq!(r.below(5), x.choice5, "seed {seed}: choice(range(5))");
            assert_eq!(r.getrandbits(1), x.bits1, "seed {seed}: getrandbits(1)");
            assert_eq!(r.getrandbits(64), x.bits64, "seed {seed}: getrandbits(64)");
            assert_eq!(
                r.below(1000),
                x.choice1000,
                "seed {seed}: choice(range(1000))"
            );
            assert_eq!(r.getrandbits(40), x.bits40, "seed {seed}: getrandbits(40)");
        }
    }

    #[test]
    fn long_streams_and_large_seeds_match_cpython() {
        let mut r = PyRandom::seeded(123);
        for _ in 0..1000 {
            r.random();
        }
        assert_eq!(r.random(), 0.06384745790626833);
        assert_eq!(r.below(3), 2);
        assert_eq!(r.below(7), 4);
        assert_eq!(PyRandom::seeded((1 << 63) + 5).random(), 0.3442386103531446);
    }

    #[test]
    fn reseeding_restarts_the_stream() {
        let mut r = PyRandom::seeded(7);
        let first: Vec<f64> = (0..5).map(|_| r.random()).collect();
        for _ in 0..1000 {
            r.next_u32();
        }
        r.seed(7);
        let again: Vec<f64> = (0..5).map(|_| r.random()).collect();
        assert_eq!(first, again);
    }

    #[test]
    fn sample_draws_as_cpython_does() {
        // `random.seed(seed); random.sample(range(n), k); random.getrandbits(32)` in
        // CPython 3.9: small populations through the pool, large ones through the set.
        #[rustfmt::skip]
        let cases: [(u64, usize, usize, &[usize], u64); 8] = [
            (0, 10, 3, &[6, 9, 0], 1112038970),
            (1, 21, 21, &[4, 18, 2, 8, 3, 15, 12, 7, 13, 10, 6, 16, 1, 14, 0, 9, 5, 11, 19, 17, 20], 3098990846),
            (2, 30, 1, &[27], 4070888059),
            (3, 30, 6, &[7, 18, 17, 4, 11, 19], 2036044446),
            (4, 100, 10, &[30, 38, 13, 92, 50, 61, 19, 11, 8, 2], 1724820278),
            (5, 22, 6, &[19, 8, 11, 16, 0, 14], 3332716663),
            (6, 1000, 40, &[812, 587, 841, 82, 496, 780, 267, 37, 0, 149, 678, 600, 481, 988, 777, 752, 382, 327, 788, 22, 279, 500, 821, 202, 747, 893, 423, 932, 551, 552, 698, 96, 197, 576, 566, 716, 824, 746, 271, 822], 2620132034),
            (7, 5, 0, &[], 1390851128),
        ];
        for (seed, n, k, picked, next) in cases {
            let mut r = PyRandom::seeded(seed);
            assert_eq!(
                r.sample(n, k).as_deref(),
                Some(picked),
                "seed {seed}: sample({n}, {k})"
            );
            assert_eq!(
                r.getrandbits(32),
                next,
                "seed {seed}: the draw after sample"
            );
        }
        assert_eq!(PyRandom::seeded(0).sample(3, 4), None);
    }

    #[test]
    fn randint_randrange_and_choice_draw_as_cpython_does() {
        // `random.seed(9)`, then ten `randint(0, 10)`, `randint(-5, 5)`,
        // `randrange(3, 2**40)`, then either `randint(-2**63, 2**63 - 2)` or
        // `choice('abc')` and `getrandbits(32)`, in CPython 3.9.
        let mut r = PyRandom::seeded(9);
        let ints: Vec<i64> = (0..10).map(|_| r.randint(0, 10).unwrap()).collect();
        assert_eq!(ints, [7, 9, 5, 4, 2, 2, 10, 0, 5, 8]);
        assert_eq!(r.randint(-5, 5), Some(2));
        assert_eq!(r.randrange(3, 1 << 40), Some(665283124000));
        let mut again = r.clone();
        assert_eq!(
            again.randint(i64::MIN, i64::MAX - 1),
            Some(-3061716699881388841)
        );
        assert_eq!(r.choice(&['a', 'b', 'c']), Some(&'a'));
        assert_eq!(r.getrandbits(32), 1434622178);
        assert_eq!(r.randrange(5, 5), None);
        assert_eq!(r.randint(1, 0), None);
        assert_eq!(r.choice::<u8>(&[]), None);
    }

    #[test]
    fn below_one_draws_a_word() {
        let mut a = PyRandom::seeded(3);
        let mut b = PyRandom::seeded(3);
        assert_eq!(a.below(1), 0);
        b.next_u32();
        assert_eq!(a.next_u32(), b.next_u32());
    }
}
