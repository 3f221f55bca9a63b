//! The path engine: one path at a time, each ray traced as soon as it is made.

use super::{
    emission, escaped, next_event, resolve_shadow, scatter, within_depth, PathState, RayCounts,
    SceneFeatures, Vertex,
};
use crate::accel::Accel;
use crate::bsdf::Bsdf;
use crate::camera::Camera;
use crate::engine::{Engine, SampleResult, Tile, TileSamples};
use crate::geometry::Ray;
use crate::sampler::{CameraSamples, PixelSampler};
use crate::scene::Scene;
use glam::Vec2;

/// Traces one path per camera sample, depth first.
#[derive(Clone, Copy, Debug, Default)]
pub struct PathEngine;

/// The camera ray of sample `sampler` of pixel `(x, y)`.
#[inline]
pub fn camera_ray(camera: &Camera, x: u32, y: u32, sampler: &mut PixelSampler) -> Ray {
    camera_ray_of(camera, x, y, &sampler.camera(camera.has_lens()))
}

/// The camera ray of pixel `(x, y)` for the camera numbers `u` (drawn per sample by
/// [`PixelSampler::camera`] or across samples by [`crate::sampler::CameraBatch`]).
#[inline(always)]
pub fn camera_ray_of(camera: &Camera, x: u32, y: u32, u: &CameraSamples) -> Ray {
    let p_film = Vec2::new(x as f32, y as f32) + u.film;
    camera.generate_ray(p_film, || u.lens, camera.time(u.time))
}

/// The path of camera ray `ray`, whose cone spreads by `cone_spread`
/// ([`SceneFeatures::cone_spread`]): its radiance estimate and how it ended.
#[inline]
pub fn radiance<A: Accel>(
    scene: &Scene,
    accel: &A,
    ray: Ray,
    cone_spread: f32,
    sampler: &mut PixelSampler,
    counts: &mut RayCounts,
) -> PathState {
    let mut state = PathState::new(ray, cone_spread);
    loop {
        counts.intersect += 1;
        let Some(hit) = accel.intersect(&state.ray, f32::INFINITY) else {
            escaped(scene, &mut state);
            break;
        };
        // The path engine is the reference: always the enum, any material.
        let v = Vertex::<Bsdf>::new(scene, &state, &hit);
        emission(scene, &mut state, &v);
        if !within_depth(scene, &state) {
            break;
        }
        let u = sampler.vertex(state.vertex());
        if let Some(q) = next_event(scene, &state, &v, &u) {
            resolve_shadow(accel, &mut state, &q, counts);
        }
        if !scatter(scene, &mut state, &v, &u) {
            break;
        }
    }
    state
}

/// Camera sample `index` of pixel `(x, y)` of a scene with `features`, traced to its end.
#[inline]
pub fn sample_pixel<A: Accel>(
    scene: &Scene,
    accel: &A,
    features: &SceneFeatures,
    (x, y, index): (u32, u32, u32),
    counts: &mut RayCounts,
) -> PathState {
    let s = &scene.settings;
    let mut sampler = PixelSampler::new(s.sampler, s.seed, (x, y), index, s.spp);
    let ray = camera_ray(&scene.camera, x, y, &mut sampler);
    radiance(
        scene,
        accel,
        ray,
        features.cone_spread,
        &mut sampler,
        counts,
    )
}

impl Engine for PathEngine {
    /// A path's state is on the stack.
    type Scratch = ();

    fn render_tile<A: Accel>(
        &self,
        scene: &Scene,
        accel: &A,
        tile: &Tile,
        out: &mut TileSamples,
        _: &mut (),
    ) {
        let features = SceneFeatures::of(scene);
        for y in tile.y0..tile.y1 {
            for x in tile.x0..tile.x1 {
                for index in out.samples() {
                    let path = sample_pixel(scene, accel, &features, (x, y, index), &mut out.rays);
                    out.add(x, y, SampleResult::of(&path));
                }
            }
        }
    }
}

impl SampleResult {
    /// The result of a finished path.
    pub fn of(path: &PathState) -> SampleResult {
        match path.fault {
            Some(f) => SampleResult::Fault(f),
            None => SampleResult::Value(path.l),
        }
    }
}
