//! Small maths shared by the renderer: colours, orthonormal frames, and sampling warps.
//!
//! Warps map uniform numbers `u ∈ [0,1)²` to a domain and state the density of the result
//! with respect to the domain's natural measure (area on the disk, solid angle on the
//! sphere), so that each has a matching `*_pdf`.

use glam::{Vec2, Vec3};
use std::f32::consts::{FRAC_1_PI, FRAC_PI_4, PI};

/// The largest `f32` below 1: clamps sample positions into `[0, 1)`.
pub const BELOW_ONE: f32 = f32::from_bits(0x3f7f_ffff);

/// Linear RGB radiance, reflectance or throughput.
pub type Rgb = Vec3;

/// Luminance of linear sRGB / Rec.709 primaries.
pub fn luminance(c: Rgb) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// An orthonormal frame; local `z` is the frame's normal.
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    /// Local x axis in world space.
    pub s: Vec3,
    /// Local y axis in world space.
    pub t: Vec3,
    /// Local z axis (the normal) in world space.
    pub n: Vec3,
}

impl Frame {
    /// A frame around the unit vector `n` (Duff et al. 2017, branchless and continuous
    /// except at `n.z = -0`).
    pub fn from_normal(n: Vec3) -> Frame {
        let sign = 1.0f32.copysign(n.z);
        let a = -1.0 / (sign + n.z);
        let b = n.x * n.y * a;
        let s = Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
        let t = Vec3::new(b, sign + n.y * n.y * a, -n.y);
        Frame { s, t, n }
    }

    /// World → local.
    pub fn to_local(&self, v: Vec3) -> Vec3 {
        Vec3::new(v.dot(self.s), v.dot(self.t), v.dot(self.n))
    }

    /// Local → world.
    pub fn from_local(&self, v: Vec3) -> Vec3 {
        self.s * v.x + self.t * v.y + self.n * v.z
    }
}

/// Uniform point on the unit disk (concentric mapping, Shirley–Chiu); density `1/π` per area.
///
/// The angle is kept in `[-π/4, π/4]` (the second wedge's `π/2 − φ` is written as swapped
/// sine and cosine of `φ`), where [`sin_cos_quarter`] needs no range reduction: plain
/// float arithmetic, so the SIMD lane kernels compute the same bits as this scalar code
/// (a libm call would neither vectorise nor match a vector polynomial).
#[inline(always)]
pub fn sample_disk_concentric(u: Vec2) -> Vec2 {
    let o = 2.0 * u - Vec2::ONE;
    if o == Vec2::ZERO {
        return Vec2::ZERO;
    }
    let wide_x = o.x.abs() > o.y.abs();
    let (r, ratio) = if wide_x {
        (o.x, o.y / o.x)
    } else {
        (o.y, o.x / o.y)
    };
    let (sin, cos) = sin_cos_quarter(FRAC_PI_4 * ratio);
    let (c, s) = if wide_x { (cos, sin) } else { (sin, cos) };
    r * Vec2::new(c, s)
}

/// `(sin x, cos x)` for `|x| ≤ π/4`, by Cephes' single-precision minimax polynomials
/// (`sinf.c`, `cosf.c`: within 2 ulp there). No branches, no calls, no fused operations,
/// so every instruction set gives the same bits.
#[inline(always)]
pub fn sin_cos_quarter(x: f32) -> (f32, f32) {
    let z = x * x;
    let sin = ((-1.951_529_6e-4 * z + 8.332_161e-3) * z - 1.666_665_5e-1) * z * x + x;
    let cos = ((2.443_315_7e-5 * z - 1.388_731_6e-3) * z + 4.166_664_6e-2) * z * z - 0.5 * z + 1.0;
    (sin, cos)
}

