//! Correlated multi-jittered sampling (Kensler, "Correlated Multi-Jittered Sampling",
//! Pixar Technical Memo 13-01, 2013), the pattern of Mitsuba 3's `multijitter` sampler.
//!
//! A pixel's `count` samples form one pattern per pair of dimensions. With the cells of a
//! `cols × rows` grid (`2^⌈k/2⌉ × 2^⌊k/2⌋` for `count = 2^k`, else `rows = ⌊√count⌋`,
//! `cols = ⌈count / rows⌉`; where `cols · rows > count`, the samples take a random subset
//! of the cells: Mitsuba rounds the count up instead), sample `i` takes the
//! cell of its shuffled index, and within the cell a sub-cell that makes the pattern
//! n-rooks too: when `count = cols · rows`, each cell holds one point and each of the
//! `count` columns and rows of width `1/count` holds one point. The point is jittered
//! uniformly within its sub-cell.
//!
//! Dimensions are laid out in pads of four, as the Sobol sampler's ([`crate::sobol`]):
//! coordinates 0 and 1 of a pad are one 2D pattern; 2 and 3 are another in the camera's
//! pad (film and lens), and two stratified single numbers (one point in each of `count`
//! equal intervals, jittered) in the others, where the layout reads them one by one
//! (roulette, lobe choice). Each has its own shuffle, so that different uses are
//! independently randomised ("padding"). A coordinate of a 2D pattern read alone (time)
//! is stratified too (n-rooks).
//!
//! Against the Owen-scrambled Sobol sampler, whose 2D pads are (0, 2)-nets, the pattern
//! needs the sample count in advance and has fewer stratified intervals per pair, but it
//! integrates edges (visibility, the borders of lights and objects) with less variance:
//! README, "The multi-jittered sampler".
//!
//! Sample indices at or beyond `count` start new patterns (index `i` is position
//! `i mod count` of pattern `i / count`, seeded apart), so every index has its numbers
//! and each whole block of `count` indices is stratified.
//!
//! Everything is integer hashing, one permutation loop and IEEE `f32` arithmetic without
//! fused operations, so a loop of it across paths ([`crate::sampler::VertexBatch`]) gives
//! the same bits as one call.

use crate::math::ONE_MINUS_EPSILON;
use crate::sobol::hash32;

/// Pattern sizes above this are split into patterns of this size (each whole block of
/// it stratified): it keeps every value the arithmetic below divides below 2²⁰, where
/// [`div`] is exact.
const MAX_COUNT: u32 = 1 << 16;

/// `v / d` for `v < 2²⁰` and `1 ≤ d ≤ 2²⁰`, given `inv = 1 / d` in `f32`: exact, since
/// `(v + ½) / d` lies at least `½ / d` from an integer and the two roundings err by less
/// than `v / d · 2⁻²³ < ⅛ / d`. Float arithmetic, because SIMD has no integer division.
#[inline(always)]
fn div(v: u32, inv: f32) -> u32 {
    // Through i32, which SIMD converts natively (u32 only with AVX-512).
    ((v as i32 as f32 + 0.5) * inv) as i32 as u32
}

/// One length the pattern permutes: the length, its permutation domain (the smallest
/// all-ones value at least `len - 1`) and its reciprocal.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Len {
    len: u32,
    mask: u32,
    inv: f32,
    /// `1 / len` in `f64`, for indices of any size.
    inv64: f64,
    /// `log2 len` where `len` is a power of two.
    shift: u32,
}

impl Len {
    const fn new(len: u32) -> Len {
        Len {
            len,
            // `len - 1` for a power of two (0 for 1), else the next all-ones value.
            mask: if len.is_power_of_two() {
                len - 1
            } else {
                u32::MAX >> (len - 1).leading_zeros()
            },
            inv: 1.0 / len as f32,
            inv64: 1.0 / len as f64,
            shift: len.trailing_zeros(),
        }
    }
}

