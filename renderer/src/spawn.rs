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

/// The next representable float above `v` (`+inf` stays): the definition
/// [`step_towards`], which offsets rays, is tested against.
pub fn next_float_up(v: f32) -> f32 {
    if v.is_infinite() && v > 0.0 {
        return v;
    }
    let v = if v == -0.0 { 0.0 } else { v };
    let bits = v.to_bits();
    f32::from_bits(if v >= 0.0 { bits + 1 } else { bits - 1 })
}

/// The next representable float below `v` (`-inf` stays), likewise.
pub fn next_float_down(v: f32) -> f32 {
    if v.is_infinite() && v < 0.0 {
        return v;
    }
    let v = if v == 0.0 { -0.0 } else { v };
    let bits = v.to_bits();
    f32::from_bits(if v > 0.0 { bits - 1 } else { bits + 1 })
}

/// `v` moved one representable float the way `s` points: [`next_float_up`] where
/// `s > 0`, [`next_float_down`] where `s < 0`, `v` itself where `s` is ±0 or NaN (the same
/// bits; for a NaN `v` the result is some NaN or, from a few payloads, a number).
/// Integer arithmetic and selects without branches, so that the lane kernels' loops keep
/// it in SIMD (per coordinate of every ray they offset).
#[inline(always)]
fn step_towards(v: f32, s: f32) -> f32 {
    const SIGN: u32 = 0x8000_0000;
    // The step's sign bit; a zero takes it (a step up from -0 is one from +0).
    let step_sign = if s < 0.0 { SIGN } else { 0 };
    let bits = if v == 0.0 { step_sign } else { v.to_bits() };
    // Sign and magnitude: a step away from zero adds one to the bits, one towards it
    // subtracts one; an infinity stays where the step points away from zero.
    let away = bits & SIGN == step_sign;
    let infinite = bits & !SIGN == f32::INFINITY.to_bits();
    let moved = if away {
        if infinite {
            bits
        } else {
            bits.wrapping_add(1)
        }
    } else {
        bits.wrapping_sub(1)
    };
    if s == 0.0 || s.is_nan() {
        v
    } else {
        f32::from_bits(moved)
    }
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
        let po = self.p + offset;
        Vec3::new(
            step_towards(po.x, offset.x),
            step_towards(po.y, offset.y),
            step_towards(po.z, offset.z),
        )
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
    fn a_step_towards_a_sign_is_the_next_float_that_way() {
        let values = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            f32::from_bits(1),
            -f32::from_bits(1),
            f32::MAX,
            f32::MIN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            3.0e-39,
            -123.456,
            7.5e12,
        ];
        // And floats of every exponent: bit patterns spread by a multiplicative hash.
        let spread = (0..100_000u32)
            .map(|i| f32::from_bits(i.wrapping_mul(0x9e37_79b9)))
            .filter(|v| !v.is_nan());
        for v in values.into_iter().chain(spread) {
            for (up, down) in [(1e-6, -3.0), (f32::INFINITY, f32::NEG_INFINITY)] {
                let (up, down) = (step_towards(v, up), step_towards(v, down));
                assert_eq!(up.to_bits(), next_float_up(v).to_bits(), "up from {v:e}");
                assert_eq!(
                    down.to_bits(),
                    next_float_down(v).to_bits(),
                    "down from {v:e}"
                );
            }
            for s in [0.0, -0.0, f32::NAN] {
                let kept = step_towards(v, s);
                assert_eq!(kept.to_bits(), v.to_bits(), "a step from {v:e} by {s}");
            }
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
