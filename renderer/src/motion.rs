//! Time and motion: the one clamping convention for time, the one mapping of a time onto
//! equally spaced keys, and rigid transforms (TRS keys) with their interpolation.
//!
//! # Conventions
//! - Time is the scene's **normalised shutter time** in [0, 1] (Embree's ray-time
//!   convention). [`clamp_time`] is the only place a time is clamped: rays, camera,
//!   meshes and instances all go through it, and a NaN time counts as 0.
//! - Keys are **equally spaced** over their time interval (Embree's time-step model):
//!   `n` keys over `[t0, t1]` sit at `t0 + k·(t1 - t0)/(n - 1)`. [`key_blend`] turns a
//!   time into the key interval `k` and the blend weight `w`, meaning
//!   `(1 - w)·key[k] + w·key[k + 1]`.
//! - A rigid key is scale, then rotation, then translation (`T·R·S`). Between keys,
//!   scale and translation are lerped and the rotation is slerped, as Embree's quaternion
//!   motion does, so a spinning object keeps its shape.

use glam::{Affine3A, Quat, Vec3};

/// A sequence of frames over the scene's normalised time: `[0, 1]` runs from the opening
/// of frame 0 to the end of the last frame (`frames / fps` seconds), frame `k` starts at
/// `k / frames`, and its shutter stays open for `shutter_angle / 360` of a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Animation {
    /// Frames in the sequence (≥ 1).
    pub frames: u32,
    /// Frames per second.
    pub fps: f32,
    /// Shutter opening per frame in degrees, in [0, 360].
    pub shutter_angle: f32,
}

impl Animation {
    /// Frame `k`'s shutter `[open, close]` in normalised sequence time.
    pub fn shutter(&self, k: u32) -> (f32, f32) {
        let f = self.frames as f64;
        let open = k as f64 / f;
        let close = (k as f64 + self.shutter_angle as f64 / 360.0) / f;
        (open as f32, clamp_time(close as f32))
    }

    /// Frame `k`'s shutter `[open, close]` in seconds from the start of the sequence.
    pub fn shutter_seconds(&self, k: u32) -> (f64, f64) {
        let (fps, k) = (self.fps as f64, k as f64);
        (k / fps, (k + self.shutter_angle as f64 / 360.0) / fps)
    }
}

/// `time` clamped to the shutter [0, 1]; NaN becomes 0.
#[inline]
pub fn clamp_time(time: f32) -> f32 {
    if time.is_nan() {
        0.0
    } else {
        time.clamp(0.0, 1.0)
    }
}

/// The key interval and blend weight of `time` for `n` keys equally spaced over
/// `range` (`(0, 1)`: the whole shutter). With fewer than two keys: `(0, 0.0)`. Times
/// outside the range hold the first or last key; a zero-length range holds the first.
#[inline]
pub fn key_blend(time: f32, n: usize, range: (f32, f32)) -> (usize, f32) {
    if n < 2 {
        return (0, 0.0);
    }
    let (t0, t1) = range;
    let local = if t1 > t0 {
        (time - t0) / (t1 - t0)
    } else {
        0.0
    };
    let f = clamp_time(local) * (n - 1) as f32;
    let k = (f.floor() as usize).min(n - 2);
    (k, f - k as f32)
}

/// The value of equally spaced `keys` (over the whole shutter) at `time`, blended by
/// `lerp(a, b, w)`. One key is returned as it is.
pub fn interpolate_keys<T: Copy>(keys: &[T], time: f32, lerp: impl Fn(&T, &T, f32) -> T) -> T {
    if keys.len() == 1 {
        return keys[0];
    }
    let (k, w) = key_blend(time, keys.len(), (0.0, 1.0));
    lerp(&keys[k], &keys[k + 1], w)
}

/// Scale, rotation, translation: one key of a rigid motion. The matrix is `T · R · S`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trs {
    /// Per-axis scale, applied first.
    pub scale: Vec3,
    /// Rotation (unit quaternion), applied after the scale.
    pub rotation: Quat,
    /// Translation, applied last.
    pub translation: Vec3,
}

