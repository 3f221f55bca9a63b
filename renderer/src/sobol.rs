//! Owen-scrambled Sobol sampler using hash-based Owen scrambling.
//!
//! This follows Brent Burley, "Practical Hash-based Owen Scrambling",
//! Journal of Computer Graphics Techniques 9(4), 2020:
//!
//! * a 4-dimensional Sobol sequence (dimension 0 is the van der Corput
//!   sequence, dimensions 1..=3 use the Joe–Kuo `new-joe-kuo-6.21201`
//!   direction numbers for file rows d = 2, 3, 4);
//! * the sample index is shuffled by a nested uniform (Owen) scramble of its
//!   bits, with one seed shared by the four coordinates of a pad, so the
//!   4-D point set keeps its joint net structure;
//! * every coordinate is then Owen-scrambled with its own seed.
//!
//! [`pad_coords`] computes this in the bit-reversed domain, branch free and in 32-bit
//! words, so that it vectorises across paths ([`crate::sampler::VertexBatch`]); the
//! tests check it against the plain definition above, bit for bit.
//!
//! The nested uniform scramble is `reverse_bits(laine_karras(reverse_bits(x)))`.
//! The Laine–Karras permutation only lets bits influence *more significant*
//! bits, so after reversing, each output bit depends only on the input bits
//! above it: it is a valid (hash-driven) Owen scramble.
//!
//! Dimensions beyond 4 are "padded": dimension `d` uses pad `d / 4` and Sobol
//! coordinate `d % 4`, and each pad gets an independent seed hashed from
//! `(seed, pad)` ([`pad_seed`]; the index shuffle's and the four coordinates' seeds
//! come from it, all 32-bit). Coordinates inside one pad form a scrambled 4-D Sobol
//! point; coordinates from different pads are independently randomised
//! (no joint stratification across pads).
//!
//! Everything is a pure function of its arguments: there is no global or
//! thread-local state, so results are reproducible across runs, threads and
//! platforms (only integer arithmetic and one exact integer-to-`f32`
//! conversion are involved).

#[cfg(test)]
use crate::math::ONE_MINUS_EPSILON;

/// Number of Sobol dimensions per pad.
const PAD_DIMS: u32 = 4;

/// Joe–Kuo parameters `(s, a, m_1..m_s)` for Sobol dimensions 1..=3
/// (rows d = 2, 3, 4 of `new-joe-kuo-6.21201`):
///
/// ```text
/// d       s       a       m_i
/// 2       1       0       1
/// 3       2       1       1 3
/// 4       3       1       1 3 1
/// ```
const JOE_KUO: [(u32, u32, [u32; 3]); 3] =
    [(1, 0, [1, 0, 0]), (2, 1, [1, 3, 0]), (3, 1, [1, 3, 1])];

/// Builds the 32 direction numbers (as 0.32 fixed point, most significant bit
/// first) of one Sobol dimension from its Joe–Kuo parameters, using the
/// standard recurrence from Joe & Kuo's reference generator.
const fn joe_kuo_directions(s: u32, a: u32, m: [u32; 3]) -> [u32; 32] {
    let s = s as usize;
    let mut v = [0u32; 32];
    let mut i = 0;
    while i < 32 {
        if i < s {
            // V_{i+1} = m_{i+1} << (32 - (i + 1))
            v[i] = m[i] << (31 - i);
        } else {
            let mut x = v[i - s] ^ (v[i - s] >> s);
            let mut k = 1;
            while k < s {
                if (a >> (s - 1 - k)) & 1 == 1 {
                    x ^= v[i - k];
                }
                k += 1;
            }
            v[i] = x;
        }
        i += 1;
    }
    v
}

/// Direction numbers of the van der Corput sequence (dimension 0).
const fn van_der_corput_directions() -> [u32; 32] {
    let mut v = [0u32; 32];
    let mut i = 0;
    while i < 32 {
        v[i] = 1u32 << (31 - i);
        i += 1;
    }
    v
}