/// Kensler's permutation of `0..len` for seed `p`: a hash that is a bijection on
/// `0..=mask`, walked until it lands below `len` (cycle walking), then offset by a
/// function of the seed modulo `len`. `WALK = false` takes the first round as the
/// answer: exact only where `len` is a power of two (no round lands outside), and then
/// free of loops, so that a loop of it across paths vectorises.
#[inline(always)]
fn permute<const WALK: bool>(index: u32, n: Len, p: u32) -> u32 {
    let w = n.mask;
    let mut i = index;
    loop {
        i ^= p;
        i = i.wrapping_mul(0xe170_893d);
        i ^= p >> 16;
        i ^= (i & w) >> 4;
        i ^= p >> 8;
        i = i.wrapping_mul(0x0929_eb3f);
        i ^= p >> 23;
        i ^= (i & w) >> 1;
        i = i.wrapping_mul(1 | p >> 27);
        i = i.wrapping_mul(0x6935_fa69);
        i ^= (i & w) >> 11;
        i = i.wrapping_mul(0x74dc_b303);
        i ^= (i & w) >> 2;
        i = i.wrapping_mul(0x9e50_1cc3);
        i ^= (i & w) >> 2;
        i = i.wrapping_mul(0xc860_a3df);
        i &= w;
        i ^= i >> 5;
        if !WALK || i < n.len {
            break;
        }
    }
    // Kensler adds the seed modulo `len`; its top 20 bits here, so that `div` applies
    // (for a power of two, the same as a mask).
    let offset = p >> 12;
    if !WALK {
        return (i + offset) & w;
    }
    let offset = offset - div(offset, n.inv) * n.len;
    let i = i + offset;
    if i >= n.len {
        i - n.len
    } else {
        i
    }
}

/// The shape of one pattern of `count` samples: the grid and the permutation domains.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pattern {
    /// Samples per pattern, at least 1.
    count: Len,
    /// Grid columns and rows, and their product (`cols · rows ≥ count`).
    cols: Len,
    rows: Len,
    cells: Len,
    /// Bits of jitter within a cell's column or row of width `1 / cells` (2D), and within
    /// a stratum of width `1 / count` (1D): few enough that the fine position plus the
    /// jitter, scaled, stays in its column, and at most 16, so that one hash gives both
    /// jitters of a point.
    jitter_bits: u32,
    jitter_bits_1d: u32,
    /// Whether every length is a power of two (then no permutation walks).
    powers_of_two: bool,
}

/// Bits of jitter within one of `n` fine intervals: what 21 bits (f32's 24 less three of
/// headroom for the rounding of the scaling: [`place`]) leave after the fine position's
/// (`n - 1`), at most 16.
const fn jitter_bits(n: u32) -> u32 {
    let bits = 21 - (32 - (n - 1).leading_zeros());
    if bits < 16 {
        bits
    } else {
        16
    }
}

/// How many powers of two a pattern can count: `2^0` to [`MAX_COUNT`].
const POWERS_OF_TWO: usize = MAX_COUNT.trailing_zeros() as usize + 1;
const _: () = assert!(MAX_COUNT.is_power_of_two());

/// The patterns of `2^k` samples for `k` in `0..POWERS_OF_TWO`, made at compile time: the
/// per-path sampler takes its pattern at every pad it draws
/// ([`crate::sampler::PixelSampler`] keeps only the count), and making one costs eight
/// divisions. A `static`, so that indexing it does not copy the table.
static POWER_OF_TWO_PATTERNS: [Pattern; POWERS_OF_TWO] = {
    let mut patterns = [Pattern::of_power_of_two(0); POWERS_OF_TWO];
    let mut k = 1;
    while k < POWERS_OF_TWO {
        patterns[k] = Pattern::of_power_of_two(k as u32);
        k += 1;
    }
    patterns
};

impl Default for Pattern {
    fn default() -> Pattern {
        Pattern::new(1)
    }
}

