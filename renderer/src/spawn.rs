//! The one place that decides how secondary rays leave a surface: every bounce, refraction
//! and shadow ray is made here, and no other module offsets rays or uses an epsilon.
//!
//! The method is pbrt-v4's (§6.8.6): the hit point is reconstructed from barycentrics with a
//! conservative floating-point error bound `p_error` (per component); the origin is pushed
//! along the geometric normal by `dot(|n|, p_error)` to the side the new direction leaves
//! from, then rounded one ulp further away. The offset therefore scales with the actual
//! error of the coordinates, at any scale and distance from the origin. Shadow rays are
//! spawned between two offset points and stop a relative `SHADOW_EPSILON` short of the
//! target.

use crate::geometry::Ray;
use glam::Vec3;

/// Relative margin by which shadow rays stop short of their target: `t_max = 1 - ε` for a
/// direction spanning the whole segment.
pub const SHADOW_EPSILON: f32 = 1e-4;

/// γ(n) = nε/(1 - nε), the bound on relative rounding error after `n` operations
/// (Higham), with ε = 2⁻²⁴.
pub const fn gamma(n: u32) -> f32 {
    let e = f32::EPSILON * 0.5;
    (n as f32 * e) / (1.0 - n as f32 * e)
}

/// The next representable float above `v` (`+inf` stays).
pub fn next_float_up(v: f32) -> f32 {
    if v.is_infinite() && v > 0.0 {
        return v;
    }
    let v = if v == -0.0 { 0.0 } else { v };
    let bits = v.to_bits();
    f32::from_bits(if v >= 0.0 { bits + 1 } else { bits - 1 })
}

/// The next representable float below `v` (`-inf` stays).
pub fn next_float_down(v: f32) -> f32 {
    if v.is_infinite() && v < 0.0 {
        return v;
    }
    let v = if v == 0.0 { -0.0 } else { v };
    let bits = v.to_bits();
    f32::from_bits(if v > 0.0 { bits - 1 } else { bits + 1 })
}

/// A surface point with its error bound, as produced by the scene's hit reconstruction.
#[derive(Clone, Copy, Debug)]
pub struct SurfacePoint {
    /// The point.
    pub p: Vec3,
    /// Conservative absolute error bound of each coordinate of `p`.
    pub p_error: Vec3,
    /// Unit geometric normal (either orientation).
    pub n: Vec3,
}

impl SurfacePoint {
    /// `p` moved off the surface to the side of `w`, beyond its error bound.
    #[inline(always)]
    pub fn offset_origin(&self, w: Vec3) -> Vec3 {
        let d = self.n.abs().dot(self.p_error);
        let mut offset = d * self.n;
        if w.dot(self.n) < 0.0 {
            offset = -offset;
        }
        let mut po = self.p + offset;
        for i in 0..3 {
            if offset[i] > 0.0 {
                po[i] = next_float_up(po[i]);
            } else if offset[i] < 0.0 {
                po[i] = next_float_down(po[i]);
            }
        }
        po
    }

    /// A ray leaving the surface in direction `d` at `time`.
    #[inline(always)]
    pub fn spawn_ray(&self, d: Vec3, time: f32) -> Ray {
        Ray::new(self.offset_origin(d), d, time)
    }

    /// A shadow ray from this point towards `target` (itself offset towards this point),
    /// with the `t_max` at which it must stop: the direction spans the segment, so
    /// `t_max = 1 - SHADOW_EPSILON`.
    #[inline(always)]
    pub fn spawn_ray_to(&self, target: &SurfacePoint, time: f32) -> (Ray, f32) {
        self.spawn_shadow_ray(target, Vec3::ZERO, false, time)
    }

    /// [`SurfacePoint::spawn_ray_to`] `target` (`infinite` false) or
    /// [`SurfacePoint::spawn_ray_to_infinity`] in direction `d` (`infinite` true), the same
    /// rays, in one computation without branches for the lane kernels (which choose per
    /// lane by a select).
    #[inline(always)]
    pub fn spawn_shadow_ray(
        &self,
        target: &SurfacePoint,
        d: Vec3,
        infinite: bool,
        time: f32,
    ) -> (Ray, f32) {
        let to = target.offset_origin(self.p - target.p);
        let from = self.offset_origin(if infinite { d } else { to - self.p });
        let (dir, t_max) = if infinite {
            (d, f32::INFINITY)
        } else {
            (to - from, 1.0 - SHADOW_EPSILON)
        };
        (Ray::new(from, dir, time), t_max)
    }

    /// A shadow ray from this point in direction `d` towards infinity (environment light).
    #[inline(always)]
    pub fn spawn_ray_to_infinity(&self, d: Vec3, time: f32) -> (Ray, f32) {
        (self.spawn_ray(d, time), f32::INFINITY)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn next_float_steps_one_ulp() {
        for v in [0.0f32, -0.0, 1.0, -1.0, 1e30, -1e-30, f32::MIN_POSITIVE] {
            assert!(next_float_up(v) > v && next_float_down(v) < v);
            assert_eq!(
                next_float_down(next_float_up(v)),
                if v == 0.0 { -0.0 } else { v }
            );
        }
    }

    #[test]
    fn offset_moves_to_the_requested_side() {
        let sp = SurfacePoint {
            p: Vec3::new(1e5, 3.0, -2.0),
            p_error: Vec3::splat(0.01),
            n: Vec3::Y,
        };
        assert!(sp.offset_origin(Vec3::Y).y > 3.0 + 0.01);
        assert!(sp.offset_origin(-Vec3::Y).y < 3.0 - 0.01);
    }
}