/// Sobol direction numbers for the first four dimensions;
/// `DIRECTIONS[dim][bit]` is XOR-ed in when bit `bit` of the index is set.
const DIRECTIONS: [[u32; 32]; 4] = [
    van_der_corput_directions(),
    joe_kuo_directions(JOE_KUO[0].0, JOE_KUO[0].1, JOE_KUO[0].2),
    joe_kuo_directions(JOE_KUO[1].0, JOE_KUO[1].1, JOE_KUO[1].2),
    joe_kuo_directions(JOE_KUO[2].0, JOE_KUO[2].1, JOE_KUO[2].2),
];

/// Unscrambled Sobol coordinate `dim` (must be < 4) of point `index`, as a
/// 0.32 fixed-point fraction (the definition the tests check the sampler against).
#[cfg(test)]
fn sobol(index: u32, dim: usize) -> u32 {
    let directions = &DIRECTIONS[dim];
    let mut bits = index;
    let mut x = 0u32;
    while bits != 0 {
        x ^= directions[bits.trailing_zeros() as usize];
        bits &= bits - 1;
    }
    x
}

/// Index bits that reach a coordinate: 24, the precision of the `f32` result (see
/// [`pad_coords`]).
const INDEX_BITS: usize = 24;

/// The direction numbers bit-reversed and cut to the 24 bits that survive into the
/// result: `REVERSED_DIRECTIONS[dim][bit] = reverse_bits(DIRECTIONS[dim][bit]) & 0xff_ffff`.
/// The sampler works on reversed coordinates, so that the Owen scramble needs one bit
/// reversal instead of two.
const REVERSED_DIRECTIONS: [[u32; INDEX_BITS]; 4] = {
    let mut r = [[0u32; INDEX_BITS]; 4];
    let mut d = 0;
    while d < 4 {
        let mut b = 0;
        while b < INDEX_BITS {
            r[d][b] = DIRECTIONS[d][b].reverse_bits() & 0xff_ffff;
            b += 1;
        }
        d += 1;
    }
    r
};

/// A Laine–Karras style hash: a bijection on `u32` in which every bit of the output
/// depends only on the same and *less* significant input bits. Vegdahl's constants and
/// seed multiply (as in pbrt-v4's `FastOwenScrambler` and Cycles), not Burley's four
/// multiplies: the same cost, and on the Cornell box (256², 64 spp, six seeds) a relMSE of
/// 1.435–1.456e-3 against 1.458–1.481e-3 (README, "Against Mitsuba 3").
#[inline(always)]
fn laine_karras_permutation(mut x: u32, seed: u32) -> u32 {
    x ^= x.wrapping_mul(0x3d20_adea);
    x = x.wrapping_add(seed);
    x = x.wrapping_mul((seed >> 16) | 1);
    x ^= x.wrapping_mul(0x0552_6c56);
    x ^= x.wrapping_mul(0x53a2_2864);
    x
}

/// Hash-based nested uniform (Owen) scramble of a 0.32 fixed-point value:
/// each output bit is flipped by a function of the seed and the more
/// significant input bits only.
#[cfg(test)]
fn nested_uniform_scramble(x: u32, seed: u32) -> u32 {
    laine_karras_permutation(x.reverse_bits(), seed).reverse_bits()
}

/// A 32-bit integer hash (Wellons' `lowbias32`, a bijection): the per-coordinate
/// scramble seeds, in 32-bit multiplies, which SIMD has in every instruction set.
#[inline(always)]
pub(crate) fn hash32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^ (x >> 16)
}

/// splitmix64 / murmur3-style 64-bit finaliser (a bijection on `u64`).
#[inline(always)]
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Converts a 0.32 fixed-point fraction to `f32` in `[0, 1)`.
///
/// The top 24 bits are kept so the conversion is exact (no rounding up to
/// 1.0); the result is additionally clamped to [`ONE_MINUS_EPSILON`].
#[cfg(test)]
fn fixed_to_unit_f32(x: u32) -> f32 {
    let v = (x >> 8) as f32 * (1.0 / (1u32 << 24) as f32);
    v.min(ONE_MINUS_EPSILON)
}