/// Cosine-weighted direction on the +z hemisphere (Malley); see [`cosine_hemisphere_pdf`].
pub fn sample_cosine_hemisphere(u: Vec2) -> Vec3 {
    let d = sample_disk_concentric(u);
    let z = (1.0 - d.length_squared()).max(0.0).sqrt();
    Vec3::new(d.x, d.y, z)
}

/// Solid-angle density of [`sample_cosine_hemisphere`]: `cos θ / π` above the horizon.
pub fn cosine_hemisphere_pdf(cos_theta: f32) -> f32 {
    cos_theta.max(0.0) * FRAC_1_PI
}

/// Uniform direction on the unit sphere; density `1/(4π)` per solid angle.
pub fn sample_uniform_sphere(u: Vec2) -> Vec3 {
    let z = 1.0 - 2.0 * u.x;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = 2.0 * PI * u.y;
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// Uniform barycentrics `(b0, b1, b2)` on a triangle (Heitz 2019, low distortion); density
/// `1/area` per area on the triangle.
pub fn sample_uniform_triangle(u: Vec2) -> Vec3 {
    let (b0, b1) = if u.x < u.y {
        let b0 = u.x / 2.0;
        (b0, u.y - b0)
    } else {
        let b1 = u.y / 2.0;
        (u.x - b1, b1)
    };
    Vec3::new(b0, b1, 1.0 - b0 - b1)
}

/// The power heuristic (β = 2) weight of a strategy with `nf` samples of pdf `f_pdf`
/// against one with `ng` samples of pdf `g_pdf` (Veach 1997).
pub fn power_heuristic(nf: f32, f_pdf: f32, ng: f32, g_pdf: f32) -> f32 {
    let f = nf * f_pdf;
    let g = ng * g_pdf;
    if f.is_infinite() {
        return 1.0;
    }
    if f == 0.0 && g == 0.0 {
        return 0.0;
    }
    (f * f) / (f * f + g * g)
}

/// Reflects `wo` about the normal `n` (both pointing away from the surface).
pub fn reflect(wo: Vec3, n: Vec3) -> Vec3 {
    -wo + 2.0 * wo.dot(n) * n
}

/// Largest `f32` strictly below 1.0 (`0x1.fffffep-1` = `1 - 2^-24`).
pub const ONE_MINUS_EPSILON: f32 = 1.0 - f32::EPSILON / 2.0;

/// `(u - lo) / p` clamped to [0, 1): the number `u` chose an interval `[lo, lo + p)` with,
/// made uniform again within it (for choices that go on to sample with the same number).
#[inline(always)]
pub fn remap_into(u: f32, lo: f32, p: f32) -> f32 {
    ((u - lo) / p).clamp(0.0, ONE_MINUS_EPSILON)
}

/// Walker's alias table over non-negative weights: O(1) sampling of a discrete
/// distribution (used for power-proportional light selection).
#[derive(Clone, Debug, Default)]
pub struct AliasTable {
    prob: Vec<f32>,
    alias: Vec<u32>,
    pmf: Vec<f32>,
}

impl AliasTable {
    /// Builds the table; all-zero (or empty) weights give an empty table.
    pub fn new(weights: &[f32]) -> AliasTable {
        let sum: f64 = weights.iter().map(|&w| w.max(0.0) as f64).sum();
        if weights.is_empty() || sum <= 0.0 || !sum.is_finite() {
            return AliasTable::default();
        }
        let n = weights.len();
        let pmf: Vec<f32> = weights
            .iter()
            .map(|&w| (w.max(0.0) as f64 / sum) as f32)
            .collect();
        let mut scaled: Vec<f64> = weights
            .iter()
            .map(|&w| w.max(0.0) as f64 / sum * n as f64)
            .collect();
        let mut prob = vec![1.0f32; n];
        let mut alias: Vec<u32> = (0..n as u32).collect();
        let (mut small, mut large): (Vec<usize>, Vec<usize>) =
            (0..n).partition(|&i| scaled[i] < 1.0);
        while let (Some(s), Some(&l)) = (small.pop(), large.last()) {
            prob[s] = scaled[s] as f32;
            alias[s] = l as u32;
            scaled[l] -= 1.0 - scaled[s];
            if scaled[l] < 1.0 {
                large.pop();
                small.push(l);
            }
        }
        // Leftovers (rounding) keep probability 1 and alias themselves.
        AliasTable { prob, alias, pmf }
    }

    /// Whether the table has no entries with positive weight.
    pub fn is_empty(&self) -> bool {
        self.pmf.is_empty()
    }

    /// An index drawn with probability [`AliasTable::pmf`], from one uniform number.
    pub fn sample(&self, u: f32) -> Option<usize> {
        self.sample_remapped(u).map(|(i, _)| i)
    }

    /// [`AliasTable::sample`], and `u` made uniform in [0, 1) again given the index: the
    /// part of its slot that chose the index, stretched to [0, 1) (pbrt-v4's
    /// `AliasTable::Sample`), so one number can choose and then sample within the choice.
    /// Equal weights make it `u · n − i`, which keeps `u`'s stratification; it loses
    /// about log2(n) bits of `u`.
    #[inline(always)]
    pub fn sample_remapped(&self, u: f32) -> Option<(usize, f32)> {
        if self.pmf.is_empty() {
            return None;
        }
        let (i, _, remapped) = self.sample_with_pmf(u);
        Some((i as usize, remapped))
    }

    /// [`AliasTable::sample_remapped`] of a table that is not empty, with the chosen
    /// index's probability: `(index, pmf, remapped u)` ([`alias_draw`]).
    #[inline(always)]
    pub fn sample_with_pmf(&self, u: f32) -> (u32, f32, f32) {
        // A load out of range (none is, in a table that is not empty) answers a default.
        alias_draw(
            self.prob.len() as u32,
            u,
            |i| self.prob.get(i as usize).copied().unwrap_or(1.0),
            |i| self.alias.get(i as usize).copied().unwrap_or(i),
            |i| self.pmf.get(i as usize).copied().unwrap_or(0.0),
        )
    }

    /// The table's slots: `(prob, alias, pmf)` of each index, for a copy in another
    /// layout ([`alias_draw`] samples it).
    pub fn slots(&self) -> impl Iterator<Item = (f32, u32, f32)> + '_ {
        self.prob
            .iter()
            .zip(&self.alias)
            .zip(&self.pmf)
            .map(|((&p, &a), &m)| (p, a, m))
    }

    /// Probability of index `i`.
    pub fn pmf(&self, i: usize) -> f32 {
        self.pmf.get(i).copied().unwrap_or(0.0)
    }
}

