//! Ordering rays for coherent packet traversal: a sort key per ray (direction octant, then
//! the Morton code of the origin within the rays' bounds, then that of the direction), used
//! by the wavefront engine before it hands rays to packet queries and by `ember bench
//! --ceiling` to bound what ordering can gain.
//!
//! Rays whose keys are close start near each other and point the same way, so a packet of
//! them visits few BVH nodes beyond what each ray needs on its own.

use crate::geometry::Ray;
use glam::Vec3;

/// Sort keys of rays relative to the bounds of their origins.
pub struct CoherenceKey {
    lo: Vec3,
    scale: Vec3,
}

impl CoherenceKey {
    /// Keys relative to the bounds of the origins of `rays`.
    pub fn over<'a>(rays: impl Iterator<Item = &'a Ray>) -> CoherenceKey {
        let (lo, hi) = rays.fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), r| (lo.min(r.o), hi.max(r.o)),
        );
        CoherenceKey {
            lo,
            scale: 1023.0 / (hi - lo).max(Vec3::splat(1e-30)),
        }
    }

    /// The key of `r`: octant (3 bits), origin Morton code (10 bits per axis), unit
    /// direction Morton code (7 bits per axis: orders rays from one origin, such as a
    /// pinhole camera's, into bundles).
    pub fn of(&self, r: &Ray) -> u64 {
        let octant =
            u64::from(r.d.x < 0.0) | u64::from(r.d.y < 0.0) << 1 | u64::from(r.d.z < 0.0) << 2;
        // Non-finite origins (never traced) clamp to a corner; NaN casts to 0.
        let q = ((r.o - self.lo) * self.scale).clamp(Vec3::ZERO, Vec3::splat(1023.0));
        let d = ((r.d.normalize_or_zero() + 1.0) * 63.5).clamp(Vec3::ZERO, Vec3::splat(127.0));
        octant << 51
            | morton3(q.x as u64, q.y as u64, q.z as u64) << 21
            | morton3(d.x as u64, d.y as u64, d.z as u64)
    }
}

/// Fills `order` with the indices of `rays` in coherence order (ties keep their order).
pub fn coherence_order(rays: &[(Ray, f32)], keyed: &mut Vec<(u64, u32)>, order: &mut Vec<u32>) {
    let key = CoherenceKey::over(rays.iter().map(|(r, _)| r));
    keyed.clear();
    keyed.extend(
        rays.iter()
            .enumerate()
            .map(|(i, (r, _))| (key.of(r), i as u32)),
    );
    // The index in the tuple makes every key distinct, so an unstable sort is stable.
    keyed.sort_unstable();
    order.clear();
    order.extend(keyed.iter().map(|&(_, i)| i));
}

/// Spreads the low 10 bits of `v` to every third bit.
fn spread3(v: u64) -> u64 {
    let mut x = v & 0x3ff;
    x = (x | x << 16) & 0x0300_00ff;
    x = (x | x << 8) & 0x0300_f00f;
    x = (x | x << 4) & 0x030c_30c3;
    (x | x << 2) & 0x0924_9249
}

/// Interleaves the low 10 bits of `x`, `y` and `z` (x in the lowest bit).
pub fn morton3(x: u64, y: u64, z: u64) -> u64 {
    spread3(x) | spread3(y) << 1 | spread3(z) << 2
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn morton_interleaves_bits() {
        assert_eq!(morton3(1, 0, 0), 1);
        assert_eq!(morton3(0, 1, 0), 2);
        assert_eq!(morton3(0, 0, 1), 4);
        assert_eq!(morton3(3, 0, 0), 0b1001);
        assert_eq!(morton3(1023, 1023, 1023), (1 << 30) - 1);
        // Against the bit-by-bit definition.
        let slow = |x: u64, y: u64, z: u64| {
            (0..10).fold(0, |m, b| {
                m | ((x >> b) & 1) << (3 * b)
                    | ((y >> b) & 1) << (3 * b + 1)
                    | ((z >> b) & 1) << (3 * b + 2)
            })
        };
        for (x, y, z) in [(5, 700, 1023), (1000, 1, 512), (341, 682, 99)] {
            assert_eq!(morton3(x, y, z), slow(x, y, z));
        }
    }

    #[test]
    fn coherence_order_groups_octants_and_keeps_every_ray() {
        let ray =
            |o: f32, d: f32, t: f32| (Ray::new(Vec3::splat(o), Vec3::new(d, 1.0, 1.0), 0.5), t);
        let rays = vec![
            ray(3.0, -1.0, 1.0),
            ray(0.0, 1.0, 2.0),
            ray(2.0, 1.0, 3.0),
            ray(1.0, -1.0, 4.0),
        ];
        let (mut keyed, mut order) = (Vec::new(), Vec::new());
        coherence_order(&rays, &mut keyed, &mut order);
        // +x octant first (by origin), then -x.
        assert_eq!(order, [1, 2, 3, 0]);
    }
}