/// Hashes a sequence of 64-bit words into one well-mixed 64-bit value
/// (splitmix64 finaliser applied after absorbing each word).
///
/// Conventions: the result depends on the order of the words and on their
/// number (`[]`, `[0]` and `[0, 0]` hash differently); it is a pure function
/// of `words`. Intended for building per-pixel sampler seeds, e.g.
/// `hash_u64s(&[global_seed, pixel_x, pixel_y])`.
pub fn hash_u64s(words: &[u64]) -> u64 {
    const GOLDEN: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut h = mix64((words.len() as u64).wrapping_mul(GOLDEN) ^ 0x6a09_e667_f3bc_c908);
    for &w in words {
        // Each step is a bijection in `w`, and the state is fully mixed
        // before the next word is absorbed.
        h = mix64(h.wrapping_add(GOLDEN) ^ w);
    }
    h
}

/// The `dim`-th coordinate (0-based, any `u32`) of the `index`-th point
/// (0-based) of the Owen-scrambled Sobol sequence for `seed`.
///
/// Conventions:
/// * The result is in `[0, 1)`: a multiple of `2^-24`, so never 1.0.
/// * Dimension `dim` uses pad `dim / 4` and Sobol coordinate `dim % 4`.
///   The four coordinates of one pad (dims `4p..4p+4`) share one index
///   shuffle and form a scrambled 4-D Sobol point; e.g. dims `(0, 1)` and
///   `(4, 5)` are (0, m, 2)-nets for every power-of-two prefix. Different
///   pads are scrambled independently (seeds hashed from `(seed, pad)`).
/// * For every `N = 2^k` up to `2^24`, the first `N` indices (and every aligned block
///   of `N` indices) are stratified in each single dimension: exactly one point per
///   interval `[i/N, (i+1)/N)`. (The result has 24 bits, so the points of
///   `2^24` indices fill every value once; further indices repeat those values.)
/// * Pure function of `(index, dim, seed)`: no global state. Use a distinct
///   `seed` per pixel, e.g. `hash_u64s(&[global_seed, pixel_x, pixel_y])`.
pub fn sobol_owen(index: u32, dim: u32, seed: u64) -> f32 {
    let pad = pad_seed(scramble_seed(seed), dim / PAD_DIMS);
    let coords: [f32; 4] = pad_coords(index.reverse_bits(), pad);
    coords[(dim % PAD_DIMS) as usize]
}

/// The 32-bit seed the Sobol and multi-jittered samplers draw a pixel's pads (their
/// scrambles and shuffles) from, folded from the pixel's 64-bit seed.
#[inline(always)]
pub fn scramble_seed(pixel_seed: u64) -> u32 {
    (pixel_seed ^ (pixel_seed >> 32)) as u32
}

/// The seed of pad `pad` (dimensions `4·pad .. 4·pad+3`) for the sampler seed `seed`
/// ([`scramble_seed`]); [`pad_coords`] derives the pad's scrambles from it. 32-bit words,
/// like the rest of the sampler, so that a SIMD loop over paths keeps 16 lanes in an
/// AVX-512 register.
#[inline(always)]
pub fn pad_seed(seed: u32, pad: u32) -> u32 {
    hash32(seed.wrapping_add(pad.wrapping_mul(0x9e37_79b9)))
}

/// The scramble seed of coordinate `c` of a pad whose seed is `pad_seed` (the index
/// shuffle's seed is `pad_seed` itself).
#[inline(always)]
fn coordinate_seed(pad_seed: u32, c: u32) -> u32 {
    hash32(pad_seed ^ (c + 1).wrapping_mul(0x85eb_ca6b))
}

