//! Linear bounds of rigidly moving instances (a prototype's object-space box placed by a
//! TRS transform per equally spaced key, scale and translation lerped, rotation slerped),
//! the source of the motion BVH's top level over instances.
//!
//! # The bound
//! Between keys a rotating instance sweeps arcs, so its world box at an interior time is
//! **not** the lerp of the key boxes. Over `[ta, tb]` we sample the placed box's eight
//! corners at `ta`, `tb`, every key strictly inside and `m` equal sub-steps of each key
//! interval's part of `[ta, tb]`; the linear bound starts from the boxes at `ta` and `tb`
//! and both ends are grown by the largest violation at the interior samples (as for
//! triangles with interior keys, `bounds.rs`). Between two samples a corner
//! `p(w) = T(w) + R(w)·(S(w)∘c)` (`w` the key interval's blend) leaves the chord between its
//! samples by at most `h²/8 · max|p''|` (the chord error of a C² curve over a step of `h`),
//! with `|p''| ≤ θ²·max(|S₀∘c|, |S₁∘c|) + 2θ·|(S₁ - S₀)∘c|` for a slerp by angle `θ` (`T`
//! and `S` are linear in `w`, `R` turns at the constant rate `θ`, `|R'v| = θ|v_⊥|`,
//! `|R''v| = θ²|v_⊥|`); the chord lies inside the linear bound (both its ends do, and the
//! bound is linear), so padding by that error makes the bound conservative at every time.
//! `m` is chosen so that the step turns by at most 0.09 rad (the pad is then below 0.1 % of
//! the corner's distance from the instance's origin). Embree bounds quaternion motion
//! exactly instead, from the roots of the corners' motion derivative
//! (`common/math/motion_derivative.h`, used by its instance's `linearBounds`); sampling
//! plus the derivative bound is simpler and slightly looser.
//!
//! A further relative pad of `1e-5` of the corners' magnitude covers rounding: of the
//! transform (glam's slerp and its `acos` approximation, 3·10⁻⁸ rad), of the world-space
//! corners, and of the box lerp at the ray's time.

use super::bounds::LinearBounds;
use super::{PrimRef, Source};
use crate::accel::SceneGeometry;
use crate::geometry::Aabb;
use crate::motion::{Instance, Trs};
use glam::{Vec3, Vec3A};

/// Largest rotation (radians) per sub-step between samples.
const MAX_STEP_ANGLE: f32 = 0.09;
/// At most this many sub-steps per key interval (a half turn per key needs 35).
const MAX_STEPS: usize = 64;
/// Relative pad for rounding (see the module header).
const ROUNDING: f32 = 1e-5;

/// The instances of a scene with their prototypes' object-space boxes.
pub(super) struct Instances<'a> {
    instances: &'a [Instance],
    /// Per prototype: its box over the whole shutter (object space).
    objects: Vec<Aabb>,
}

impl<'a> Instances<'a> {
    pub(super) fn new(geometry: &'a SceneGeometry) -> Instances<'a> {
        Instances {
            instances: &geometry.instances,
            objects: (0..geometry.prototypes.len() as u32)
                .map(|p| geometry.prototype_bounds(p))
                .collect(),
        }
    }
}

impl Source for Instances<'_> {
    fn bounds(&self, r: &PrimRef, ta: f32, tb: f32) -> Option<LinearBounds> {
        let inst = &self.instances[r.mesh as usize];
        let ob = self.objects.get(inst.prototype as usize)?;
        let (b0, b1) = instance_linear_bounds(*ob, inst, ta, tb)?;
        Some(LinearBounds {
            lo0: Vec3A::from(b0.min),
            hi0: Vec3A::from(b0.max),
            lo1: Vec3A::from(b1.min),
            hi1: Vec3A::from(b1.max),
        })
    }

    fn moves(&self, r: &PrimRef) -> bool {
        self.instances[r.mesh as usize].is_moving()
    }

    fn bend_times(&self, r: &PrimRef, f: &mut dyn FnMut(f32)) {
        let n = self.instances[r.mesh as usize].keys.len();
        if n >= 2 {
            (0..n).for_each(|k| f(k as f32 / (n - 1) as f32));
        }
    }

    fn leaf_copy(&self, _: u32, _: u32) -> Option<[Vec3; 6]> {
        None
    }
}

/// The rotation angle (radians, in [0, π]) of the slerp from `a` to `b` (glam's slerp
/// takes the shorter way).
fn slerp_angle(a: &Trs, b: &Trs) -> f32 {
    2.0 * a.rotation.dot(b.rotation).abs().min(1.0).acos()
}

fn corners(ob: &Aabb) -> [Vec3; 8] {
    std::array::from_fn(|c| {
        Vec3::new(
            if c & 1 == 0 { ob.min.x } else { ob.max.x },
            if c & 2 == 0 { ob.min.y } else { ob.max.y },
            if c & 4 == 0 { ob.min.z } else { ob.max.z },
        )
    })
}