impl Trs {
    /// The identity.
    pub const IDENTITY: Trs = Trs {
        scale: Vec3::ONE,
        rotation: Quat::IDENTITY,
        translation: Vec3::ZERO,
    };

    /// The object-to-world matrix.
    pub fn matrix(&self) -> Affine3A {
        Affine3A::from_scale_rotation_translation(self.scale, self.rotation, self.translation)
    }

    /// Interpolation as Embree does for quaternion motion: scale and translation linearly,
    /// rotation by slerp, so a rotating object keeps its shape. A scale or rotation the two
    /// keys share is kept as it is (exact, and no slerp for a translating object).
    pub fn lerp(&self, o: &Trs, w: f32) -> Trs {
        Trs {
            scale: if self.scale == o.scale {
                self.scale
            } else {
                self.scale.lerp(o.scale, w)
            },
            rotation: if self.rotation == o.rotation {
                self.rotation
            } else {
                self.rotation.slerp(o.rotation, w)
            },
            translation: self.translation.lerp(o.translation, w),
        }
    }

    /// Equally spaced TRS keys (over the whole shutter) at `time`.
    pub fn at_time(keys: &[Trs], time: f32) -> Trs {
        interpolate_keys(keys, time, Trs::lerp)
    }

    /// The placement this key makes: its matrix and normal matrix.
    pub fn placement(&self) -> Placement {
        let m = self.matrix();
        let normal = m.matrix3.inverse().transpose();
        Placement {
            m: [m.matrix3.x_axis, m.matrix3.y_axis, m.matrix3.z_axis].map(Vec3::from),
            translation: Vec3::from(m.translation),
            normal: [normal.x_axis, normal.y_axis, normal.z_axis].map(Vec3::from),
        }
    }
}

/// An object-to-world transform at one time, in the form the hit reconstruction applies
/// it: the 3×3 matrix's columns, the translation, and the normal matrix's columns (the
/// inverse transpose). Plain `Vec3` arithmetic in a fixed order, so that the scalar
/// reconstruction ([`crate::scene::Scene::interaction`]) and the lane kernel's loops
/// over lanes compute the same bits.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Placement {
    /// Columns of the linear part.
    pub m: [Vec3; 3],
    /// The translation, applied after `m`.
    pub translation: Vec3,
    /// Columns of the normal matrix, `(m⁻¹)ᵀ`.
    pub normal: [Vec3; 3],
}

/// `cols · v`, summed in column order (as glam's matrix products do).
#[inline(always)]
fn columns_times(cols: &[Vec3; 3], v: Vec3) -> Vec3 {
    cols[0] * v.x + cols[1] * v.y + cols[2] * v.z
}

impl Placement {
    /// A point and its absolute error bound, placed (pbrt-v4 §6.8.5: the bound grows by
    /// the rounding of the transform itself).
    #[inline(always)]
    pub fn point_with_error(&self, p: Vec3, err: Vec3) -> (Vec3, Vec3) {
        let abs = self.m.map(Vec3::abs);
        let out = columns_times(&self.m, p) + self.translation;
        let g3 = crate::spawn::gamma(3);
        let out_err = (g3 + 1.0) * columns_times(&abs, err)
            + g3 * (columns_times(&abs, p.abs()) + self.translation.abs());
        (out, out_err)
    }

    /// A direction (a tangent such as `dpdu`), placed: the linear part alone.
    #[inline(always)]
    pub fn vector(&self, v: Vec3) -> Vec3 {
        columns_times(&self.m, v)
    }

    /// A normal, placed by the normal matrix and made unit (zero stays zero).
    #[inline(always)]
    pub fn normal(&self, n: Vec3) -> Vec3 {
        columns_times(&self.normal, n).normalize_or_zero()
    }
}

