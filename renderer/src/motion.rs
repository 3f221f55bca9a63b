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
    /// rotation by slerp, so a rotating object keeps its shape.
    pub fn lerp(&self, o: &Trs, w: f32) -> Trs {
        Trs {
            scale: self.scale.lerp(o.scale, w),
            rotation: self.rotation.slerp(o.rotation, w),
            translation: self.translation.lerp(o.translation, w),
        }
    }

    /// Equally spaced TRS keys (over the whole shutter) at `time`.
    pub fn at_time(keys: &[Trs], time: f32) -> Trs {
        interpolate_keys(keys, time, Trs::lerp)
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
