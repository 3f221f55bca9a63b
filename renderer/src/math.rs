//! Small maths shared by the renderer: colours, orthonormal frames, and sampling warps.
//!
//! Warps map uniform numbers `u ∈ [0,1)²` to a domain and state the density of the result
//! with respect to the domain's natural measure (area on the disk, solid angle on the
//! sphere), so that each has a matching `*_pdf`.

use glam::{Vec2, Vec3};
use std::f32::consts::{FRAC_1_PI, FRAC_PI_2, FRAC_PI_4, PI};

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
pub fn sample_disk_concentric(u: Vec2) -> Vec2 {
    let o = 2.0 * u - Vec2::ONE;
    if o == Vec2::ZERO {
        return Vec2::ZERO;
    }
    let (r, theta) = if o.x.abs() > o.y.abs() {
        (o.x, FRAC_PI_4 * (o.y / o.x))
    } else {
        (o.y, FRAC_PI_2 - FRAC_PI_4 * (o.x / o.y))
    };
    r * Vec2::new(theta.cos(), theta.sin())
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
        let n = self.pmf.len();
        if n == 0 {
            return None;
        }
        let x = u * n as f32;
        let i = (x as usize).min(n - 1);
        let up = (x - i as f32).min(1.0);
        Some(if up < self.prob[i] {
            i
        } else {
            self.alias[i] as usize
        })
    }

    /// Probability of index `i`.
    pub fn pmf(&self, i: usize) -> f32 {
        self.pmf.get(i).copied().unwrap_or(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn triangle_samples_are_inside() {
        for i in 0..1000 {
            let u = Vec2::new((i as f32 * 0.618).fract(), (i as f32 * 0.377).fract());
            let b = sample_uniform_triangle(u);
            assert!(b.min_element() >= 0.0 && (b.element_sum() - 1.0).abs() < 1e-6);
        }
    }
}