/// A prototype placed in the world through a rigid motion: `keys` are equally spaced over
/// the shutter (one key: a fixed transform).
#[derive(Clone, Debug)]
pub struct Instance {
    /// The instanced prototype (its meshes in object space), an index into
    /// [`SceneGeometry::prototypes`](crate::accel::SceneGeometry::prototypes).
    pub prototype: u32,
    /// Transforms at equally spaced times over [0, 1].
    pub keys: Vec<Trs>,
}

impl Instance {
    /// The object-to-world transform at normalised time `time`.
    pub fn transform_at(&self, time: f32) -> Trs {
        Trs::at_time(&self.keys, time)
    }

    /// Whether the placement changes during the shutter.
    pub fn is_moving(&self) -> bool {
        self.keys.windows(2).any(|w| w[0] != w[1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `Placement` computes what glam's affine transform computes (the reconstruction's
    /// earlier code: `Affine3A`, `Mat3A` products), bit for bit, on random TRS keys.
    #[test]
    fn placement_is_glams_affine_transform_bit_for_bit() {
        use glam::{Mat3A, Vec3A};
        let mut state = 1u32;
        let mut r = || {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (state >> 8) as f32 / (1u32 << 24) as f32 * 2.0 - 1.0
        };
        let bits = |v: Vec3| v.to_array().map(f32::to_bits);
        for _ in 0..2000 {
            let mut v3 = |s: f32| Vec3::new(r(), r(), r()) * s;
            let axis = v3(1.0).normalize_or(Vec3::X);
            let (scale, translation) = (v3(2.0).abs() + Vec3::splat(0.1), v3(100.0));
            let (p, err, n, d) = (v3(10.0), v3(1e-5).abs(), v3(1.0), v3(3.0));
            let t = Trs {
                scale,
                rotation: Quat::from_axis_angle(axis, 3.0 * r()),
                translation,
            };
            let m = t.matrix();
            let am = Mat3A::from_cols(
                m.matrix3.x_axis.abs(),
                m.matrix3.y_axis.abs(),
                m.matrix3.z_axis.abs(),
            );
            let g3 = crate::spawn::gamma(3);
            let out = m.transform_point3(p);
            let out_err = (g3 + 1.0) * Vec3::from(am * Vec3A::from(err))
                + g3 * (Vec3::from(am * Vec3A::from(p.abs())) + Vec3::from(m.translation.abs()));
            let nm = m.matrix3.inverse().transpose();
            let normal = Vec3::from(nm * Vec3A::from(n)).normalize_or_zero();
            let placed = t.placement();
            let (q, q_err) = placed.point_with_error(p, err);
            assert_eq!(bits(q), bits(out), "{t:?}");
            assert_eq!(bits(q_err), bits(out_err), "{t:?}");
            assert_eq!(bits(placed.normal(n)), bits(normal), "{t:?}");
            assert_eq!(
                bits(placed.vector(d)),
                bits(m.transform_vector3(d)),
                "{t:?}"
            );
        }
    }

    #[test]
    fn key_blend_maps_equally_spaced_keys() {
        assert_eq!(key_blend(0.3, 1, (0.0, 1.0)), (0, 0.0));
        assert_eq!(key_blend(0.0, 3, (0.0, 1.0)), (0, 0.0));
        assert_eq!(key_blend(1.0, 3, (0.0, 1.0)), (1, 1.0));
        assert_eq!(key_blend(0.75, 3, (0.0, 1.0)), (1, 0.5));
        // Within a sub-range, and held outside it.
        assert_eq!(key_blend(0.5, 2, (0.25, 0.75)), (0, 0.5));
        assert_eq!(key_blend(0.9, 2, (0.25, 0.75)), (0, 1.0));
        assert_eq!(key_blend(f32::NAN, 2, (0.0, 1.0)), (0, 0.0));
    }

    #[test]
    fn clamp_time_is_the_shutter() {
        assert_eq!(clamp_time(-1.0), 0.0);
        assert_eq!(clamp_time(2.0), 1.0);
        assert_eq!(clamp_time(f32::NAN), 0.0);
        assert_eq!(clamp_time(0.25), 0.25);
    }
}