/// The first `N` (at most 4) coordinates of one pad of [`sobol_owen`], for the point whose
/// index, bit-reversed, is `reversed_index` and the pad whose seed is `pad_seed`
/// ([`pad_seed`]). Computing a pad's coordinates together shares the index shuffle, and
/// every step is branch-free integer arithmetic on 32-bit words, so that a loop of it
/// across paths vectorises in any instruction set and gives the same bits as one call.
///
/// How (Burley 2020, in the bit-reversed domain, where his nested scramble of a value
/// `x`, `reverse(LK(reverse(x)))`, is one Laine–Karras permutation `LK`):
/// * the index shuffle `t = LK(reverse(index))` is the reversed shuffled index;
/// * Sobol coordinate `c` of the shuffled index is the XOR of the direction numbers of
///   its set bits; with the directions reversed, the result is the reversed coordinate
///   (coordinate 0 is the shuffled index itself, coordinate 1 takes five steps:
///   `pascal_product`; only coordinates 2 and 3 loop over the bits);
/// * the coordinate's own scramble is then `LK` with its seed, and one reversal gives the
///   value. Its top 24 bits are the `f32` result, and they depend only on the 24 low bits
///   of the reversed coordinate, hence only on the shuffled index's 24 low bits: the
///   loop stops there (for the first `2^24` indices, dropping the higher bits, which are
///   the same for all of them, is a digital shift, absorbed by the scramble).
#[inline(always)]
pub fn pad_coords<const N: usize>(reversed_index: u32, pad_seed: u32) -> [f32; N] {
    let t = laine_karras_permutation(reversed_index, pad_seed);
    // Bit `b` is bit `b` of the shuffled index (its 24 low bits).
    let shuffled = t.reverse_bits() & 0xff_ffff;
    let mut y = [0u32; N];
    for (c, y) in y.iter_mut().enumerate() {
        if c == 0 {
            // Dimension 0 is van der Corput's: its reversed coordinate is the index.
            *y = shuffled;
        } else if c == 1 {
            *y = pascal_product(shuffled);
        } else {
            for (b, &direction) in REVERSED_DIRECTIONS[c].iter().enumerate() {
                // All ones where bit `b` of the shuffled index (bit 31 − b of `t`) is set.
                let set = ((t << b) as i32 >> 31) as u32;
                *y ^= direction & set;
            }
        }
    }
    let mut out = [0.0f32; N];
    for (c, (out, &y)) in out.iter_mut().zip(&y).enumerate() {
        let x =
            laine_karras_permutation(y, coordinate_seed(pad_seed, c as u32)).reverse_bits() >> 8;
        // Below 2²⁴, so exact through i32 (which SIMD converts natively).
        *out = x as i32 as f32 * (1.0 / (1u32 << 24) as f32);
    }
    out
}

/// Sobol dimension 1's coordinate of the index whose bits are `x`, reversed (as
/// [`REVERSED_DIRECTIONS`]`[1]` makes it, in five steps rather than one per index bit).
/// That dimension's generator matrix is Pascal's triangle mod 2: by Lucas' theorem the
/// binomial coefficient `C(b, j)` is odd exactly where the bits of `j` are a subset of
/// those of `b`, so bit `j` of the reversed coordinate is the XOR of the index bits `b`
/// whose positions are supersets of `j`'s. That superset sum is taken over one bit of the
/// position at a time: in step `k`, every position `j` without bit `k` takes in position
/// `j + 2^k`.
#[inline(always)]
fn pascal_product(mut x: u32) -> u32 {
    x ^= (x >> 1) & 0x5555_5555;
    x ^= (x >> 2) & 0x3333_3333;
    x ^= (x >> 4) & 0x0f0f_0f0f;
    x ^= (x >> 8) & 0x00ff_00ff;
    x ^= (x >> 16) & 0x0000_ffff;
    x
}

