//! The camera, the render settings and the animation frames.

use super::{Builder, MAX_TIME_STEPS};
use crate::camera::{Camera, LookAt};
use crate::motion::Animation;
use crate::scene::desc::{self, CameraDesc};
use crate::scene::error::SceneError;
use crate::scene::RenderSettings;
use glam::Vec3;

impl Builder<'_> {
    pub(super) fn camera(
        &mut self,
        c: &CameraDesc,
        settings: &RenderSettings,
    ) -> Result<Camera, SceneError> {
        let up = c.up.map_or(Vec3::Y, |u| Vec3::from(u.0));
        let base = LookAt {
            from: Vec3::from(c.look_from.0),
            at: Vec3::from(c.look_at.0),
            up,
        };
        let bad_pose = "camera: look_from and look_at must differ, and up must not be parallel to the view direction";
        let poses = match &c.motion {
            Some(m) if m.get_ref().is_empty() || m.get_ref().len() > MAX_TIME_STEPS => {
                return Err(self.err(
                    m.span(),
                    format!("camera motion needs 1 to {MAX_TIME_STEPS} keys"),
                ));
            }
            Some(m) => m
                .get_ref()
                .iter()
                .map(|k| {
                    LookAt {
                        from: Vec3::from(k.look_from.0),
                        at: Vec3::from(k.look_at.0),
                        up: k.up.map_or(up, |u| Vec3::from(u.0)),
                    }
                    .to_trs()
                    .ok_or_else(|| self.err(m.span(), bad_pose))
                })
                .collect::<Result<Vec<_>, _>>()?,
            None => vec![base
                .to_trs()
                .ok_or_else(|| SceneError::invalid(self.path, bad_pose))?],
        };
        let fov = match &c.fov {
            Some(f) if !(*f.get_ref() > 0.0 && *f.get_ref() < 180.0) => {
                return Err(self.err(f.span(), "fov must be in (0, 180) degrees"));
            }
            Some(f) => *f.get_ref(),
            None => 40.0,
        };
        let shutter = self.time_interval(&c.shutter, "shutter must be [open, close]")?;
        let lens_radius = c.lens_radius.map_or(0.0, |r| r.0);
        if lens_radius > 0.0 {
            self.features.insert("thin lens".into());
        }
        let focus = c
            .focus_distance
            .map_or((base.at - base.from).length(), |f| f.0);
        Ok(Camera::new(
            poses,
            fov,
            (settings.width, settings.height),
            lens_radius,
            focus,
            shutter,
        ))
    }
}

/// The render settings of a `[render]` table, defaults filled in.
pub(super) fn settings(r: &desc::RenderDesc) -> RenderSettings {
    let d = RenderSettings::default();
    let (width, height) = r.resolution.as_ref().map_or((d.width, d.height), |r| {
        (r.get_ref()[0].0, r.get_ref()[1].0)
    });
    RenderSettings {
        width,
        height,
        spp: r.spp.map_or(d.spp, |s| s.0),
        max_depth: r.max_depth.map_or(d.max_depth, |m| m.0),
        seed: r.seed.unwrap_or(d.seed),
        integrator: r.integrator.unwrap_or(d.integrator),
        sampler: r.sampler.unwrap_or(d.sampler),
        roulette: r.roulette.unwrap_or(d.roulette),
        roulette_depth: r.roulette_depth.unwrap_or(d.roulette_depth),
        exposure: r.exposure.map_or(d.exposure, |e| e.0),
        texture_filter: r.texture_filter.as_ref().map_or(d.texture_filter, |f| f.0),
        light_choice: r.light_choice.as_ref().map_or(d.light_choice, |c| c.0),
    }
}

impl Builder<'_> {
    /// The `[animation]` table, validated: a shutter angle in [0, 360], and no camera
    /// `shutter` beside it (each frame's shutter comes from the angle).
    pub(super) fn animation(
        &self,
        a: Option<&desc::AnimationDesc>,
        camera: &desc::CameraDesc,
    ) -> Result<Option<Animation>, SceneError> {
        let Some(a) = a else { return Ok(None) };
        if let Some(s) = &camera.shutter {
            return Err(self.err(
                s.span(),
                "with [animation], each frame's shutter comes from shutter_angle: remove camera.shutter",
            ));
        }
        let shutter_angle = match &a.shutter_angle {
            Some(s) if !(0.0..=360.0).contains(s.get_ref()) => {
                return Err(self.err(
                    s.span(),
                    format!(
                        "shutter_angle must be in [0, 360] degrees; got {}",
                        s.get_ref()
                    ),
                ));
            }
            Some(s) => *s.get_ref(),
            None => 180.0,
        };
        Ok(Some(Animation {
            frames: a.frames.0,
            fps: a.fps.map_or(24.0, |f| f.0),
            shutter_angle,
        }))
    }
}
