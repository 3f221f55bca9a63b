//! The path tracer's estimator, as steps over a small path state: emission where a path
//! lands, next-event estimation, BSDF sampling, Russian roulette and termination. Every
//! engine (one path at a time, or many at once) runs these same steps, so they share one
//! estimator; an engine only decides how paths are scheduled and rays traced.
//!
//! # The estimator
//! BSDF sampling, next-event estimation (NEE), or both combined with multiple importance
//! sampling (power heuristic). Emission is counted exactly once per path: on camera rays
//! and after delta bounces always; elsewhere by BSDF sampling only (`bsdf`), by light
//! sampling only (`nee`), or by both with MIS weights (`mis`). `max_depth` counts path
//! segments, the camera ray included (Mitsuba's convention): light sampling at a vertex
//! is only done if its shadow segment is within the limit.
//!
//! # Ray cones
//! For MIP-mapped textures every path carries a ray cone (Akenine-Möller et al., "Texture
//! Level of Detail Strategies for Real-Time Ray Tracing", Ray Tracing Gems, 2019, ch. 20):
//! it starts at the camera with width 0 and the pixel's spread angle
//! ([`Camera::pixel_spread`](crate::camera::Camera::pixel_spread)), widens linearly with
//! distance, and keeps its spread through bounces (surface curvature and roughness are
//! ignored, which under-estimates the footprint after rough bounces: closer to bilinear).
//! At a hit, its width over `|cos|` (the footprint's elongation) and over the surface's
//! length per unit of texture coordinate (`sqrt|∂p/∂u × ∂p/∂v|`) is the footprint in
//! texture coordinates that textures turn into a level. With `texture_filter =
//! "bilinear"` the spread is 0 and every lookup is bilinear. The cone uses no random
//! numbers.
//!
//! Random numbers come from fixed dimensions ([`crate::sample_dims`]). Directions are
//! world space unless named `_local` (shading frame, `z` = shading normal); pdfs are
//! solid-angle densities.

mod features;
mod lanes;
mod path;
mod wavefront;

pub use features::SceneFeatures;
pub use lanes::{LaneScene, LANES};

pub use path::{camera_ray, camera_ray_of, radiance, sample_pixel, PathEngine};
pub use wavefront::{kernel_isa, LaneKernel, VertexNumbers, WavefrontEngine, WavefrontScratch};

use crate::accel::Accel;
use crate::bsdf::{Bsdf, ScatteringModel};
pub use crate::engine::{PathFault, RayCounts};
use crate::geometry::{Hit, Ray};
use crate::interaction::Interaction;
use crate::light::LightPoint;
use crate::material::MaterialModel;
use crate::math::{power_heuristic, Frame, Rgb};
use crate::sampler::VertexSamples;
use crate::scene::{IntegratorKind, RouletteKind, Scene};
use crate::spawn::SurfacePoint;
use crate::texture::footprint;
use glam::Vec3;

/// Survival probability cap of throughput-driven roulette: below 1 so that paths between
/// perfect mirrors still end.
pub const ROULETTE_MAX_SURVIVAL: f32 = 0.95;

/// The state one path carries from vertex to vertex.
#[derive(Clone, Copy, Debug)]
pub struct PathState {
    /// The ray to trace next.
    pub ray: Ray,
    /// Radiance gathered so far.
    pub l: Rgb,
    /// Throughput: the path's weight so far.
    pub beta: Rgb,
    /// Segments traced so far, the next ray's included (1 for the camera ray).
    pub segment: u32,
    /// Whether the last bounce was a delta lobe (emission found next counts fully).
    pub prev_specular: bool,
    /// Solid-angle pdf of the last bounce's direction (for MIS of emission found next).
    pub prev_pdf: f32,
    /// The vertex the ray leaves from (None for the camera ray), its normal on the side
    /// the path arrived there from (`Vertex::ng_side`: the side that vertex's light
    /// sampling lit, which the environment's pdf for MIS reads).
    pub prev_sp: Option<SurfacePoint>,
    /// Set when the path ended abnormally.
    pub fault: Option<PathFault>,
    /// Width of the ray cone at the ray's origin (world units; 0 at the camera).
    pub cone_width: f32,
    /// Spread angle of the ray cone in radians (0: no MIP-mapping).
    pub cone_spread: f32,
}

