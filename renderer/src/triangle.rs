//! Watertight ray/triangle intersection (Woop, Benthin and Wald, "Watertight Ray/Triangle
//! Intersection", JCGT 2013; pbrt-v4 §6.5.3), shared by the pure-Rust backends so that
//! rays through a shared edge or vertex hit exactly one of its triangles, as Embree's
//! watertight mode does. Both faces are hit.

use crate::spawn::gamma;
use glam::{BVec4A, Vec3, Vec4};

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

/// Four triangles in SIMD lanes (structure of arrays): `p[v][a]` holds corner `v`'s
/// coordinate on axis `a` (x, y, z) of the triangle in each lane.
#[derive(Clone, Copy, Debug)]
pub struct Triangles4 {
    /// Corners, by corner then axis; one triangle per lane.
    pub p: [[Vec4; 3]; 3],
}

/// The lanes of [`WatertightRay::intersect4`]: which triangles are hit before the
/// `t_max` it was given, and what a later, smaller limit needs to re-check a lane
/// ([`Hits4::hit`]).
#[derive(Clone, Copy, Debug)]
pub struct Hits4 {
    /// Bit `i` set: lane `i` is hit in `(0, t_max)`.
    pub mask: u32,
    t_scaled: Vec4,
    det: Vec4,
    /// `t` along the unit direction.
    t: Vec4,
    inv: Vec4,
    e1: Vec4,
    e2: Vec4,
    len: f32,
}

impl Hits4 {
    const NONE: Hits4 = Hits4 {
        mask: 0,
        t_scaled: Vec4::ZERO,
        det: Vec4::ZERO,
        t: Vec4::ZERO,
        inv: Vec4::ZERO,
        e1: Vec4::ZERO,
        e2: Vec4::ZERO,
        len: 1.0,
    };

    /// Lane `i`'s hit if it is also before `t_max` (at most the `t_max` given to
    /// [`WatertightRay::intersect4`]): exactly what [`WatertightRay::intersect`] returns
    /// for that triangle and `t_max` (the limit-dependent comparisons are redone with the
    /// same operations; the others do not depend on the limit).
    #[inline(always)]
    pub fn hit(&self, i: usize, t_max: f32) -> Option<TriangleHit> {
        if self.mask & (1 << i) == 0 {
            return None;
        }
        let t_max = t_max * self.len;
        let (ts, det, t) = (self.t_scaled[i], self.det[i], self.t[i]);
        if det < 0.0 && ts <= t_max * det || det > 0.0 && ts >= t_max * det || t >= t_max {
            return None;
        }
        let inv = self.inv[i];
        Some(TriangleHit {
            t: t / self.len,
            b1: self.e1[i] * inv,
            b2: self.e2[i] * inv,
        })
    }
}

/// `max(max(a, b), c)` per lane with the scalar `Vec3::max_element` rule (`a > b ? a : b`).
#[inline(always)]
fn max3(a: Vec4, b: Vec4, c: Vec4) -> Vec4 {
    let ab = Vec4::select(a.cmpgt(b), a, b);
    Vec4::select(ab.cmpgt(c), ab, c)
}

