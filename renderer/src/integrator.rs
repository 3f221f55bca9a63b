//! The unidirectional path tracer: BSDF sampling, next-event estimation, or both combined
//! with multiple importance sampling (power heuristic), Russian roulette, and a hard
//! maximum depth.
//!
//! Emission is counted exactly once per path: on camera rays and after delta bounces
//! always; elsewhere by BSDF sampling only (`bsdf`), by light sampling only (`nee`), or by
//! both with MIS weights (`mis`). `max_depth` counts path segments, the camera ray
//! included (Mitsuba's convention): light sampling at a vertex is only done if its shadow
//! segment is within the limit.
//!
//! Sample dimensions: 0–1 film, 2–3 lens, 4 time; bounce `k` uses 8+8k … 8+8k+7:
//! light point (2D), light choice, roulette, BSDF direction (2D), BSDF lobe.

use crate::accel::Accel;
use crate::geometry::Ray;
use crate::light::LightPoint;
use crate::math::{power_heuristic, Frame, Rgb};
use crate::sampler::PixelSampler;
use crate::scene::{IntegratorKind, RouletteKind, Scene};
use glam::Vec3;

/// Survival probability cap of throughput-driven roulette: below 1 so that paths between
/// perfect mirrors still end.
pub const ROULETTE_MAX_SURVIVAL: f32 = 0.95;

/// Rays traced by one thread (kept per tile, summed at the end: no shared counters).
#[derive(Clone, Copy, Debug, Default)]
pub struct RayCounts {
    /// Camera and bounce rays (closest hit).
    pub intersect: u64,
    /// Shadow rays (occlusion).
    pub shadow: u64,
}

impl std::ops::AddAssign for RayCounts {
    fn add_assign(&mut self, o: RayCounts) {
        self.intersect += o.intersect;
        self.shadow += o.shadow;
    }
}

/// First sampler dimension of bounce `k`.
fn bounce_dimension(k: u32) -> u32 {
    8 + 8 * k
}

/// Radiance arriving along the camera ray `ray`.
pub fn radiance<A: Accel>(
    scene: &Scene,
    accel: &A,
    mut ray: Ray,
    sampler: &mut PixelSampler,
    counts: &mut RayCounts,
) -> Rgb {
    let s = &scene.settings;
    let mode = s.integrator;
    let use_nee = mode != IntegratorKind::Bsdf;
    let env = scene.lights.environment.unwrap_or(Rgb::ZERO);
    let time = ray.time;
    let mut l = Rgb::ZERO;
    let mut beta = Rgb::ONE;
    // State of the previous vertex, for MIS on emission found by BSDF sampling.
    let mut prev_specular = true;
    let mut prev_pdf = 0.0f32;
    let mut prev_sp = None;
    let mut segment = 1u32;
    loop {
        counts.intersect += 1;
        let Some(hit) = accel.intersect(&ray, f32::INFINITY) else {
            // --- environment ---
            if env != Rgb::ZERO {
                let w = match mode {
                    _ if prev_specular => 1.0,
                    IntegratorKind::Bsdf => 1.0,
                    IntegratorKind::Nee => 0.0,
                    IntegratorKind::Mis => {
                        power_heuristic(1.0, prev_pdf, 1.0, scene.environment_pdf())
                    }
                };
                l += beta * env * w;
            }
            break;
        };
        let it = scene.interaction(&ray, &hit);
        let wo = -ray.d.normalize();

        // --- emission (MIS) ---
        let le = scene.emitted(&it, wo);
        if le != Rgb::ZERO {
            let w = match (mode, prev_sp) {
                _ if prev_specular => 1.0,
                (IntegratorKind::Bsdf, _) => 1.0,
                (IntegratorKind::Nee, _) => 0.0,
                (IntegratorKind::Mis, Some(from)) => {
                    power_heuristic(1.0, prev_pdf, 1.0, scene.light_pdf(&from, &it, time))
                }
                (IntegratorKind::Mis, None) => 1.0,
            };
            l += beta * le * w;
        }
        if segment >= s.max_depth {
            break;
        }

        let bsdf = scene.bsdf(&it);
        let ng = it.sp.n;
        // Two-sided reflective surfaces are shaded from the side they are seen from.
        let (ng_side, ns) = if !bsdf.has_transmission() && wo.dot(ng) < 0.0 {
            (-ng, -it.ns)
        } else {
            (ng, it.ns)
        };
        let frame = Frame::from_normal(ns);
        let wo_local = frame.to_local(wo);
        let wo_ng = wo.dot(ng_side);
        // A direction is valid when its geometric side agrees with the lobe it came from:
        // this keeps shading normals from leaking light through surfaces.
        let valid = |wi: Vec3, transmission: bool| {
            let wi_ng = wi.dot(ng_side);
            if transmission {
                wi_ng * wo_ng < 0.0
            } else {
                wi_ng * wo_ng > 0.0
            }
        };
        sampler.set_dimension(bounce_dimension(segment - 1));

        // --- next-event estimation ---
        let u_light = sampler.next_2d();
        let u_choice = sampler.next_1d();
        if use_nee && !bsdf.is_specular() {
            if let Some(ls) = scene.sample_light(&it, time, u_choice, u_light) {
                let wi_local = frame.to_local(ls.wi);
                let f = bsdf.eval(wo_local, wi_local);
                // Only a transmissive BSDF may light a point from the other side.
                let transmission = bsdf.has_transmission() && ls.wi.dot(ng_side) * wo_ng < 0.0;
                if f != Rgb::ZERO && valid(ls.wi, transmission) {
                    let (shadow, t_max) = match ls.point {
                        LightPoint::Surface(p) => it.sp.spawn_ray_to(&p, time),
                        LightPoint::Infinite => it.sp.spawn_ray_to_infinity(ls.wi, time),
                    };
                    counts.shadow += 1;
                    if !accel.occluded(&shadow, t_max) {
                        let w = if mode == IntegratorKind::Mis {
                            power_heuristic(1.0, ls.pdf, 1.0, bsdf.pdf(wo_local, wi_local))
                        } else {
                            1.0
                        };
                        l += beta * f * ls.le * (wi_local.z.abs() * w / ls.pdf);
                    }
                }
            }
        }

        // --- Russian roulette ---
        let u_rr = sampler.next_1d();

        // --- BSDF sampling ---
        let u_bsdf = sampler.next_2d();
        let u_lobe = sampler.next_1d();
        let Some(bs) = bsdf.sample(wo_local, u_lobe, u_bsdf) else {
            break;
        };
        let wi = frame.from_local(bs.wi);
        if !valid(wi, bs.transmission) {
            break;
        }
        beta *= bs.weight();
        if !beta.is_finite() || beta == Rgb::ZERO {
            break;
        }
        prev_specular = bs.specular;
        prev_pdf = bs.pdf;
        prev_sp = Some(it.sp);
        segment += 1;

        if segment > s.roulette_depth {
            let q = match s.roulette {
                RouletteKind::Off => 1.0,
                RouletteKind::Fixed(p) => p,
                RouletteKind::Throughput => beta.max_element().min(ROULETTE_MAX_SURVIVAL),
            };
            if q < 1.0 {
                if u_rr >= q {
                    break;
                }
                beta /= q;
            }
        }
        ray = it.sp.spawn_ray(wi, time);
    }
    l
}