impl Pattern {
    /// The pattern of `count` samples (0 is taken as 1; above 2¹⁶, patterns of 2¹⁶).
    /// A power of two `2^k` makes a `2^⌈k/2⌉ × 2^⌊k/2⌋` grid (made at compile time),
    /// any other count a grid of `⌊√count⌋` rows and `⌈count / rows⌉` columns.
    #[inline]
    pub fn new(count: u32) -> Pattern {
        let count = count.clamp(1, MAX_COUNT);
        if count.is_power_of_two() {
            return POWER_OF_TWO_PATTERNS[count.trailing_zeros() as usize];
        }
        // ⌊√count⌋ in integers (no float rounding at perfect squares).
        let mut rows = (count as f64).sqrt() as u32;
        while rows * rows > count {
            rows -= 1;
        }
        while (rows + 1) * (rows + 1) <= count {
            rows += 1;
        }
        Pattern::of_grid(count, count.div_ceil(rows), rows)
    }

    /// The pattern of `count` samples on a `cols × rows` grid (`cols · rows ≥ count`).
    const fn of_grid(count: u32, cols: u32, rows: u32) -> Pattern {
        let cells = cols * rows;
        Pattern {
            count: Len::new(count),
            cols: Len::new(cols),
            rows: Len::new(rows),
            cells: Len::new(cells),
            jitter_bits: jitter_bits(cells),
            jitter_bits_1d: jitter_bits(count),
            powers_of_two: count.is_power_of_two(),
        }
    }

    /// The pattern of `2^k` samples.
    const fn of_power_of_two(k: u32) -> Pattern {
        Pattern::of_grid(1 << k, 1 << k.div_ceil(2), 1 << (k / 2))
    }

    /// Samples per pattern.
    pub fn count(&self) -> u32 {
        self.count.len
    }

    /// Whether the pattern needs no permutation walks ([`pad_coords_with`]'s loop-free form applies).
    pub fn is_power_of_two(&self) -> bool {
        self.powers_of_two
    }
}

/// The first `N` (at most 4) coordinates of one pad for sample `index` of a pixel whose
/// pad seed is `pad_seed` ([`crate::sobol::pad_seed`]), all in `[0, 1)`: coordinates 0
/// and 1 are one 2D correlated multi-jittered point; 2 and 3 are another where
/// `TWO_PAIRS` (the camera's pad: film and lens), else two stratified single numbers
/// (roulette, lobe choice: one number each). Each has its own shuffle.
#[inline(always)]
pub fn pad_coords<const N: usize, const TWO_PAIRS: bool>(
    index: u32,
    pattern: Pattern,
    pad_seed: u32,
) -> [f32; N] {
    pad_coords_with::<N, TWO_PAIRS, true>(index, pattern, pad_seed)
}

/// [`pad_coords`] for one path in the form that costs least: the loop-free one where it
/// is exact ([`Pattern::is_power_of_two`]), else the walking one; the same numbers.
/// Loops across paths take the branch once, outside the loop, instead.
#[inline(always)]
pub fn pad_coords_auto<const N: usize, const TWO_PAIRS: bool>(
    index: u32,
    pattern: Pattern,
    pad_seed: u32,
) -> [f32; N] {
    if pattern.powers_of_two {
        pad_coords_with::<N, TWO_PAIRS, false>(index, pattern, pad_seed)
    } else {
        pad_coords::<N, TWO_PAIRS>(index, pattern, pad_seed)
    }
}