impl WatertightRay {
    /// [`WatertightRay::intersect`] on four triangles at once, one per lane: the same
    /// float operations in the same order on each lane, so each lane's hit
    /// ([`Hits4::hit`]) is bit for bit the scalar one. Lanes the caller does not use may
    /// hold anything (mask them out of [`Hits4::mask`]).
    #[inline(always)]
    pub fn intersect4(&self, tri: &Triangles4, t_max: f32) -> Hits4 {
        let t_max = t_max * self.len;
        let [kx, ky, kz] = self.k;
        let o = self.o.to_array();
        let (sx, sy, sz) = (
            Vec4::splat(self.shear.x),
            Vec4::splat(self.shear.y),
            Vec4::splat(self.shear.z),
        );
        // Translate, permute and shear, as the scalar test.
        let corner = |v: &[Vec4; 3]| {
            let (x, y, z) = (
                v[kx] - Vec4::splat(o[kx]),
                v[ky] - Vec4::splat(o[ky]),
                v[kz] - Vec4::splat(o[kz]),
            );
            (x + sx * z, y + sy * z, z)
        };
        let (p0x, p0y, p0z) = corner(&tri.p[0]);
        let (p1x, p1y, p1z) = corner(&tri.p[1]);
        let (p2x, p2y, p2z) = corner(&tri.p[2]);
        let mut e0 = p1x * p2y - p1y * p2x;
        let mut e1 = p2x * p0y - p2y * p0x;
        let mut e2 = p0x * p1y - p0y * p1x;
        let zero = e0.cmpeq(Vec4::ZERO) | e1.cmpeq(Vec4::ZERO) | e2.cmpeq(Vec4::ZERO);
        if zero.any() {
            // Rare: the scalar test's f64 edge functions, on the lanes that need them.
            let d = |ax: f32, ay: f32, bx: f32, by: f32| {
                (ax as f64 * by as f64 - ay as f64 * bx as f64) as f32
            };
            let mut bits = zero.bitmask();
            while bits != 0 {
                let i = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                e0[i] = d(p1x[i], p1y[i], p2x[i], p2y[i]);
                e1[i] = d(p2x[i], p2y[i], p0x[i], p0y[i]);
                e2[i] = d(p0x[i], p0y[i], p1x[i], p1y[i]);
            }
        }
        let z = Vec4::ZERO;
        let neg = e0.cmplt(z) | e1.cmplt(z) | e2.cmplt(z);
        let pos = e0.cmpgt(z) | e1.cmpgt(z) | e2.cmpgt(z);
        let det = e0 + e1 + e2;
        let mut keep: BVec4A = !(neg & pos) & !det.cmpeq(z);
        // Why the early outs: most groups miss in every lane here (the scalar test leaves
        // at the same point).
        if !keep.any() {
            return Hits4::NONE;
        }
        let (z0, z1, z2) = (p0z * sz, p1z * sz, p2z * sz);
        let t_scaled = e0 * z0 + e1 * z1 + e2 * z2;
        let tmax = Vec4::splat(t_max);
        let tmd = tmax * det;
        let rej_neg = det.cmplt(z) & (t_scaled.cmpge(z) | t_scaled.cmple(tmd));
        let rej_pos = det.cmpgt(z) & (t_scaled.cmple(z) | t_scaled.cmpge(tmd));
        keep &= !(rej_neg | rej_pos);
        let inv = Vec4::ONE / det;
        let t = t_scaled * inv;
        keep &= t.cmpgt(z) & t.cmplt(tmax);
        if !keep.any() {
            return Hits4::NONE;
        }
        // The conservative t > 0 bound, as the scalar test.
        let max_zt = max3(z0.abs(), z1.abs(), z2.abs());
        let max_xt = max3(p0x.abs(), p1x.abs(), p2x.abs());
        let max_yt = max3(p0y.abs(), p1y.abs(), p2y.abs());
        let delta_z = Vec4::splat(gamma(3)) * max_zt;
        let delta_x = Vec4::splat(gamma(5)) * (max_xt + max_zt);
        let delta_y = Vec4::splat(gamma(5)) * (max_yt + max_zt);
        let delta_e = Vec4::splat(2.0)
            * (Vec4::splat(gamma(2)) * max_xt * max_yt + delta_y * max_xt + delta_x * max_yt);
        let max_e = max3(e0.abs(), e1.abs(), e2.abs());
        let delta_t = Vec4::splat(3.0)
            * (Vec4::splat(gamma(3)) * max_e * max_zt + delta_e * max_zt + delta_z * max_e)
            * inv.abs();
        keep &= !t.cmple(delta_t);
        Hits4 {
            mask: keep.bitmask(),
            t_scaled,
            det,
            t,
            inv,
            e1,
            e2,
            len: self.len,
        }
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

    /// The lanes test against the scalar one, bit for bit: random triangles (some
    /// degenerate: repeated or collinear corners), rays aimed at random points, corners and
    /// edge midpoints (edge-grazing; the f64 edge path), partial groups (unused lanes hold
    /// a copy and must stay out of the mask), and limits lowered after the lanes test.
    #[test]
    fn lanes_match_the_scalar_test_bit_for_bit() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut rnd = move || {
            state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
        };
        fn point(rnd: &mut impl FnMut() -> f32, s: f32) -> Vec3 {
            Vec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5) * s
        }
        let (mut hits, mut lanes_seen) = (0, 0);
        for case in 0..4000 {
            let n = 1 + case % 4;
            let mut tris: Vec<[Vec3; 3]> = (0..n)
                .map(|_| {
                    [
                        point(&mut rnd, 2.0),
                        point(&mut rnd, 2.0),
                        point(&mut rnd, 2.0),
                    ]
                })
                .collect();
            match case % 7 {
                0 => tris[0][1] = tris[0][0],
                1 => tris[0][2] = tris[0][0].lerp(tris[0][1], 0.5),
                _ => {}
            }
            let aim = tris[case % n];
            let target = match case % 5 {
                0 => aim[case % 3],
                1 => aim[0].lerp(aim[1], 0.5),
                2 => aim[1].lerp(aim[2], 0.25),
                _ => aim[0] + (aim[1] - aim[0]) * rnd() * 0.6 + (aim[2] - aim[0]) * rnd() * 0.6,
            };
            let o = point(&mut rnd, 8.0);
            let d = (target - o) * (0.5 + rnd());
            let r = WatertightRay::new(o, d);
            let lane = |i: usize| tris[i.min(n - 1)];
            let p = [0, 1, 2].map(|v| {
                [0, 1, 2].map(|ax| Vec4::from_array([0, 1, 2, 3].map(|i| lane(i)[v][ax])))
            });
            let t_max = if case % 3 == 0 {
                f32::INFINITY
            } else {
                0.5 + 4.0 * rnd()
            };
            let h4 = r.intersect4(&Triangles4 { p }, t_max);
            for (i, tri) in tris.iter().enumerate() {
                for limit in [t_max, t_max * 0.7, 1.0] {
                    let limit = limit.min(t_max);
                    let scalar = r.intersect(tri, limit);
                    let lanes = h4.hit(i, limit);
                    let bits = |h: Option<TriangleHit>| {
                        h.map(|h| (h.t.to_bits(), h.b1.to_bits(), h.b2.to_bits()))
                    };
                    assert_eq!(
                        bits(lanes),
                        bits(scalar),
                        "case {case}, lane {i}, limit {limit}: {tri:?}"
                    );
                    hits += scalar.is_some() as usize;
                }
                lanes_seen += 1;
            }
            // Lanes past a partial group's end repeat its last triangle: the caller masks
            // them, so they must not be hits of their own (here: same as the last one).
            for i in n..4 {
                assert_eq!(
                    h4.mask >> i & 1,
                    h4.mask >> (n - 1) & 1,
                    "case {case}, unused lane {i}"
                );
            }
        }
        // The cases must exercise hits, not only misses.
        assert!(hits > lanes_seen / 4, "{hits} hits of {lanes_seen}");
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
