//! Alpha cut-outs (leaves, chains, fences): a surface with coverage `alpha` ∈ [0, 1] is
//! there for a fraction `alpha` of the rays that reach it, and a hole otherwise.
//!
//! The test runs inside traversal, for closest-hit and shadow rays alike: Embree calls
//! intersection and occlusion filters registered only on the geometries that have alpha,
//! and the Rust BVH runs the same test in its traversal closures. Opaque meshes carry no
//! [`AlphaMask`] and pay nothing.
//!
//! Why stochastic: a threshold (`alpha ≥ ½`) turns fractional coverage (soft mask edges,
//! a constant `alpha = 0.3` veil) into all or nothing, which biases the image; a random
//! test is exact in expectation. The random number is not drawn from the sampler: it is a
//! hash of the ray (origin, direction and time, bit for bit: [`ray_seed`]) and of the
//! mesh and triangle hit. A ray is a function of (seed, pixel, sample index, path depth),
//! so the decision is deterministic per (seed, pixel, sample, depth), both engines and
//! both backends make the same one, and a backend may test the same hit several times
//! (Embree does, with spatial splits) and get one answer.

use crate::texture::Param;
use glam::{Vec2, Vec3};

/// The coverage of one mesh, with what is needed to evaluate it at a hit: the triangles'
/// texture coordinates (by corner) and the alpha parameter.
#[derive(Clone, Debug)]
pub struct AlphaMask {
    /// The mesh's index: salts the hash, so meshes are cut independently.
    mesh: u32,
    /// Texture coordinates per triangle corner (None: pbrt's default per triangle).
    uvs: Option<Vec<[Vec2; 3]>>,
    alpha: Param<f32>,
}

/// The 64-bit finaliser of MurmurHash3 (a bijection with full avalanche).
#[inline]
fn mix(mut h: u64) -> u64 {
    h ^= h >> 33;
    h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
    h ^= h >> 33;
    h = h.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
    h ^ (h >> 33)
}

/// A ray's identity for alpha tests: a hash of its origin `o`, direction `d` and clamped
/// time, as traced (plain vectors, so that `geometry`, which holds the masks, need not be
/// imported here). Every backend computes it from the world-space ray.
#[inline]
pub fn ray_seed(o: Vec3, d: Vec3, time: f32) -> u32 {
    let words = [o.x, o.y, o.z, d.x, d.y, d.z, time];
    let h = words
        .iter()
        .fold(0x9e37_79b9_7f4a_7c15u64, |h, w| mix(h ^ w.to_bits() as u64));
    (h >> 32) as u32
}

impl AlphaMask {
    /// The mask of mesh `mesh` with triangles `indices` and per-vertex texture coordinates
    /// `uvs` (if any).
    pub fn new(mesh: u32, indices: &[[u32; 3]], uvs: Option<&[Vec2]>, alpha: Param<f32>) -> Self {
        let uvs = uvs.map(|uv| {
            indices
                .iter()
                .map(|t| t.map(|i| uv.get(i as usize).copied().unwrap_or(Vec2::ZERO)))
                .collect()
        });
        AlphaMask { mesh, uvs, alpha }
    }

    /// Bytes held (the per-corner texture coordinates).
    pub fn bytes(&self) -> u64 {
        self.uvs.as_ref().map_or(0, |u| u.len() as u64 * 24)
    }

    /// The coverage at barycentrics `(b1, b2)` of triangle `prim` (texture coordinates
    /// interpolated as [`crate::scene::Scene::interaction`] does).
    #[inline]
    pub fn coverage(&self, prim: u32, b1: f32, b2: f32) -> f32 {
        let uv = match self.uvs.as_ref().and_then(|u| u.get(prim as usize)) {
            Some([t0, t1, t2]) => (1.0 - b1 - b2) * *t0 + b1 * *t1 + b2 * *t2,
            None => Vec2::new(b1 + b2, b2),
        };
        self.alpha.at(uv)
    }

    /// Whether the surface is there for the ray with seed `seed` ([`ray_seed`]) at
    /// barycentrics `(b1, b2)` of triangle `prim`: always where alpha is 1, never where it
    /// is 0, else with probability alpha.
    #[inline]
    pub fn keeps(&self, prim: u32, b1: f32, b2: f32, seed: u32) -> bool {
        let a = self.coverage(prim, b1, b2);
        if a >= 1.0 {
            return true;
        }
        if !(a > 0.0) {
            return false;
        }
        let h = mix(mix(((seed as u64) << 32) | self.mesh as u64) ^ prim as u64);
        // 24 bits: exactly representable as f32 in [0, 1).
        let u = (h >> 40) as f32 * (1.0 / (1u64 << 24) as f32);
        u < a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coverage_is_kept_in_proportion_to_alpha_over_many_rays() {
        let mask = AlphaMask::new(0, &[[0, 1, 2]], None, Param::Constant(0.3));
        let n = 100_000;
        let kept = (0..n)
            .filter(|&i| {
                let o = Vec3::new(i as f32 * 1e-3, 0.0, 1.0);
                mask.keeps(0, 0.2, 0.2, ray_seed(o, -Vec3::Z, 0.5))
            })
            .count();
        // Binomial: standard deviation sqrt(n·0.3·0.7) ≈ 145; allow 5 of them.
        let expected = 0.3 * n as f64;
        let sd = (n as f64 * 0.3 * 0.7).sqrt();
        assert!(
            (kept as f64 - expected).abs() < 5.0 * sd,
            "{kept} of {n} kept, expected {expected}"
        );
        // Opaque and empty are exact.
        let solid = AlphaMask::new(0, &[[0, 1, 2]], None, Param::Constant(1.0));
        let hole = AlphaMask::new(0, &[[0, 1, 2]], None, Param::Constant(0.0));
        assert!((0..1000).all(|s| solid.keeps(0, 0.1, 0.1, s) && !hole.keeps(0, 0.1, 0.1, s)));
    }

    #[test]
    fn the_same_ray_gets_the_same_answer() {
        let mask = AlphaMask::new(3, &[[0, 1, 2]], None, Param::Constant(0.5));
        let (o, d) = (Vec3::new(0.1, 0.2, 0.3), Vec3::new(0.0, 0.0, -1.0));
        let first = mask.keeps(0, 0.3, 0.3, ray_seed(o, d, 0.25));
        assert!((0..10).all(|_| mask.keeps(0, 0.3, 0.3, ray_seed(o, d, 0.25)) == first));
    }
}