impl PathState {
    /// A path starting with camera ray `ray` whose cone has spread angle `cone_spread`
    /// (radians, see [`SceneFeatures::cone_spread`]).
    pub fn new(ray: Ray, cone_spread: f32) -> PathState {
        PathState {
            ray,
            l: Rgb::ZERO,
            beta: Rgb::ONE,
            segment: 1,
            prev_specular: true,
            prev_pdf: 0.0,
            prev_sp: None,
            fault: None,
            cone_width: 0.0,
            cone_spread,
        }
    }

    /// The path vertex index of the surface the current ray lands on (0: the camera
    /// ray's), for [`crate::sample_dims::vertex`].
    pub fn vertex(&self) -> u32 {
        self.segment - 1
    }
}

/// A surface point prepared for shading: the BSDF (the [`Bsdf`] enum, or one kind alone
/// for a scene of that kind only: [`SceneFeatures`]), its frame, and the side the path
/// arrives from.
pub struct Vertex<B = Bsdf> {
    /// The reconstructed hit.
    pub it: Interaction,
    /// The BSDF there.
    pub bsdf: B,
    /// Shading frame (z = the shading normal on the side shaded).
    pub frame: Frame,
    /// Unit direction to the previous vertex.
    pub wo: Vec3,
    /// Direction to the previous vertex, shading frame.
    pub wo_local: Vec3,
    /// Geometric normal on the side shaded.
    pub ng_side: Vec3,
    /// `wo · ng_side`.
    pub wo_ng: f32,
    /// Width of the path's ray cone here (world units).
    pub cone_width: f32,
}

impl<B: MaterialModel> Vertex<B> {
    /// Prepares `hit` of the ray of `state` for shading, with the path's ray cone
    /// carried to the hit.
    #[inline(always)]
    pub fn new(scene: &Scene, state: &PathState, hit: &Hit) -> Vertex<B> {
        let ray = &state.ray;
        let mut it = scene.interaction(ray, hit);
        let wo = -ray.d.normalize();
        let mut cone_width = 0.0;
        if state.cone_spread > 0.0 {
            cone_width = state.cone_width + state.cone_spread * hit.t * ray.d.length();
            it.uv_footprint = footprint(cone_width, wo.dot(it.sp.n), it.dpdu, it.dpdv);
        }
        let bsdf: B = scene.bsdf_as(&it);
        let (ng_side, ns) = bsdf.facing(it.sp.n, it.ns, wo);
        let frame = Frame::from_normal(ns);
        Vertex {
            it,
            bsdf,
            frame,
            wo,
            wo_local: frame.to_local(wo),
            ng_side,
            wo_ng: wo.dot(ng_side),
            cone_width,
        }
    }
}

impl<B> Vertex<B> {
    /// Whether `wi` leaves on the geometric side its lobe (transmission or not) says:
    /// this keeps shading normals from leaking light through surfaces.
    #[inline(always)]
    pub fn valid(&self, wi: Vec3, transmission: bool) -> bool {
        let wi_ng = wi.dot(self.ng_side);
        if transmission {
            wi_ng * self.wo_ng < 0.0
        } else {
            wi_ng * self.wo_ng > 0.0
        }
    }
}

/// A shadow ray whose unoccluded contribution is known in advance (NEE), so that an
/// engine may trace it whenever it likes.
#[derive(Clone, Copy, Debug)]
pub struct ShadowQuery {
    /// The shadow ray.
    pub ray: Ray,
    /// Its extent.
    pub t_max: f32,
    /// Radiance added to the path if nothing blocks the ray.
    pub contribution: Rgb,
}

/// Step: the path escaped the scene; adds the environment's radiance.
#[inline]
pub fn escaped(scene: &Scene, state: &mut PathState) {
    // Most scenes have no environment: nothing to compute for their escaped rays.
    if scene.lights.environment().is_none() {
        return;
    }
    let dir = state.ray.d.normalize();
    let le = scene.lights.environment_radiance(dir);
    if le == Rgb::ZERO {
        return;
    }
    let w = match scene.settings.integrator {
        _ if state.prev_specular => 1.0,
        IntegratorKind::Bsdf => 1.0,
        IntegratorKind::Nee => 0.0,
        IntegratorKind::Mis => match &state.prev_sp {
            Some(from) => power_heuristic(
                1.0,
                state.prev_pdf,
                1.0,
                scene.lights.pdf_environment(from, dir),
            ),
            None => 1.0,
        },
    };
    state.l += state.beta * le * w;
}

