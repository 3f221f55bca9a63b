//! The camera: perspective projection, optional thin lens, shutter, and motion.
//!
//! Camera space (right-handed, so that placements are rotations): the camera looks along
//! -z, +x is image right, +y image up. Raster space:
//! pixel (0, 0) is the top-left corner, x right, y down, one unit per pixel.
//!
//! ```toml
//! [camera]
//! look_from = [0, 1, 6.8]
//! look_at = [0, 1, 0]
//! up = [0, 1, 0]
//! fov = 19.5             # vertical field of view, degrees
//! lens_radius = 0.0      # 0: pinhole
//! focus_distance = 6.8
//! shutter = [0.0, 1.0]   # open, close, in the scene's normalised time
//! ```

use crate::geometry::Ray;
use crate::math::sample_disk_concentric;
use crate::motion::Trs;
use glam::{Mat3, Quat, Vec2, Vec3};

/// A camera placement: eye, target and up vector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LookAt {
    /// Eye position.
    pub from: Vec3,
    /// Point looked at.
    pub at: Vec3,
    /// Up direction.
    pub up: Vec3,
}

impl LookAt {
    /// The camera-to-world rigid transform, or `None` for a degenerate placement
    /// (eye on the target, or up parallel to the view direction).
    pub fn to_trs(&self) -> Option<Trs> {
        let fwd = (self.at - self.from).normalize_or_zero();
        let right = fwd.cross(self.up).normalize_or_zero();
        if fwd == Vec3::ZERO || right == Vec3::ZERO || !self.from.is_finite() {
            return None;
        }
        let up = right.cross(fwd);
        let m = Mat3::from_cols(right, up, -fwd);
        Some(Trs {
            scale: Vec3::ONE,
            rotation: Quat::from_mat3(&m).normalize(),
            translation: self.from,
        })
    }
}

/// A perspective camera with a thin lens and a (possibly moving) placement.
#[derive(Clone, Debug)]
pub struct Camera {
    /// Camera-to-world placements, equally spaced over the scene's time [0, 1].
    poses: Vec<Trs>,
    /// tan(fov/2), vertical.
    tan_half_fov: f32,
    width: u32,
    height: u32,
    lens_radius: f32,
    focus_distance: f32,
    shutter: (f32, f32),
    /// The placement as a matrix when the camera does not move: a fixed camera's rays
    /// skip the pose interpolation and the quaternion rotation.
    fixed: Option<(Mat3, Vec3)>,
    /// Raster to camera space, `(sx, sy) = p_film * scale + offset` on the plane z = -1.
    raster_scale: Vec2,
    raster_offset: Vec2,
}

impl Camera {
    /// A camera with `poses` (≥ 1), vertical field of view `fov_deg` and image size.
    pub fn new(
        poses: Vec<Trs>,
        fov_deg: f32,
        (width, height): (u32, u32),
        lens_radius: f32,
        focus_distance: f32,
        shutter: (f32, f32),
    ) -> Camera {
        assert!(
            !poses.is_empty(),
            "the scene loader validates that a camera has a pose"
        );
        let mut camera = Camera {
            poses,
            tan_half_fov: (fov_deg.to_radians() * 0.5).tan(),
            width,
            height,
            lens_radius,
            focus_distance,
            shutter,
            fixed: None,
            raster_scale: Vec2::ZERO,
            raster_offset: Vec2::ZERO,
        };
        if !camera.is_moving() {
            let pose = camera.poses[0];
            camera.fixed = Some((Mat3::from_quat(pose.rotation), pose.translation));
        }
        camera.set_resolution(width, height);
        camera
    }