/// [`pad_coords`], in its loop-free form where `!WALK`: exact only for a pattern whose
/// lengths are powers of two ([`Pattern::is_power_of_two`]), where it gives the same
/// numbers in code that vectorises across paths.
#[inline(always)]
pub fn pad_coords_with<const N: usize, const TWO_PAIRS: bool, const WALK: bool>(
    index: u32,
    pattern: Pattern,
    pad_seed: u32,
) -> [f32; N] {
    debug_assert!(WALK || pattern.powers_of_two);
    // Index `i` is position `i mod count` of pattern `i / count`; pattern 0 keeps the
    // pad's seed. The quotient in f64, exact for every u32 (as `div` is below 2²⁰), and
    // without a branch to an integer division, which would keep the loops scalar.
    let count = pattern.count;
    let block = ((index as f64 + 0.5) * count.inv64) as u32;
    let s = index - block * count.len;
    let p = if block == 0 {
        pad_seed
    } else {
        hash32(pad_seed ^ block.wrapping_mul(0x9e37_79b9))
    };
    let mut out = [0.0f32; N];
    let [x, y] = point::<WALK>(s, pattern, p, N > 1);
    out[0] = x;
    if N > 1 {
        out[1] = y;
    }
    if N > 2 {
        let q = hash32(p ^ 0x85eb_ca6b);
        if TWO_PAIRS {
            let [x, y] = point::<WALK>(s, pattern, q, N > 3);
            out[2] = x;
            if N > 3 {
                out[3] = y;
            }
        } else {
            out[2] = single::<WALK>(s, pattern, q);
            if N > 3 {
                out[3] = single::<WALK>(s, pattern, hash32(q ^ 0x68e3_1da4));
            }
        }
    }
    out
}

/// `(fine + (jitter + ½) / 2^bits) / len` for a jitter of `bits` bits (`fine < len`,
/// `len · 2^bits ≤ 2²¹`: [`jitter_bits`]): the sum is exact, and the scaling errs by
/// less than a quarter of the jitter's step, so the number stays in the fine interval
/// `[fine / len, (fine + 1) / len)`.
#[inline(always)]
fn place(fine: u32, jitter: u32, bits: u32, inv_len: f32) -> f32 {
    let scale = (1u32 << bits) as f32;
    // The jitter's midpoint: half a step from either end of the interval, more than the
    // scaling's error (below 2²¹ steps, under a quarter of one).
    let v = fine as i32 as f32 * scale + jitter as i32 as f32 + 0.5;
    (v * (inv_len / scale)).min(ONE_MINUS_EPSILON)
}

/// Kensler's `cmj`: point `s` of the 2D pattern with seed `p` (its second coordinate
/// only where `both`). The shuffled index picks the cell; the column's and the row's
/// permutations pick the sub-cell (the same permutation for every cell of a column or
/// row: the "correlated" part, which keeps the pattern n-rooks); a jitter places the
/// point within it.
#[inline(always)]
fn point<const WALK: bool>(s: u32, pattern: Pattern, p: u32, both: bool) -> [f32; 2] {
    let Pattern {
        cols,
        rows,
        cells,
        jitter_bits: bits,
        ..
    } = pattern;
    let c = permute::<WALK>(s, cells, p.wrapping_mul(0x5163_3e2d));
    // The cell's row and column (a shift and a mask for powers of two: the same).
    let y = if WALK {
        div(c, cols.inv)
    } else {
        c >> cols.shift
    };
    let x = c - y * cols.len;
    let sy = permute::<WALK>(y, rows, p.wrapping_mul(0x63d8_3595));
    // One hash for both jitters (`bits` ≤ 16 each).
    let h = hash32(s ^ p.wrapping_mul(0xa399_d265));
    // The fine column `x · rows + sy` of `cells`, and the fine row likewise.
    let u = place(x * rows.len + sy, h >> (32 - bits), bits, cells.inv);
    if !both {
        return [u, 0.0];
    }
    let sx = permute::<WALK>(x, cols, p.wrapping_mul(0xa511_e9b3));
    let v = place(y * cols.len + sx, h & ((1 << bits) - 1), bits, cells.inv);
    [u, v]
}