/// Step: emission of the surface the path landed on, weighted against light sampling.
#[inline(always)]
pub fn emission<B>(scene: &Scene, state: &mut PathState, v: &Vertex<B>) {
    let le = scene.emitted(&v.it, v.wo);
    if le == Rgb::ZERO {
        return;
    }
    let w = match (scene.settings.integrator, &state.prev_sp) {
        _ if state.prev_specular => 1.0,
        (IntegratorKind::Bsdf, _) => 1.0,
        (IntegratorKind::Nee, _) => 0.0,
        (IntegratorKind::Mis, Some(from)) => {
            power_heuristic(1.0, state.prev_pdf, 1.0, scene.light_pdf(from, &v.it))
        }
        (IntegratorKind::Mis, None) => 1.0,
    };
    state.l += state.beta * le * w;
}

/// Whether the path may go on past the surface it landed on.
#[inline]
pub fn within_depth(scene: &Scene, state: &PathState) -> bool {
    state.segment < scene.settings.max_depth
}

/// Step: next-event estimation with the vertex's numbers `u` (drawn by
/// [`crate::sampler::PixelSampler::vertex`] for [`PathState::vertex`], or for many paths at once by
/// [`crate::sampler::VertexBatch`]). Samples a light and returns the shadow ray that decides
/// whether its contribution counts (None when there is nothing to test).
#[inline(always)]
pub fn next_event<B: ScatteringModel>(
    scene: &Scene,
    state: &PathState,
    v: &Vertex<B>,
    u: &VertexSamples,
) -> Option<ShadowQuery> {
    let u_light = u.light_point;
    let mode = scene.settings.integrator;
    if mode == IntegratorKind::Bsdf || v.bsdf.is_specular() {
        return None;
    }
    let ls = scene
        .lights
        .sample(&scene.geometry, &v.it, v.ng_side, u_light)?;
    let wi_local = v.frame.to_local(ls.wi);
    let f = v.bsdf.eval(v.wo_local, wi_local);
    // Only a transmissive BSDF may light a point from the other side.
    let transmission = v.bsdf.has_transmission() && ls.wi.dot(v.ng_side) * v.wo_ng < 0.0;
    if f == Rgb::ZERO || !v.valid(ls.wi, transmission) {
        return None;
    }
    let (ray, t_max) = match ls.point {
        LightPoint::Surface(p) => v.it.sp.spawn_ray_to(&p, v.it.time),
        LightPoint::Infinite => v.it.sp.spawn_ray_to_infinity(ls.wi, v.it.time),
    };
    let w = if mode == IntegratorKind::Mis {
        power_heuristic(1.0, ls.pdf, 1.0, v.bsdf.pdf(v.wo_local, wi_local))
    } else {
        1.0
    };
    Some(ShadowQuery {
        ray,
        t_max,
        contribution: state.beta * f * ls.le * (wi_local.z.abs() * w / ls.pdf),
    })
}

/// Step: BSDF sampling and Russian roulette with the vertex's numbers `u` (the same as
/// [`next_event`]'s). Extends the path by one segment (its next
/// ray in `state.ray`) and returns true, or returns false when the path ends.
#[inline(always)]
pub fn scatter<B: ScatteringModel>(
    scene: &Scene,
    state: &mut PathState,
    v: &Vertex<B>,
    u: &VertexSamples,
) -> bool {
    let (u_rr, u_bsdf, u_lobe) = (u.roulette, u.bsdf_direction, u.bsdf_lobe);
    let Some(bs) = v.bsdf.sample(v.wo_local, u_lobe, u_bsdf) else {
        return false;
    };
    let wi = v.frame.from_local(bs.wi);
    if !v.valid(wi, bs.transmission) {
        return false;
    }
    state.beta *= bs.weight();
    if !state.beta.is_finite() {
        state.fault = Some(PathFault::NonFiniteThroughput);
        return false;
    }
    if state.beta == Rgb::ZERO {
        return false;
    }
    state.prev_specular = bs.specular;
    state.prev_pdf = bs.pdf;
    state.prev_sp = Some(SurfacePoint {
        n: v.ng_side,
        ..v.it.sp
    });
    state.cone_width = v.cone_width;
    state.segment += 1;
    if !roulette(scene, state, u_rr) {
        return false;
    }
    state.ray = v.it.spawn_ray(wi);
    true
}

