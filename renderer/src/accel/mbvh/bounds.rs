//! Linear bounds of triangles over time intervals, conservative for piecewise-linear
//! motion and padded for rounding (see the conventions in [`super`]).

use crate::geometry::TriangleMesh;
use glam::{Vec3, Vec3A};

/// A box at the start and the end of a time interval.
#[derive(Clone, Copy, Debug)]
// Why `Vec3A`: unions and areas in the builder's binning loops run as SIMD lanes (with
// `Vec3` they were scalar: a third of the build's instructions on killeroo-moving).
pub(super) struct LinearBounds {
    pub(super) lo0: Vec3A,
    pub(super) hi0: Vec3A,
    pub(super) lo1: Vec3A,
    pub(super) hi1: Vec3A,
}

impl LinearBounds {
    pub(super) const EMPTY: LinearBounds = LinearBounds {
        lo0: Vec3A::splat(f32::INFINITY),
        hi0: Vec3A::splat(f32::NEG_INFINITY),
        lo1: Vec3A::splat(f32::INFINITY),
        hi1: Vec3A::splat(f32::NEG_INFINITY),
    };

    /// The union: componentwise min/max at both ends, which bounds the lerp of each operand
    /// at every time in between (a convex combination of smaller ends is smaller).
    pub(super) fn union(self, o: LinearBounds) -> LinearBounds {
        LinearBounds {
            lo0: self.lo0.min(o.lo0),
            hi0: self.hi0.max(o.hi0),
            lo1: self.lo1.min(o.lo1),
            hi1: self.hi1.max(o.hi1),
        }
    }

    pub(super) fn centroid(&self) -> Vec3A {
        (self.lo0 + self.hi0 + self.lo1 + self.hi1) * 0.25
    }

    /// The half area averaged over the interval (Simpson's rule, exact for the quadratic
    /// area of a linearly moving box).
    pub(super) fn expected_half_area(&self) -> f32 {
        fn half_area(lo: Vec3A, hi: Vec3A) -> f32 {
            let d = (hi - lo).max(Vec3A::ZERO);
            d.x * d.y + d.y * d.z + d.z * d.x
        }
        let a0 = half_area(self.lo0, self.hi0);
        let a1 = half_area(self.lo1, self.hi1);
        let am = half_area((self.lo0 + self.lo1) * 0.5, (self.hi0 + self.hi1) * 0.5);
        (a0 + 4.0 * am + a1) / 6.0
    }
}

/// The padding of a triangle's bounds against rounding: 32 ulps of the largest coordinate
/// magnitude plus 32 ulps of the distance moved per unit of shutter time. Why 32: the box
/// lerp, the vertex lerp and the time-to-key mappings (ours and `key_blend`) each round by
/// at most a few ulps of these magnitudes; 32 covers their sum with a margin and is still
/// far below any triangle size that can be represented at that magnitude.
pub(super) fn pad(magnitude: f32, speed: f32) -> Vec3 {
    Vec3::splat(32.0 * f32::EPSILON * (magnitude + speed) + f32::MIN_POSITIVE)
}

/// Key `k`'s time (normalised shutter time) for `n` keys over `range`.
pub(super) fn key_time(k: usize, n: usize, (r0, r1): (f32, f32)) -> f32 {
    r0 + (r1 - r0) * k as f32 / (n - 1) as f32
}

pub(super) fn tri_box(tri: &[Vec3; 3]) -> (Vec3, Vec3) {
    (
        tri[0].min(tri[1]).min(tri[2]),
        tri[0].max(tri[1]).max(tri[2]),
    )
}

/// The padding of triangle `prim` of `mesh`: from its largest coordinate and its largest
/// motion per unit time over all keys.
pub(super) fn prim_pad(mesh: &TriangleMesh, prim: u32) -> Vec3 {
    let (r0, r1) = mesh.time_range;
    let n = mesh.keys.len();
    let idx = mesh.indices[prim as usize];
    let mut magnitude = 0.0f32;
    let mut speed = 0.0f32;
    for (k, key) in mesh.keys.iter().enumerate() {
        for &i in &idx {
            magnitude = magnitude.max(key[i as usize].abs().max_element());
            if k + 1 < n {
                let dt = (r1 - r0) / (n - 1) as f32;
                let dp = (mesh.keys[k + 1][i as usize] - key[i as usize])
                    .abs()
                    .max_element();
                speed = speed.max(if dt > 0.0 { dp / dt } else { dp * 1e7 });
            }
        }
    }
    pad(magnitude, speed)
}

/// Linear bounds of triangle `prim` of `mesh` over `[ta, tb]`, padded by `p`, or `None`
/// when the mesh does not exist at any time of the interval.
pub(super) fn prim_bounds(
    mesh: &TriangleMesh,
    prim: u32,
    ta: f32,
    tb: f32,
    p: Vec3,
) -> Option<LinearBounds> {
    let (r0, r1) = mesh.time_range;
    let (c, d) = (ta.max(r0), tb.min(r1));
    if !(c <= d) {
        return None;
    }
    let n = mesh.keys.len();
    let idx = mesh.indices[prim as usize];
    let interior = |a: f32, b: f32| {
        (0..n).filter(move |&k| {
            let tk = key_time(k, n, (r0, r1));
            tk > a && tk < b
        })
    };
    let spans = c == ta && d == tb && tb > ta;
    let lb = if n == 1 || !spans {
        // Static, or the mesh starts or ends inside the interval: a constant box over the
        // part of the interval where it exists (the ends and every key in between).
        let (mut lo, mut hi) = tri_box(&mesh.triangle_at(prim, c));
        let (l, h) = tri_box(&mesh.triangle_at(prim, d));
        lo = lo.min(l);
        hi = hi.max(h);
        if n > 1 {
            for k in interior(c, d) {
                for &i in &idx {
                    lo = lo.min(mesh.keys[k][i as usize]);
                    hi = hi.max(mesh.keys[k][i as usize]);
                }
            }
        }
        (lo, hi, lo, hi)
    } else {
        let (mut lo0, mut hi0) = tri_box(&mesh.triangle_at(prim, ta));
        let (mut lo1, mut hi1) = tri_box(&mesh.triangle_at(prim, tb));
        // Keys inside the interval: the motion bends there. Grow both ends by the largest
        // violation so the lerp contains each key's box, which is enough: between keys
        // every vertex moves linearly, so the distance to a linear bound is linear too.
        let (mut vlo, mut vhi) = (Vec3::ZERO, Vec3::ZERO);
        for k in interior(ta, tb) {
            let u = (key_time(k, n, (r0, r1)) - ta) / (tb - ta);
            let key = &mesh.keys[k];
            let (klo, khi) = tri_box(&idx.map(|i| key[i as usize]));
            vlo = vlo.max(lo0.lerp(lo1, u) - klo);
            vhi = vhi.max(khi - hi0.lerp(hi1, u));
        }
        lo0 -= vlo;
        lo1 -= vlo;
        hi0 += vhi;
        hi1 += vhi;
        (lo0, hi0, lo1, hi1)
    };
    Some(LinearBounds {
        lo0: Vec3A::from(lb.0 - p),
        hi0: Vec3A::from(lb.1 + p),
        lo1: Vec3A::from(lb.2 - p),
        hi1: Vec3A::from(lb.3 + p),
    })
}