/// One draw from an alias table of `n` ≥ 1 slots whose entries `prob`, `alias` and `pmf`
/// return by index ([`AliasTable`]'s, or a copy of them): `(index, pmf, u remapped)`, as
/// [`AliasTable::sample_remapped`] describes. Written branch free (both cases computed,
/// one taken) for the lane kernel's loop over a chunk's lanes, which loads the entries
/// without bounds checks; the same bits as one call. (LLVM still compiles that loop to
/// scalar code with a branch, on this build: the light choice's gain is elsewhere, see
/// `integrator::lanes::FixedLights`.)
#[inline(always)]
pub fn alias_draw(
    n: u32,
    u: f32,
    prob: impl Fn(u32) -> f32,
    alias: impl Fn(u32) -> u32,
    pmf: impl Fn(u32) -> f32,
) -> (u32, f32, f32) {
    let x = u * n as f32;
    let i = (x as u32).min(n.wrapping_sub(1));
    let up = (x - i as f32).min(1.0);
    let q = prob(i);
    // The slot's own index, or its alias.
    let own = up < q;
    let chosen = if own { i } else { alias(i) };
    let remapped = if own { up / q } else { (up - q) / (1.0 - q) };
    // Rounding can reach 1 (and 0/0 a NaN where `up` = `q` = 1, which `min` drops).
    (chosen, pmf(chosen), remapped.min(ONE_MINUS_EPSILON))
}