/// Step: Russian roulette once the path is past `roulette_depth` segments; false ends
/// the path, true keeps it (with its throughput raised to stay unbiased).
#[inline(always)]
pub fn roulette(scene: &Scene, state: &mut PathState, u: f32) -> bool {
    let q = survival(&scene.settings, state.segment, state.beta);
    if q < 1.0 {
        if u >= q {
            return false;
        }
        state.beta /= q;
    }
    true
}

/// The probability that Russian roulette lets a path with `segment` segments and
/// throughput `beta` go on (1 or more: no roulette).
#[inline(always)]
pub fn survival(s: &crate::scene::RenderSettings, segment: u32, beta: Rgb) -> f32 {
    RouletteRule::of(s).survival(segment, beta)
}

/// The scene's roulette settings in a form without a switch, so that
/// [`RouletteRule::survival`] runs across SIMD lanes with the scalar result.
#[derive(Clone, Copy, Debug)]
pub struct RouletteRule {
    /// Segments before roulette starts.
    depth: u32,
    /// Survival driven by the throughput (else `fixed`).
    throughput: bool,
    /// The fixed survival probability (1 with roulette off).
    fixed: f32,
}

impl RouletteRule {
    /// The rule of render settings `s`.
    #[inline(always)]
    pub fn of(s: &crate::scene::RenderSettings) -> RouletteRule {
        let (throughput, fixed) = match s.roulette {
            RouletteKind::Off => (false, 1.0),
            RouletteKind::Fixed(p) => (false, p),
            RouletteKind::Throughput => (true, 1.0),
        };
        RouletteRule {
            depth: s.roulette_depth,
            throughput,
            fixed,
        }
    }

    /// Whether roulette can end a path with `segment` segments ([`RouletteRule::survival`]
    /// below 1 for some throughput): where it cannot, its number is not read.
    #[inline(always)]
    pub fn may_end(&self, segment: u32) -> bool {
        segment > self.depth && (self.throughput || self.fixed < 1.0)
    }

    /// The survival probability of a path with `segment` segments and throughput `beta`.
    #[inline(always)]
    pub fn survival(&self, segment: u32, beta: Rgb) -> f32 {
        let q = if self.throughput {
            beta.max_element().min(ROULETTE_MAX_SURVIVAL)
        } else {
            self.fixed
        };
        if segment <= self.depth {
            1.0
        } else {
            q
        }
    }
}

/// Traces a [`ShadowQuery`] and adds its contribution when unoccluded.
#[inline]
pub fn resolve_shadow<A: Accel>(
    accel: &A,
    state: &mut PathState,
    q: &ShadowQuery,
    counts: &mut RayCounts,
) {
    counts.shadow += 1;
    if !accel.occluded(&q.ray, q.t_max) {
        state.l += q.contribution;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{RenderSettings, RouletteKind};

    /// `may_end` is true exactly where some throughput survives with probability below 1,
    /// for every policy and segment count around the roulette depth.
    #[test]
    fn roulette_may_end_a_path_exactly_where_survival_can_be_below_one() {
        let throughputs = [0.0, 1e-3, 0.5, 0.95, 1.0, 7.0].map(Rgb::splat);
        for kind in [
            RouletteKind::Off,
            RouletteKind::Fixed(0.6),
            RouletteKind::Fixed(1.0),
            RouletteKind::Throughput,
        ] {
            for depth in [0, 1, 4] {
                let s = RenderSettings {
                    roulette: kind,
                    roulette_depth: depth,
                    ..RenderSettings::default()
                };
                let rule = RouletteRule::of(&s);
                for segment in 0..8 {
                    let below = throughputs.iter().any(|&b| rule.survival(segment, b) < 1.0);
                    assert_eq!(
                        rule.may_end(segment),
                        below,
                        "{kind:?}, depth {depth}, segment {segment}"
                    );
                }
            }
        }
    }
}