    /// Image size in pixels.
    pub fn resolution(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Sets the image size (the aspect ratio follows; the vertical field of view stays).
    pub fn set_resolution(&mut self, width: u32, height: u32) {
        self.width = width;
        self.height = height;
        // sx = (2 x / w - 1) · aspect · tan, sy = (1 - 2 y / h) · tan.
        let (w, h) = (width as f32, height as f32);
        let half_width = w / h * self.tan_half_fov;
        self.raster_scale = Vec2::new(2.0 * half_width / w, -2.0 * self.tan_half_fov / h);
        self.raster_offset = Vec2::new(-half_width, self.tan_half_fov);
    }

    /// The spread angle of a pixel's ray cone in radians: the angle one pixel subtends at
    /// the image centre, `atan(2 tan(fov/2) / height)` (Ray Tracing Gems ch. 20, eq. 30).
    pub fn pixel_spread(&self) -> f32 {
        (2.0 * self.tan_half_fov / self.height as f32).atan()
    }

    /// The shutter `[open, close]` in normalised scene time.
    pub fn shutter(&self) -> (f32, f32) {
        self.shutter
    }

    /// Sets the shutter (both in [0, 1], `open <= close`): an animation frame's.
    pub fn set_shutter(&mut self, open: f32, close: f32) {
        self.shutter = (
            crate::motion::clamp_time(open),
            crate::motion::clamp_time(close),
        );
    }

    /// Whether the camera moves during the shutter.
    pub fn is_moving(&self) -> bool {
        self.poses.windows(2).any(|w| w[0] != w[1])
    }

    /// The ray time for a uniform `u`: uniform over the shutter; open == close gives that
    /// instant exactly.
    pub fn time(&self, u: f32) -> f32 {
        let (open, close) = self.shutter;
        crate::motion::clamp_time(open + u * (close - open))
    }

    fn pose_at(&self, time: f32) -> Trs {
        Trs::at_time(&self.poses, time)
    }

    /// Whether the lens has a radius, so that [`Camera::generate_ray`] reads lens numbers.
    pub fn has_lens(&self) -> bool {
        self.lens_radius > 0.0
    }

    /// The primary ray through raster point `p_film` at `time`. `u_lens` is only read when
    /// the lens has a radius, so a zero radius is exactly the pinhole camera.
    // Inlined, so that the wavefront kernel makes its camera rays in its own instruction set.
    #[inline(always)]
    pub fn generate_ray(&self, p_film: Vec2, u_lens: impl FnOnce() -> Vec2, time: f32) -> Ray {
        let s = p_film * self.raster_scale + self.raster_offset;
        let d = Vec3::new(s.x, s.y, -1.0);
        // Camera-space origin and direction: the pinhole, or a point on the lens aimed at
        // the focal plane z = -focus_distance (d has z = -1).
        let (o, d) = if self.lens_radius > 0.0 {
            let lens = self.lens_radius * sample_disk_concentric(u_lens());
            let o = Vec3::new(lens.x, lens.y, 0.0);
            (Some(o), d * self.focus_distance - o)
        } else {
            (None, d)
        };
        let (world_o, world_d) = match self.fixed {
            Some((rotation, translation)) => (
                o.map_or(translation, |o| rotation * o + translation),
                rotation * d,
            ),
            None => {
                let pose = self.pose_at(time);
                (
                    pose.rotation * o.unwrap_or(Vec3::ZERO) + pose.translation,
                    pose.rotation * d,
                )
            }
        };
        Ray::new(world_o, world_d.normalize(), time)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam(lens: f32) -> Camera {
        let pose = LookAt {
            from: Vec3::new(0.0, 0.0, 5.0),
            at: Vec3::ZERO,
            up: Vec3::Y,
        }
        .to_trs()
        .unwrap();
        Camera::new(vec![pose], 40.0, (64, 32), lens, 5.0, (0.0, 1.0))
    }

    #[test]
    fn centre_ray_hits_target_and_image_axes_are_right() {
        let c = cam(0.0);
        let r = c.generate_ray(Vec2::new(32.0, 16.0), || unreachable!(), 0.0);
        assert!((r.d - Vec3::new(0.0, 0.0, -1.0)).length() < 1e-6);
        // Image right is world +x (looking down -z with y up), image top is +y.
        let right = c.generate_ray(Vec2::new(64.0, 16.0), || Vec2::ZERO, 0.0);
        assert!(right.d.x > 0.0);
        let top = c.generate_ray(Vec2::new(32.0, 0.0), || Vec2::ZERO, 0.0);
        assert!(top.d.y > 0.0);
        // Vertical fov: the top edge is 20° off axis.
        assert!((top.d.y.atan2(-top.d.z).to_degrees() - 20.0).abs() < 1e-3);
    }

    /// The fixed camera's matrix path against the interpolated pose it stands for,
    /// pinhole and lens, at a non-square size and after a resize.
    #[test]
    fn fixed_camera_rays_match_the_interpolated_pose() {
        let placed = |from| {
            let at = Vec3::new(-0.5, 0.3, 0.0);
            LookAt {
                from,
                at,
                up: Vec3::Y,
            }
            .to_trs()
            .unwrap()
        };
        let pose = placed(Vec3::new(1.0, 2.0, 5.0));
        for lens in [0.0, 0.3] {
            let mut fixed = Camera::new(vec![pose, pose], 35.0, (64, 32), lens, 4.0, (0.0, 1.0));
            assert!(fixed.fixed.is_some());
            fixed.set_resolution(48, 80);
            let mut generic = fixed.clone();
            generic.fixed = None;
            for (i, p) in [(0.0, 0.0), (47.9, 79.9), (12.25, 60.5)]
                .into_iter()
                .enumerate()
            {
                let u = Vec2::new(0.15 + 0.3 * i as f32, 0.8 - 0.25 * i as f32);
                let (a, b) = (
                    fixed.generate_ray(Vec2::from(p), || u, 0.5),
                    generic.generate_ray(Vec2::from(p), || u, 0.5),
                );
                assert!((a.o - b.o).length() < 1e-5 && (a.d - b.d).length() < 1e-6);
            }
        }
        let moving = placed(Vec3::new(0.0, 2.0, 5.0));
        assert!(
            Camera::new(vec![pose, moving], 35.0, (8, 8), 0.0, 1.0, (0.0, 1.0))
                .fixed
                .is_none()
        );
    }

    #[test]
    fn thin_lens_rays_meet_on_the_focal_plane() {
        let c = cam(0.5);
        let p = Vec2::new(10.0, 5.0);
        let pin = cam(0.0).generate_ray(p, || Vec2::ZERO, 0.0);
        let focus_point = pin.at(5.0 / -pin.d.z);
        for u in [Vec2::new(0.1, 0.9), Vec2::new(0.7, 0.2)] {
            let r = c.generate_ray(p, || u, 0.0);
            let t = (focus_point.z - r.o.z) / r.d.z;
            assert!((r.at(t) - focus_point).length() < 1e-4);
        }
    }
}
