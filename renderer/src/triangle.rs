//! Watertight ray/triangle intersection (Woop, Benthin and Wald, "Watertight Ray/Triangle
//! Intersection", JCGT 2013; pbrt-v4 §6.5.3), shared by the pure-Rust backends so that
//! rays through a shared edge or vertex hit exactly one of its triangles, as Embree's
//! watertight mode does. Both faces are hit.

use crate::spawn::gamma;
use glam::Vec3;

/// A ray–triangle hit: `t` in units of `|d|`, Embree-style barycentrics
/// (`p = (1-b1-b2)·p0 + b1·p1 + b2·p2`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangleHit {
    /// Ray parameter.
    pub t: f32,
    /// Barycentric of vertex 1.
    pub b1: f32,
    /// Barycentric of vertex 2.
    pub b2: f32,
}

/// Precomputed ray data of the watertight test: the permutation making `d.z` the largest
/// component, and the shear that maps `d` to +z. The test runs on the unit direction (so
/// that the error bound of t compares lengths with lengths at any scale) and reports `t`
/// in units of the original `|d|`.
#[derive(Clone, Copy, Debug)]
pub struct WatertightRay {
    o: Vec3,
    k: [usize; 3],
    shear: Vec3,
    len: f32,
}

impl WatertightRay {
    /// Prepares `o + t·d` (`d` non-zero).
    pub fn new(o: Vec3, d: Vec3) -> WatertightRay {
        let len = d.length();
        let d = d / len;
        let a = d.abs();
        let kz = if a.x > a.y {
            if a.x > a.z {
                0
            } else {
                2
            }
        } else if a.y > a.z {
            1
        } else {
            2
        };
        let kx = (kz + 1) % 3;
        let ky = (kx + 1) % 3;
        let dz = d[kz];
        WatertightRay {
            o,
            k: [kx, ky, kz],
            shear: Vec3::new(-d[kx] / dz, -d[ky] / dz, 1.0 / dz),
            len,
        }
    }

    /// The hit with triangle `p` for `t` in the open interval `(0, t_max)`, if any.
    #[inline]
    pub fn intersect(&self, p: &[Vec3; 3], t_max: f32) -> Option<TriangleHit> {
        self.intersect_inlined(p, t_max)
    }

    /// [`WatertightRay::intersect`], always inlined (for loops over a leaf's triangles,
    /// where the ray's data then stays in registers).
    #[inline(always)]
    pub fn intersect_inlined(&self, p: &[Vec3; 3], t_max: f32) -> Option<TriangleHit> {
        // In the unit-direction parametrisation.
        let t_max = t_max * self.len;
        let [kx, ky, kz] = self.k;
        let perm = |v: Vec3| {
            let r = v - self.o;
            Vec3::new(r[kx], r[ky], r[kz])
        };
        let (mut p0, mut p1, mut p2) = (perm(p[0]), perm(p[1]), perm(p[2]));
        let (sx, sy, sz) = (self.shear.x, self.shear.y, self.shear.z);
        p0.x += sx * p0.z;
        p0.y += sy * p0.z;
        p1.x += sx * p1.z;
        p1.y += sy * p1.z;
        p2.x += sx * p2.z;
        p2.y += sy * p2.z;
        // Edge functions (in f64 when one is exactly 0, for watertightness on edges).
        let mut e0 = p1.x * p2.y - p1.y * p2.x;
        let mut e1 = p2.x * p0.y - p2.y * p0.x;
        let mut e2 = p0.x * p1.y - p0.y * p1.x;
        if e0 == 0.0 || e1 == 0.0 || e2 == 0.0 {
            let d = |ax: f32, ay: f32, bx: f32, by: f32| {
                (ax as f64 * by as f64 - ay as f64 * bx as f64) as f32
            };
            e0 = d(p1.x, p1.y, p2.x, p2.y);
            e1 = d(p2.x, p2.y, p0.x, p0.y);
            e2 = d(p0.x, p0.y, p1.x, p1.y);
        }
        if (e0 < 0.0 || e1 < 0.0 || e2 < 0.0) && (e0 > 0.0 || e1 > 0.0 || e2 > 0.0) {
            return None;
        }
        let det = e0 + e1 + e2;
        if det == 0.0 {
            return None;
        }
        let (z0, z1, z2) = (p0.z * sz, p1.z * sz, p2.z * sz);
        let t_scaled = e0 * z0 + e1 * z1 + e2 * z2;
        // t in (0, t_max), compared before dividing (signs follow det).
        if det < 0.0 && (t_scaled >= 0.0 || t_scaled <= t_max * det) {
            return None;
        }
        if det > 0.0 && (t_scaled <= 0.0 || t_scaled >= t_max * det) {
            return None;
        }
        let inv = 1.0 / det;
        let t = t_scaled * inv;
        if !(t > 0.0 && t < t_max) {
            return None;
        }
        // t must be conservatively greater than zero: a ray starting on the triangle
        // (which spawning avoids, but an exactly representable plane has zero error to
        // offset by) must not hit it again (pbrt-v4 §6.8.7).
        let max_zt = Vec3::new(z0, z1, z2).abs().max_element();
        let max_xt = Vec3::new(p0.x, p1.x, p2.x).abs().max_element();
        let max_yt = Vec3::new(p0.y, p1.y, p2.y).abs().max_element();
        let delta_z = gamma(3) * max_zt;
        let delta_x = gamma(5) * (max_xt + max_zt);
        let delta_y = gamma(5) * (max_yt + max_zt);
        let delta_e = 2.0 * (gamma(2) * max_xt * max_yt + delta_y * max_xt + delta_x * max_yt);
        let max_e = Vec3::new(e0, e1, e2).abs().max_element();
        let delta_t =
            3.0 * (gamma(3) * max_e * max_zt + delta_e * max_zt + delta_z * max_e) * inv.abs();
        if t <= delta_t {
            return None;
        }
        Some(TriangleHit {
            t: t / self.len,
            b1: e1 * inv,
            b2: e2 * inv,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hits_inside_misses_outside_and_respects_t_range() {
        let tri = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let r = WatertightRay::new(Vec3::new(0.25, 0.5, 2.0), -Vec3::Z);
        let h = r.intersect(&tri, f32::INFINITY).unwrap();
        assert!(
            (h.t - 2.0).abs() < 1e-6 && (h.b1 - 0.25).abs() < 1e-6 && (h.b2 - 0.5).abs() < 1e-6
        );
        assert!(r.intersect(&tri, 1.5).is_none());
        assert!(WatertightRay::new(Vec3::new(0.8, 0.8, 2.0), -Vec3::Z)
            .intersect(&tri, f32::INFINITY)
            .is_none());
        // Behind the origin: no hit.
        assert!(WatertightRay::new(Vec3::new(0.25, 0.5, 2.0), Vec3::Z)
            .intersect(&tri, f32::INFINITY)
            .is_none());
    }

    #[test]
    fn shared_edges_are_watertight() {
        // Two triangles sharing the diagonal of a square; rays through the diagonal hit
        // at least one of them.
        let a = [Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0)];
        let b = [Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0), Vec3::Y];
        for i in 1..1000 {
            let s = i as f32 / 1000.0;
            let r = WatertightRay::new(
                Vec3::new(s, s * 0.999_999_9, 1.0),
                Vec3::new(1e-7, 0.0, -1.0),
            );
            assert!(
                r.intersect(&a, f32::INFINITY).is_some()
                    || r.intersect(&b, f32::INFINITY).is_some(),
                "{s}"
            );
        }
    }
}