/// World-space boxes `(at ta, at tb)` of object box `ob` placed by `inst` whose lerp
/// contains the placed box at every time of `[ta, tb]` (see the module header), or `None`
/// for an empty box. Times are normalised shutter times; the instance's keys are equally
/// spaced over [0, 1].
pub(super) fn instance_linear_bounds(
    ob: Aabb,
    inst: &Instance,
    ta: f32,
    tb: f32,
) -> Option<(Aabb, Aabb)> {
    if ob.is_empty() {
        return None;
    }
    let cs = corners(&ob);
    let placed = |t: f32| {
        let m = inst.transform_at(t).matrix();
        cs.iter()
            .fold(Aabb::EMPTY, |b, &c| b.grow(m.transform_point3(c)))
    };
    let (b0, b1) = (placed(ta), placed(tb));
    let (mut lo0, mut hi0, mut lo1, mut hi1) = (b0.min, b0.max, b1.min, b1.max);
    let mut magnitude = b0
        .min
        .abs()
        .max(b0.max.abs())
        .max(b1.min.abs().max(b1.max.abs()));
    let n = inst.keys.len();
    let mut chord_pad = 0.0f32;
    if n > 1 && tb > ta {
        let seg = 1.0 / (n - 1) as f32;
        // Samples strictly inside (ta, tb): keys and sub-steps of each key interval.
        let mut samples = Vec::new();
        let first = ((ta / seg).floor() as usize).min(n - 2);
        let last = ((tb / seg).ceil() as usize).clamp(first + 1, n - 1);
        for k in first..last {
            let (ka, kb) = (&inst.keys[k], &inst.keys[k + 1]);
            let (s0, s1) = (k as f32 * seg, (k + 1) as f32 * seg);
            let (a, b) = (s0.max(ta), s1.min(tb));
            if !(b > a) {
                continue;
            }
            let theta = slerp_angle(ka, kb);
            // The part of the key interval covered, in units of its blend w.
            let span = (b - a) / seg;
            let steps = ((theta * span / MAX_STEP_ANGLE).ceil() as usize).clamp(1, MAX_STEPS);
            let h = span / steps as f32;
            let d2 = cs
                .iter()
                .map(|&c| {
                    let r = (ka.scale * c).length().max((kb.scale * c).length());
                    theta * theta * r + 2.0 * theta * ((kb.scale - ka.scale) * c).length()
                })
                .fold(0.0f32, f32::max);
            chord_pad = chord_pad.max(h * h / 8.0 * d2);
            for s in 0..=steps {
                let t = a + (b - a) * s as f32 / steps as f32;
                if t > ta && t < tb {
                    samples.push(t);
                }
            }
        }
        let (mut vlo, mut vhi) = (Vec3::ZERO, Vec3::ZERO);
        for t in samples {
            let u = (t - ta) / (tb - ta);
            let bt = placed(t);
            vlo = vlo.max(lo0.lerp(lo1, u) - bt.min);
            vhi = vhi.max(bt.max - hi0.lerp(hi1, u));
            magnitude = magnitude.max(bt.min.abs().max(bt.max.abs()));
        }
        lo0 -= vlo;
        lo1 -= vlo;
        hi0 += vhi;
        hi1 += vhi;
    }
    let pad = Vec3::splat(chord_pad + ROUNDING * magnitude.max_element() + f32::MIN_POSITIVE);
    Some((
        Aabb {
            min: lo0 - pad,
            max: hi0 + pad,
        },
        Aabb {
            min: lo1 - pad,
            max: hi1 + pad,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Quat;

    /// Instances turning by up to a half turn per key (about axes in every direction),
    /// scaling and translating, over sub-intervals of the shutter: the placed box's
    /// corners at 2000 times of each interval lie inside the lerp of the linear bounds.
    #[test]
    fn linear_bounds_contain_the_placed_box_at_every_time() {
        let ob = Aabb {
            min: Vec3::new(-0.2, -1.0, -0.5),
            max: Vec3::new(1.5, 0.3, 0.5),
        };
        let trs = |k: u32| Trs {
            scale: Vec3::new(1.0 + 0.3 * k as f32, 1.0, 0.5 + 0.2 * (k % 2) as f32),
            rotation: Quat::from_axis_angle(
                Vec3::new(1.0, 2.0 * k as f32, -1.0).normalize(),
                3.1 * k as f32,
            ),
            translation: Vec3::new(0.7 * k as f32, 100.0, -0.3 * k as f32),
        };
        for n in [2u32, 3, 5] {
            let inst = Instance {
                prototype: 0,
                keys: (0..n).map(trs).collect(),
            };
            for (ta, tb) in [(0.0, 1.0), (0.0, 0.5), (0.5, 1.0), (0.3, 0.35), (0.1, 0.9)] {
                let (b0, b1) = instance_linear_bounds(ob, &inst, ta, tb).unwrap();
                for s in 0..=2000 {
                    let t = ta + (tb - ta) * s as f32 / 2000.0;
                    let u = (t - ta) / (tb - ta);
                    let (lo, hi) = (b0.min.lerp(b1.min, u), b0.max.lerp(b1.max, u));
                    let m = inst.transform_at(t).matrix();
                    for c in corners(&ob) {
                        let p = m.transform_point3(c);
                        assert!(
                            p.cmpge(lo).all() && p.cmple(hi).all(),
                            "{n} keys, [{ta}, {tb}], t = {t}: {p} not in {lo}..{hi}"
                        );
                    }
                }
            }
        }
    }
}