/// A piecewise-constant density on [0, 1) over `n` equal cells, sampled by inverting its
/// CDF (binary search). Inversion is monotone, so stratified or low-discrepancy inputs stay
/// well spread, and the offset inside the chosen cell keeps the input's full precision.
#[derive(Clone, Debug, Default)]
pub struct PiecewiseConstant1D {
    /// Cell values (≥ 0).
    func: Vec<f32>,
    /// `cdf[i]`: probability of the cells before `i`; `cdf[n] = 1`.
    cdf: Vec<f32>,
    /// ∫₀¹ of the step function: the mean of `func`.
    integral: f64,
}

impl PiecewiseConstant1D {
    /// The density proportional to `func` (negative values count as 0). An all-zero
    /// `func` gives the uniform density, with [`PiecewiseConstant1D::integral`] 0.
    pub fn new(func: &[f32]) -> PiecewiseConstant1D {
        let n = func.len().max(1);
        let func: Vec<f32> = func.iter().map(|&f| f.max(0.0)).collect();
        let mut acc = Vec::with_capacity(n + 1);
        let mut sum = 0.0f64;
        acc.push(0.0);
        for &f in &func {
            sum += f as f64;
            acc.push(sum);
        }
        let cdf = if sum > 0.0 && sum.is_finite() {
            acc.iter().map(|&c| (c / sum) as f32).collect()
        } else {
            (0..=n).map(|i| i as f32 / n as f32).collect()
        };
        PiecewiseConstant1D {
            func,
            cdf,
            integral: sum / n as f64,
        }
    }

    /// The mean of the cell values (the integral over [0, 1)).
    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.cdf.len() - 1
    }

    /// Whether there are no cells.
    pub fn is_empty(&self) -> bool {
        self.func.is_empty()
    }

    /// The value of cell `i`.
    pub fn value(&self, i: usize) -> f32 {
        self.func[i]
    }

    /// A point `x ∈ [0, 1)` and its cell, by inversion of the CDF at `u ∈ [0, 1)`; the
    /// density of `x` is the cell's value over [`PiecewiseConstant1D::integral`] (1 if
    /// that is 0).
    pub fn sample(&self, u: f32) -> (f32, usize) {
        let n = self.len();
        // The last cell whose start is ≤ u (cells of zero probability are skipped).
        let i = (self.cdf.partition_point(|&c| c <= u).max(1) - 1).min(n - 1);
        let width = self.cdf[i + 1] - self.cdf[i];
        let du = if width > 0.0 {
            ((u - self.cdf[i]) / width).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let x = ((i as f32 + du) / n as f32).min(BELOW_ONE);
        (x, i)
    }
}

/// A piecewise-constant density on [0, 1)² over a `width × height` grid (row-major,
/// row `y` covering `v ∈ [y/height, (y+1)/height)`): `v` from the marginal density of the
/// rows, then `u` from the chosen row's conditional density (pbrt's `Distribution2D`).
#[derive(Clone, Debug, Default)]
pub struct PiecewiseConstant2D {
    /// One conditional density over `u` per row.
    rows: Vec<PiecewiseConstant1D>,
    /// The marginal density over rows (cell value: a row's integral).
    marginal: PiecewiseConstant1D,
}

impl PiecewiseConstant2D {
    /// The density proportional to the `width × height` values `func` (row-major).
    pub fn new(func: &[f32], width: usize, height: usize) -> PiecewiseConstant2D {
        assert_eq!(func.len(), width * height, "grid size");
        let rows: Vec<PiecewiseConstant1D> = func
            .chunks_exact(width)
            .map(PiecewiseConstant1D::new)
            .collect();
        let marginal: Vec<f32> = rows.iter().map(|r| r.integral() as f32).collect();
        PiecewiseConstant2D {
            rows,
            marginal: PiecewiseConstant1D::new(&marginal),
        }
    }