/// One mix of a 64-bit state with a word (a bijection in `w` for fixed `h`), cheaper than
/// [`hash_u64s`] when `h` is already well mixed.
#[inline(always)]
pub fn mix_word(h: u64, w: u64) -> u64 {
    mix64(h ^ w.wrapping_add(1).wrapping_mul(0x9e37_79b9_7f4a_7c15))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Seeds used throughout, built the way the renderer builds them.
    fn pixel_seed(global: u64, x: u64, y: u64) -> u64 {
        hash_u64s(&[global, x, y])
    }

    /// Plain pseudo-random reference sampler (splitmix64 stream).
    struct SplitMix64(u64);

    impl SplitMix64 {
        fn next_f64(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
            (mix64(self.0) >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
        }
    }

    /// Published 32-bit direction numbers for Sobol dimensions 1..=3 (as in
    /// Burley's reference code, derived from Joe–Kuo new-joe-kuo-6.21201).
    const REFERENCE_DIRECTIONS: [[u32; 32]; 3] = [
        [
            0x80000000, 0xc0000000, 0xa0000000, 0xf0000000, 0x88000000, 0xcc000000, 0xaa000000,
            0xff000000, 0x80800000, 0xc0c00000, 0xa0a00000, 0xf0f00000, 0x88880000, 0xcccc0000,
            0xaaaa0000, 0xffff0000, 0x80008000, 0xc000c000, 0xa000a000, 0xf000f000, 0x88008800,
            0xcc00cc00, 0xaa00aa00, 0xff00ff00, 0x80808080, 0xc0c0c0c0, 0xa0a0a0a0, 0xf0f0f0f0,
            0x88888888, 0xcccccccc, 0xaaaaaaaa, 0xffffffff,
        ],
        [
            0x80000000, 0xc0000000, 0x60000000, 0x90000000, 0xe8000000, 0x5c000000, 0x8e000000,
            0xc5000000, 0x68800000, 0x9cc00000, 0xee600000, 0x55900000, 0x80680000, 0xc09c0000,
            0x60ee0000, 0x90550000, 0xe8808000, 0x5cc0c000, 0x8e606000, 0xc5909000, 0x6868e800,
            0x9c9c5c00, 0xeeee8e00, 0x5555c500, 0x8000e880, 0xc0005cc0, 0x60008e60, 0x9000c590,
            0xe8006868, 0x5c009c9c, 0x8e00eeee, 0xc5005555,
        ],
        [
            0x80000000, 0xc0000000, 0x20000000, 0x50000000, 0xf8000000, 0x74000000, 0xa2000000,
            0x93000000, 0xd8800000, 0x25400000, 0x59e00000, 0xe6d00000, 0x78080000, 0xb40c0000,
            0x82020000, 0xc3050000, 0x208f8000, 0x51474000, 0xfbea2000, 0x75d93000, 0xa0858800,
            0x914e5400, 0xdbe79e00, 0x25db6d00, 0x58800080, 0xe54000c0, 0x79e00020, 0xb6d00050,
            0x800800f8, 0xc00c0074, 0x200200a2, 0x50050093,
        ],
    ];

    /// Index of the interval `[i/n, (i+1)/n)` containing `v` (n a power of
    /// two, so `v * n` is exact).
    fn cell(v: f32, n: u32) -> usize {
        assert!((0.0..1.0).contains(&v), "value {v} outside [0, 1)");
        (v * n as f32) as usize
    }

    /// Asserts that the first `2^m` points of dims `(dx, dy)` form a
    /// (0, m, 2)-net: every elementary interval of area `2^-m` holds exactly
    /// one point.
    fn assert_zero_m_2_net(dx: u32, dy: u32, m: u32, seed: u64) {
        let n = 1u32 << m;
        let pts: Vec<(f32, f32)> = (0..n)
            .map(|i| (sobol_owen(i, dx, seed), sobol_owen(i, dy, seed)))
            .collect();
        for a in 0..=m {
            let (nx, ny) = (1u32 << a, 1u32 << (m - a));
            let mut counts = vec![0u32; n as usize];
            for &(x, y) in &pts {
                counts[cell(x, nx) * ny as usize + cell(y, ny)] += 1;
            }
            assert!(
                counts.iter().all(|&c| c == 1),
                "dims ({dx},{dy}), m={m}, shape 2^-{a} x 2^-{}: not one point per cell",
                m - a
            );
        }
    }

    #[test]
    fn direction_numbers_match_joe_kuo_reference() {
        for (bit, &v) in DIRECTIONS[0].iter().enumerate() {
            assert_eq!(v, 1u32 << (31 - bit), "dim 0 bit {bit}");
        }
        for d in 1..4 {
            assert_eq!(DIRECTIONS[d], REFERENCE_DIRECTIONS[d - 1], "dim {d}");
        }
        // Dimension 0 is the van der Corput radical inverse.
        for i in [0u32, 1, 2, 3, 7, 12345, 0xdead_beef, u32::MAX] {
            assert_eq!(sobol(i, 0), i.reverse_bits());
        }
        // First unscrambled points of dim 1: 0, 1/2, 3/4, 1/4, 5/8 ...
        let first: Vec<u32> = (0..5).map(|i| sobol(i, 1)).collect();
        assert_eq!(
            first,
            [0, 0x8000_0000, 0xc000_0000, 0x4000_0000, 0xa000_0000]
        );
    }

    /// [`sobol_owen`] by its definition: the nested scramble of the index, the Sobol
    /// coordinate of the shuffled index (its low 24 bits), the nested scramble of that with
    /// the coordinate's seed, the top 24 bits as a fraction.
    fn sobol_owen_by_definition(index: u32, dim: u32, seed: u64) -> f32 {
        let pad_seed = pad_seed(scramble_seed(seed), dim / PAD_DIMS);
        let c = dim % PAD_DIMS;
        let shuffled = nested_uniform_scramble(index, pad_seed) & 0xff_ffff;
        let x = nested_uniform_scramble(sobol(shuffled, c as usize), coordinate_seed(pad_seed, c));
        fixed_to_unit_f32(x)
    }

    #[test]
    fn the_fast_pad_is_the_definition_bit_for_bit() {
        let mut rng = SplitMix64(3);
        let mut word = || (rng.next_f64() * 4_294_967_296.0) as u32;
        for i in 0..20_000 {
            // Small indices (the usual ones) and any 32-bit index.
            let index = if i % 2 == 0 { word() % 4096 } else { word() };
            let (dim, seed) = (word() % 64, u64::from(word()) << 32 | u64::from(word()));
            assert_eq!(
                sobol_owen(index, dim, seed).to_bits(),
                sobol_owen_by_definition(index, dim, seed).to_bits(),
                "index {index}, dim {dim}, seed {seed:#x}"
            );
        }
        // Fewer coordinates are the first of all four.
        let (r, s) = (12345u32.reverse_bits(), pad_seed(7, 3));
        let four: [f32; 4] = pad_coords(r, s);
        let two: [f32; 2] = pad_coords(r, s);
        assert_eq!(&four[..2], &two[..]);
    }

    /// The five-step product is the direction numbers' one-bit-at-a-time product, for
    /// every 24-bit index with at most three bits set and for random ones.
    #[test]
    fn dimension_one_in_five_steps_is_the_direction_product() {
        let by_directions = |x: u32| {
            (0..INDEX_BITS)
                .filter(|&b| x >> b & 1 == 1)
                .fold(0, |y, b| y ^ REVERSED_DIRECTIONS[1][b])
        };
        let mut indices: Vec<u32> = vec![0];
        for a in 0..INDEX_BITS {
            for b in a..INDEX_BITS {
                for c in b..INDEX_BITS {
                    indices.push(1 << a | 1 << b | 1 << c);
                }
            }
        }
        let mut rng = SplitMix64(11);
        indices.extend((0..100_000).map(|_| (rng.next_f64() * 16_777_216.0) as u32));
        for x in indices {
            assert_eq!(pascal_product(x), by_directions(x), "index bits {x:#08x}");
        }
    }

    #[test]
    fn scramble_is_nested_and_bijective() {
        let mut rng = SplitMix64(42);
        for _ in 0..2000 {
            let x = (rng.next_f64() * 4_294_967_296.0) as u32;
            let seed = (rng.next_f64() * 4_294_967_296.0) as u32;
            let y = nested_uniform_scramble(x, seed);
            // Flipping bit j must leave all more significant output bits
            // unchanged (nested property) and must flip output bit j
            // (bijectivity at every level).
            for j in 0..32 {
                let y2 = nested_uniform_scramble(x ^ (1 << j), seed);
                let diff = y ^ y2;
                assert_eq!(diff >> j, 1, "x={x:#x} seed={seed:#x} bit {j}");
            }
        }
        // The scramble actually depends on the seed.
        assert_ne!(nested_uniform_scramble(0, 1), nested_uniform_scramble(0, 2));
    }

    #[test]
    fn one_dimensional_stratification() {
        for seed in [pixel_seed(0, 0, 0), pixel_seed(7, 123, 456), 0, u64::MAX] {
            for k in 0..=10 {
                let n = 1u32 << k;
                for dim in 0..8 {
                    let mut counts = vec![0u32; n as usize];
                    for i in 0..n {
                        counts[cell(sobol_owen(i, dim, seed), n)] += 1;
                    }
                    assert!(
                        counts.iter().all(|&c| c == 1),
                        "seed {seed:#x}, N={n}, dim {dim}: not stratified: {counts:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn two_dimensional_net_property() {
        for seed in [pixel_seed(0, 0, 0), pixel_seed(1, 640, 480), 0] {
            for m in 2..=8 {
                // Pad 0 coordinates 0 and 1.
                assert_zero_m_2_net(0, 1, m, seed);
                // Pad 1 coordinates 0 and 1 (independently scrambled).
                assert_zero_m_2_net(4, 5, m, seed);
            }
        }
    }

    #[test]
    fn dims_2_3_of_pad_0_keep_sobol_structure() {
        // Sobol dims 2 and 3 are not a (0, 2)-sequence, so compare against
        // the unscrambled sequence: Owen scrambling (of the index and of each
        // coordinate) maps elementary intervals to elementary intervals, so
        // the per-cell occupancy histogram of the first 2^m points must be
        // exactly that of the plain Sobol points, for every shape.
        for seed in [pixel_seed(0, 0, 0), pixel_seed(3, 9, 27)] {
            for m in 2..=8 {
                let n = 1u32 << m;
                for a in 0..=m {
                    let (nx, ny) = (1u32 << a, 1u32 << (m - a));
                    let histogram = |pts: &mut dyn Iterator<Item = (f32, f32)>| {
                        let mut counts = vec![0u32; n as usize];
                        for (x, y) in pts {
                            counts[cell(x, nx) * ny as usize + cell(y, ny)] += 1;
                        }
                        let mut occupancy = vec![0u32; n as usize + 1];
                        for c in counts {
                            occupancy[c as usize] += 1;
                        }
                        occupancy
                    };
                    let plain = histogram(&mut (0..n).map(|i| {
                        (
                            fixed_to_unit_f32(sobol(i, 2)),
                            fixed_to_unit_f32(sobol(i, 3)),
                        )
                    }));
                    let scrambled = histogram(
                        &mut (0..n).map(|i| (sobol_owen(i, 2, seed), sobol_owen(i, 3, seed))),
                    );
                    assert_eq!(plain, scrambled, "m={m}, a={a}");
                    // Sobol' (2, 3) projection has t <= 1: at most 2 per cell.
                    assert!(scrambled.iter().skip(3).all(|&c| c == 0), "m={m}, a={a}");
                }
            }
        }
    }

    #[test]
    fn seeds_differ_and_values_in_unit_interval() {
        let seeds: Vec<u64> = (0..8).map(|x| pixel_seed(0, x, 0)).collect();
        for (i, &s1) in seeds.iter().enumerate() {
            for &s2 in &seeds[i + 1..] {
                let mut equal = 0;
                for index in 0..64 {
                    for dim in 0..8 {
                        if sobol_owen(index, dim, s1) == sobol_owen(index, dim, s2) {
                            equal += 1;
                        }
                    }
                }
                assert_eq!(equal, 0, "seeds {s1:#x} and {s2:#x} share values");
            }
        }
        // Neighbouring pixels and different global seeds also differ.
        assert_ne!(
            sobol_owen(0, 0, pixel_seed(0, 1, 2)),
            sobol_owen(0, 0, pixel_seed(0, 2, 1))
        );
        assert_ne!(
            sobol_owen(0, 0, pixel_seed(0, 1, 2)),
            sobol_owen(0, 0, pixel_seed(1, 1, 2))
        );

        let mut rng = SplitMix64(7);
        let dims = [0u32, 1, 2, 3, 4, 5, 31, 1000, u32::MAX - 1, u32::MAX];
        let indices = [0u32, 1, 2, 1023, 1024, u32::MAX - 1, u32::MAX];
        for &seed in &[0u64, 1, u64::MAX, seeds[3]] {
            for &dim in &dims {
                for &index in &indices {
                    let v = sobol_owen(index, dim, seed);
                    assert!((0.0..1.0).contains(&v), "{index} {dim} {seed}: {v}");
                }
            }
        }
        for _ in 0..200_000 {
            let index = (rng.next_f64() * 4_294_967_296.0) as u32;
            let dim = (rng.next_f64() * 4_294_967_296.0) as u32;
            let seed = mix64(index as u64 ^ ((dim as u64) << 32));
            let v = sobol_owen(index, dim, seed);
            assert!((0.0..1.0).contains(&v), "{index} {dim} {seed}: {v}");
        }
        // The conversion saturates just below one.
        assert_eq!(ONE_MINUS_EPSILON.to_bits(), 0x3f7f_ffff);
        assert_eq!(fixed_to_unit_f32(u32::MAX), ONE_MINUS_EPSILON);
        assert_eq!(fixed_to_unit_f32(0), 0.0);
        assert_eq!(fixed_to_unit_f32(0x8000_0000), 0.5);
    }

    #[test]
    fn pads_are_independently_scrambled() {
        let seed = pixel_seed(5, 6, 7);
        // Same Sobol coordinate in different pads must not repeat values.
        for d in 0..4 {
            for pad in 1..4 {
                let equal = (0..256)
                    .filter(|&i| sobol_owen(i, d, seed) == sobol_owen(i, d + 4 * pad, seed))
                    .count();
                assert_eq!(equal, 0, "dim {d} vs pad {pad}");
            }
        }
        // Cross-pad pairs behave like independent stratified samples:
        // E[x*y] = 1/4 (identical pads would give E[x^2] = 1/3).
        let n = 4096;
        for (a, b) in [(0u32, 4u32), (1, 9), (3, 7), (2, 14)] {
            let mean = (0..n)
                .map(|i| sobol_owen(i, a, seed) as f64 * sobol_owen(i, b, seed) as f64)
                .sum::<f64>()
                / n as f64;
            assert!((mean - 0.25).abs() < 5e-3, "dims ({a},{b}): E[xy] = {mean}");
        }
    }

    #[test]
    fn integration_accuracy() {
        // Mean of x*y over 4096 points of dims (4, 5).
        let seed = pixel_seed(0, 17, 42);
        let n = 4096;
        let mean: f64 = (0..n)
            .map(|i| sobol_owen(i, 4, seed) as f64 * sobol_owen(i, 5, seed) as f64)
            .sum::<f64>()
            / n as f64;
        assert!((mean - 0.25).abs() < 1e-3, "mean of x*y = {mean}");

        // exp(-(x^2 + y^2)) over the unit square: (sqrt(pi)/2 * erf(1))^2.
        let exact = 0.746_824_132_812_427_f64.powi(2);
        let f = |x: f64, y: f64| (-(x * x + y * y)).exp();
        let n = 1024u32;
        let seeds = 32u64;
        let (mut se_sobol, mut se_random) = (0.0f64, 0.0f64);
        for s in 0..seeds {
            let seed = pixel_seed(12345, s, 0);
            let est_sobol = (0..n)
                .map(|i| f(sobol_owen(i, 0, seed) as f64, sobol_owen(i, 1, seed) as f64))
                .sum::<f64>()
                / n as f64;
            let mut rng = SplitMix64(seed);
            let est_random = (0..n)
                .map(|_| {
                    let x = rng.next_f64();
                    f(x, rng.next_f64())
                })
                .sum::<f64>()
                / n as f64;
            se_sobol += (est_sobol - exact).powi(2);
            se_random += (est_random - exact).powi(2);
        }
        let rms_sobol = (se_sobol / seeds as f64).sqrt();
        let rms_random = (se_random / seeds as f64).sqrt();
        println!("RMS error N={n}: owen-sobol {rms_sobol:.3e}, random {rms_random:.3e}");
        assert!(
            rms_sobol * 4.0 < rms_random,
            "owen-sobol RMS {rms_sobol:e} not 4x below random RMS {rms_random:e}"
        );
    }

    #[test]
    fn deterministic() {
        let seed = pixel_seed(99, 3, 4);
        for index in [0u32, 1, 5, 1000, u32::MAX] {
            for dim in [0u32, 1, 2, 3, 4, 9, 4095, u32::MAX] {
                let a = sobol_owen(index, dim, seed);
                let b = sobol_owen(index, dim, seed);
                assert_eq!(a.to_bits(), b.to_bits());
            }
        }
        assert_eq!(hash_u64s(&[1, 2, 3]), hash_u64s(&[1, 2, 3]));
        assert_ne!(hash_u64s(&[1, 2, 3]), hash_u64s(&[3, 2, 1]));
        assert_ne!(hash_u64s(&[]), hash_u64s(&[0]));
        assert_ne!(hash_u64s(&[0]), hash_u64s(&[0, 0]));
        // Results are independent of evaluation order / other calls.
        let forward: Vec<u32> = (0..16).map(|i| sobol_owen(i, 6, seed).to_bits()).collect();
        let backward: Vec<u32> = (0..16)
            .rev()
            .map(|i| sobol_owen(i, 6, seed).to_bits())
            .collect();
        assert!(forward.iter().eq(backward.iter().rev()));
    }
}