/// One stratified number: sample `s`'s stratum of `count` under seed `q`, jittered.
#[inline(always)]
fn single<const WALK: bool>(s: u32, pattern: Pattern, q: u32) -> f32 {
    let stratum = permute::<WALK>(s, pattern.count, q);
    let bits = pattern.jitter_bits_1d;
    let j = hash32(s ^ q.wrapping_mul(0x711a_d6a5)) >> (32 - bits);
    place(stratum, j, bits, pattern.count.inv)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn points(count: u32, seed: u32, first: u32) -> Vec<[f32; 4]> {
        let pattern = Pattern::new(count);
        (first..first + count)
            .map(|i| pad_coords::<4, true>(i, pattern, seed))
            .collect()
    }

    /// The compile-time table's entry for `2^k` is the `2^⌈k/2⌉ × 2^⌊k/2⌋` grid
    /// `Pattern::new` describes, made at run time field for field (its index and its
    /// grids); 0 counts as 1, and counts past [`MAX_COUNT`] take the largest.
    #[test]
    fn power_of_two_patterns_made_at_compile_time_match_run_time_ones() {
        for k in 0..=MAX_COUNT.trailing_zeros() {
            let (cols, rows) = std::hint::black_box((1u32 << k.div_ceil(2), 1u32 << (k / 2)));
            let run_time = Pattern::of_grid(std::hint::black_box(1 << k), cols, rows);
            assert_eq!(Pattern::new(1 << k), run_time, "2^{k}");
        }
        assert_eq!(Pattern::new(1 << 20), Pattern::new(MAX_COUNT));
        assert_eq!(Pattern::new(MAX_COUNT).count(), MAX_COUNT);
        assert_eq!(Pattern::new(0), Pattern::new(1));
    }

    fn singles(count: u32, seed: u32, first: u32) -> Vec<[f32; 4]> {
        let pattern = Pattern::new(count);
        (first..first + count)
            .map(|i| pad_coords::<4, false>(i, pattern, seed))
            .collect()
    }

    #[test]
    fn grids_cover_the_count() {
        for count in 1..300u32 {
            let p = Pattern::new(count);
            assert!(p.cols.len * p.rows.len >= count, "{count}");
            let (cols, rows) = (p.cols.len, p.rows.len);
            if count.is_power_of_two() {
                assert_eq!(cols * rows, count);
                assert!(cols == rows || cols == 2 * rows, "{count}");
            } else {
                assert!(
                    rows * rows <= count && (rows + 1) * (rows + 1) > count,
                    "{count}"
                );
            }
            assert!(cols >= rows);
        }
    }

    #[test]
    fn permutations_are_bijections() {
        for len in [1u32, 2, 3, 7, 8, 9, 36, 63, 64, 65, 100] {
            for p in [0u32, 1, 0xdead_beef, 12345] {
                let mut seen = vec![false; len as usize];
                for i in 0..len {
                    let j = permute::<true>(i, Len::new(len), p);
                    if len.is_power_of_two() {
                        assert_eq!(permute::<false>(i, Len::new(len), p), j);
                    }
                    assert!(!seen[j as usize], "len {len}, seed {p}");
                    seen[j as usize] = true;
                }
            }
        }
    }

    #[test]
    fn float_division_is_exact_below_its_bound() {
        for d in [
            1u32,
            2,
            3,
            7,
            10,
            11,
            12,
            64,
            100,
            132,
            1000,
            65536,
            (1 << 20) - 1,
        ] {
            let inv = 1.0 / d as f32;
            for v in (0..1u32 << 20).step_by(if d < 100 { 1 } else { 7 }) {
                assert_eq!(div(v, inv), v / d, "{v} / {d}");
            }
            let v = (1 << 20) - 1;
            assert_eq!(div(v, inv), v / d, "{v} / {d}");
        }
    }

    /// The loop-free form gives the same numbers wherever it applies.
    #[test]
    fn the_fast_form_is_the_walking_one_for_powers_of_two() {
        for count in [1u32, 2, 8, 32, 64, 128, 1024, MAX_COUNT] {
            let pattern = Pattern::new(count);
            assert!(pattern.is_power_of_two());
            // All of a small pattern, and the start and end of the largest's first two.
            let indices =
                (0..3 * count.min(1024)).chain((2 * count).saturating_sub(64)..2 * count + 64);
            for i in indices {
                for seed in [1u32, 0x8765_4321] {
                    let a: [f32; 4] = pad_coords::<4, true>(i, pattern, seed);
                    let b: [f32; 4] = pad_coords_with::<4, true, false>(i, pattern, seed);
                    assert_eq!(a, b, "{count}, {i}");
                    let a: [f32; 3] = pad_coords::<3, false>(i, pattern, seed);
                    let b: [f32; 3] = pad_coords_with::<3, false, false>(i, pattern, seed);
                    assert_eq!(a, b, "{count}, {i}");
                    // Fewer coordinates are the first of more.
                    let c: [f32; 1] = pad_coords_with::<1, false, false>(i, pattern, seed);
                    assert_eq!(c[0], a[0]);
                    let d: [f32; 4] = pad_coords::<4, false>(i, pattern, seed);
                    assert_eq!(d[..3], a);
                    // The per-path sampler's form: two single numbers after the pair.
                    let g: [f32; 4] = pad_coords_with::<4, false, false>(i, pattern, seed);
                    assert_eq!(d, g, "{count}, {i}");
                    assert_eq!(pad_coords_auto::<4, false>(i, pattern, seed), d);
                    let e: [f32; 2] = pad_coords::<2, true>(i, pattern, seed);
                    let f: [f32; 4] = pad_coords::<4, true>(i, pattern, seed);
                    assert_eq!(e, f[..2]);
                }
            }
        }
        let other = Pattern::new(100);
        assert!(!other.is_power_of_two());
        for i in 0..300 {
            assert_eq!(
                pad_coords_auto::<4, false>(i, other, 5),
                pad_coords::<4, false>(i, other, 5)
            );
        }
    }

    /// A full grid (`count = cols · rows`): in each of the pad's two 2D patterns, one
    /// point per cell and one per column and row of width `1/count`; for the first
    /// pattern and a later one.
    #[test]
    fn full_patterns_are_multi_jittered() {
        for count in [1u32, 2, 4, 6, 8, 12, 16, 32, 64, 100, 110] {
            let p = Pattern::new(count);
            assert_eq!(p.cols.len * p.rows.len, count);
            for (seed, first) in [(7u32, 0u32), (0xfeed_f00d, 3 * count)] {
                let pts = points(count, seed, first);
                for pair in [0, 2] {
                    let mut cells = vec![0u32; count as usize];
                    let mut rooks = [vec![0u32; count as usize], vec![0u32; count as usize]];
                    for q in &pts {
                        assert!(q.iter().all(|v| (0.0..1.0).contains(v)), "{q:?}");
                        let (u, v) = (q[pair], q[pair + 1]);
                        let (cx, cy) = (
                            (u * p.cols.len as f32) as u32,
                            (v * p.rows.len as f32) as u32,
                        );
                        cells[(cy * p.cols.len + cx) as usize] += 1;
                        rooks[0][(u * count as f32) as usize] += 1;
                        rooks[1][(v * count as f32) as usize] += 1;
                    }
                    assert!(cells.iter().all(|&c| c == 1), "cells, {count}, pair {pair}");
                    for (d, r) in rooks.iter().enumerate() {
                        assert!(r.iter().all(|&c| c == 1), "rooks {d}, {count}, pair {pair}");
                    }
                }
            }
        }
    }

    /// A count the grid does not fill (`count < cols · rows`): no cell and no column or
    /// row of width `1 / (cols · rows)` holds two points.
    #[test]
    fn partial_grids_hold_at_most_one_point_per_cell() {
        for count in [5u32, 7, 10, 50, 97] {
            let p = Pattern::new(count);
            let fine = p.cols.len * p.rows.len;
            assert!(fine > count);
            let pts = points(count, 99, 0);
            let mut cells = vec![0u32; fine as usize];
            let mut rooks = [vec![0u32; fine as usize], vec![0u32; fine as usize]];
            for q in &pts {
                let (cx, cy) = (
                    (q[0] * p.cols.len as f32) as u32,
                    (q[1] * p.rows.len as f32) as u32,
                );
                cells[(cy * p.cols.len + cx) as usize] += 1;
                rooks[0][(q[0] * fine as f32) as usize] += 1;
                rooks[1][(q[1] * fine as f32) as usize] += 1;
            }
            assert!(cells.iter().all(|&c| c <= 1), "{count}");
            assert!(rooks.iter().flatten().all(|&c| c <= 1), "{count}");
        }
    }

    /// Outside the camera's pad, coordinates 2 and 3 are stratified: one number per
    /// interval of width `1 / count`, for any count, in the first pattern and a later one.
    #[test]
    fn single_numbers_are_stratified() {
        for count in [1u32, 2, 3, 5, 7, 32, 50, 64, 99, 128] {
            for first in [0, 5 * count] {
                let pts = singles(count, 0xabc, first);
                for d in [2, 3] {
                    let mut strata = vec![0u32; count as usize];
                    for q in &pts {
                        assert!((0.0..1.0).contains(&q[d]));
                        strata[(q[d] * count as f32) as usize] += 1;
                    }
                    assert!(strata.iter().all(|&c| c == 1), "{count}, coordinate {d}");
                }
            }
        }
    }

    /// Across many pixels, every coordinate is uniform: a chi-square test over 64 bins of
    /// each coordinate and over an 8 × 8 grid of the 2D pair, for a count whose grid is
    /// partial (each pixel's points are stratified, so the pixel seeds carry the
    /// randomness); and the coordinates of different pads are uncorrelated.
    #[test]
    fn coordinates_are_uniform_across_pixels() {
        let (count, pixels) = (10u32, 20_000u32);
        let pattern = Pattern::new(count);
        let bins = 64usize;
        let mut hist = [
            vec![0u64; bins],
            vec![0u64; bins],
            vec![0u64; bins],
            vec![0u64; bins],
        ];
        let mut joint = vec![0u64; bins];
        let (mut sxy, mut sx, mut sy) = (0.0f64, 0.0f64, 0.0f64);
        for px in 0..pixels {
            let seed = hash32(px.wrapping_mul(0x2545_f491) ^ 0x1234);
            let other = hash32(seed ^ 0x9e37_79b9);
            for i in 0..count {
                let q: [f32; 4] = pad_coords::<4, false>(i, pattern, seed);
                for d in 0..4 {
                    hist[d][(q[d] * bins as f32) as usize] += 1;
                }
                joint[(q[1] * 8.0) as usize * 8 + (q[0] * 8.0) as usize] += 1;
                let [r]: [f32; 1] = pad_coords::<1, false>(i, pattern, other);
                sxy += (q[0] as f64 - 0.5) * (r as f64 - 0.5);
                sx += (q[0] as f64 - 0.5).powi(2);
                sy += (r as f64 - 0.5).powi(2);
            }
        }
        let n = (count * pixels) as f64;
        // 63 degrees of freedom: mean 63, sd √126 ≈ 11.2; 5 sd over the mean.
        let limit = 63.0 + 5.0 * 126f64.sqrt();
        for h in hist.iter().chain([&joint]) {
            let e = n / bins as f64;
            let chi2: f64 = h.iter().map(|&o| (o as f64 - e).powi(2) / e).sum();
            assert!(chi2 < limit, "chi2 {chi2} over {limit}");
        }
        // The correlation of independent uniforms has sd 1/√n.
        let corr = sxy / (sx * sy).sqrt();
        assert!(corr.abs() < 5.0 / n.sqrt(), "{corr}");
    }
}