    /// The integral over [0, 1)² of the step function (the mean of `func`).
    pub fn integral(&self) -> f64 {
        self.marginal.integral()
    }

    /// A point of [0, 1)² from `u` (`u.y` picks the row, `u.x` the column) and its density
    /// with respect to area on [0, 1)².
    pub fn sample(&self, u: Vec2) -> (Vec2, f32) {
        let (y, row) = self.marginal.sample(u.y);
        let (x, col) = self.rows[row].sample(u.x);
        (Vec2::new(x, y), self.pdf_cell(col, row))
    }

    /// Density at the points of cell `(x, y)` (column, row).
    pub fn pdf_cell(&self, x: usize, y: usize) -> f32 {
        let integral = self.integral();
        if integral > 0.0 {
            (self.rows[y].value(x) as f64 / integral) as f32
        } else {
            1.0
        }
    }

    /// Density at the point `p ∈ [0, 1)²`.
    pub fn pdf(&self, p: Vec2) -> f32 {
        let (w, h) = (self.rows[0].len(), self.rows.len());
        let x = ((p.x * w as f32) as usize).min(w - 1);
        let y = ((p.y * h as f32) as usize).min(h - 1);
        self.pdf_cell(x, y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Ulps between two finite floats of the same sign region (as ordered integers).
    fn ulps(a: f32, b: f32) -> u32 {
        let key = |v: f32| {
            let i = v.to_bits() as i32;
            if i < 0 {
                i32::MIN - i
            } else {
                i
            }
        };
        key(a).abs_diff(key(b))
    }

    #[test]
    fn sin_cos_quarter_is_within_two_ulp_on_its_range() {
        let n = 200_000;
        let (mut worst_sin, mut worst_cos) = (0, 0);
        for i in 0..=n {
            let x = FRAC_PI_4 * (2.0 * i as f32 / n as f32 - 1.0);
            let (s, c) = sin_cos_quarter(x);
            let (s64, c64) = (x as f64).sin_cos();
            worst_sin = worst_sin.max(ulps(s, s64 as f32));
            worst_cos = worst_cos.max(ulps(c, c64 as f32));
        }
        assert!(
            worst_sin <= 2 && worst_cos <= 2,
            "sin {worst_sin} ulp, cos {worst_cos} ulp"
        );
    }

    #[test]
    fn frame_is_orthonormal() {
        for n in [
            Vec3::Z,
            -Vec3::Z,
            Vec3::X,
            Vec3::new(0.3, -0.4, 0.5).normalize(),
        ] {
            let f = Frame::from_normal(n);
            assert!((f.s.length() - 1.0).abs() < 1e-5 && (f.t.length() - 1.0).abs() < 1e-5);
            assert!(f.s.dot(f.t).abs() < 1e-5 && f.s.dot(n).abs() < 1e-5);
            let v = Vec3::new(0.2, 0.7, -0.1);
            assert!((f.from_local(f.to_local(v)) - v).length() < 1e-5);
        }
    }

    #[test]
    fn alias_table_matches_weights() {
        let w = [1.0, 0.0, 3.0, 6.0];
        let t = AliasTable::new(&w);
        let n = 200_000;
        let mut counts = [0usize; 4];
        for i in 0..n {
            counts[t.sample((i as f32 + 0.5) / n as f32).unwrap()] += 1;
        }
        for (i, &c) in counts.iter().enumerate() {
            let p = w[i] / 10.0;
            // Stratified inputs: the error is at most one cell per table slot.
            assert!((c as f32 / n as f32 - p).abs() < 1e-3, "{i}: {c}");
            assert!((t.pmf(i) - p).abs() < 1e-6);
        }
        assert!(AliasTable::new(&[0.0, 0.0]).sample(0.5).is_none());
    }

    /// Given the index it chose, the remapped number is uniform on [0, 1): a chi-square
    /// test of its 16-bin histogram per index (random inputs); and with equal weights it
    /// is exactly `u·n − i`, so stratified inputs stay stratified within each choice.
    #[test]
    fn alias_table_remaps_the_number_to_uniform_given_the_choice() {
        use crate::testing::chi2::chi2_test_counts;
        const BINS: usize = 16;
        let w = [1.0, 0.0, 3.0, 6.0, 0.5];
        let t = AliasTable::new(&w);
        let mut counts = vec![[0u64; BINS]; w.len()];
        let mut random = crate::testing::Uniform(0x2545_f491_4f6c_dd1d);
        for _ in 0..500_000 {
            let u = random.next();
            let (i, r) = t.sample_remapped(u).unwrap();
            assert!((0.0..1.0).contains(&r), "remapped {r} from {u}");
            assert_eq!(Some(i), t.sample(u));
            counts[i][(r * BINS as f32) as usize] += 1;
        }
        assert_eq!(counts[1], [0; BINS], "a weight of zero is never chosen");
        let chosen: Vec<_> = counts
            .iter()
            .filter(|c| c.iter().sum::<u64>() > 0)
            .collect();
        for c in &chosen {
            let total = c.iter().sum::<u64>() as f64;
            let (p, passed) =
                chi2_test_counts(&[total / BINS as f64; BINS], &c[..], 0.01, chosen.len());
            assert!(
                passed,
                "remapped numbers not uniform: p = {p}, counts {c:?}"
            );
        }
        let equal = AliasTable::new(&[2.0; 4]);
        for j in 0..1000 {
            let u = j as f32 / 1000.0;
            let (i, r) = equal.sample_remapped(u).unwrap();
            assert_eq!((i, r), (((u * 4.0) as usize), u * 4.0 - i as f32));
        }
    }

    #[test]
    fn piecewise_constant_2d_follows_its_cells() {
        // 3 × 2 cells, one of them empty; stratified inputs on a 300 × 200 grid.
        let f = [1.0, 0.0, 3.0, 2.0, 2.0, 4.0];
        let d = PiecewiseConstant2D::new(&f, 3, 2);
        assert!((d.integral() - 2.0).abs() < 1e-6);
        let mut counts = [0usize; 6];
        let n = 300 * 200;
        for i in 0..n {
            let u = Vec2::new(
                ((i % 300) as f32 + 0.5) / 300.0,
                ((i / 300) as f32 + 0.5) / 200.0,
            );
            let (p, pdf) = d.sample(u);
            assert!(p.x < 1.0 && p.y < 1.0 && p.min_element() >= 0.0);
            assert_eq!(pdf, d.pdf(p));
            counts[(p.y * 2.0) as usize * 3 + (p.x * 3.0) as usize] += 1;
        }
        for (i, &c) in counts.iter().enumerate() {
            let expected = f[i] / 12.0;
            // Stratified inputs: a cell's share is off by at most one stratum row
            // (1/200) and one stratum column (1/300) of its boundary crossings.
            assert!(
                (c as f32 / n as f32 - expected).abs() < 1.0 / 200.0 + 1.0 / 300.0,
                "{i}: {c}"
            );
            // Cell area 1/6: the density times the area is the probability.
            assert!((d.pdf_cell(i % 3, i / 3) / 6.0 - expected).abs() < 1e-6);
        }
    }

    #[test]
    fn triangle_samples_are_inside() {
        for i in 0..1000 {
            let u = Vec2::new((i as f32 * 0.618).fract(), (i as f32 * 0.377).fract());
            let b = sample_uniform_triangle(u);
            assert!(b.min_element() >= 0.0 && (b.element_sum() - 1.0).abs() < 1e-6);
        }
    }
}
