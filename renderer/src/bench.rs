//! Measuring traversal: the path tracer's own ray mix, recorded from a real render, and
//! the rate at which a backend traces it.
//!
//! Recording runs the integrator on a grid of pixels with a recording wrapper around an
//! accelerator: each sample's first closest-hit query is its camera ray, the others are
//! bounce rays, and occlusion queries are shadow rays. Replaying the same rays on every
//! backend makes the comparison exact: same scene, same rays, same times.

use crate::accel::{Accel, RayBatch};
use crate::geometry::{Hit, Ray};
use crate::integrator::RayCounts;
use crate::integrator::{sample_pixel, SceneFeatures};
use crate::ray_order::coherence_order;
use crate::scene::Scene;
use rayon::prelude::*;
use std::sync::Mutex;
use std::time::Instant;

/// A ray with its `t_max`.
pub type QueryRay = (Ray, f32);

/// The three kinds of ray a path tracer traces.
#[derive(Clone, Debug, Default)]
pub struct RayMix {
    /// Primary rays, in image order (coherent).
    pub camera: Vec<QueryRay>,
    /// Closest-hit rays after a bounce (incoherent).
    pub bounce: Vec<QueryRay>,
    /// Occlusion rays towards lights.
    pub shadow: Vec<QueryRay>,
}

impl RayMix {
    /// A copy with each kind of ray reordered for packet coherence, the order a wavefront
    /// renderer could at best hand to packet traversal: by direction octant, then by the
    /// Morton code of the origin (10 bits per axis within the origins' bounds), then by
    /// that of the unit direction (7 bits per axis: this orders rays from one origin, such
    /// as a pinhole camera's, into bundles). Used to bound what packets can gain: the
    /// sort's own cost is not part of any rate.
    pub fn sorted_for_coherence(&self) -> RayMix {
        RayMix {
            camera: sorted_for_coherence(&self.camera),
            bounce: sorted_for_coherence(&self.bounce),
            shadow: sorted_for_coherence(&self.shadow),
        }
    }
}

fn sorted_for_coherence(rays: &[QueryRay]) -> Vec<QueryRay> {
    let (mut keyed, mut order) = (Vec::new(), Vec::new());
    coherence_order(rays, &mut keyed, &mut order);
    order.iter().map(|&i| rays[i as usize]).collect()
}

#[derive(Default)]
struct Log {
    first: bool,
    mix: RayMix,
}

struct Recorder<'a, A> {
    inner: &'a A,
    log: Mutex<Log>,
}

impl<A: Accel> Accel for Recorder<'_, A> {
    fn intersect(&self, ray: &Ray, t_max: f32) -> Option<Hit> {
        if let Ok(mut log) = self.log.lock() {
            let first = std::mem::replace(&mut log.first, false);
            if first {
                log.mix.camera.push((*ray, t_max));
            } else {
                log.mix.bounce.push((*ray, t_max));
            }
        }
        self.inner.intersect(ray, t_max)
    }

    fn occluded(&self, ray: &Ray, t_max: f32) -> bool {
        if let Ok(mut log) = self.log.lock() {
            log.mix.shadow.push((*ray, t_max));
        }
        self.inner.occluded(ray, t_max)
    }
}

/// Records about `camera_rays` samples' worth of rays from `scene` rendered on `accel`
/// (pixels on a regular grid over the image, one sample each, in scanline order).
pub fn record_ray_mix<A: Accel>(scene: &Scene, accel: &A, camera_rays: usize) -> RayMix {
    let rec = Recorder {
        inner: accel,
        log: Mutex::new(Log::default()),
    };
    let (w, h) = (scene.settings.width, scene.settings.height);
    let pixels = w as usize * h as usize;
    let passes = camera_rays.div_ceil(pixels.max(1)).max(1) as u32;
    let stride = (pixels / camera_rays.max(1)).max(1);
    let mut counts = RayCounts::default();
    let features = SceneFeatures::of(scene);
    for index in 0..passes {
        for p in (0..pixels).step_by(stride) {
            if let Ok(mut log) = rec.log.lock() {
                log.first = true;
            }
            let (x, y) = ((p % w as usize) as u32, (p / w as usize) as u32);
            sample_pixel(scene, &rec, &features, (x, y, index), &mut counts);
        }
    }
    rec.log.into_inner().map(|l| l.mix).unwrap_or_default()
}

/// Which query a batch of rays is timed with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Query {
    /// Closest hit.
    Intersect,
    /// Any hit.
    Occluded,
}

/// Rays per parallel work item of [`trace_rate`].
const CHUNK: usize = 256;

/// Traces `rays` once on the current rayon pool; returns rays per second. Rays are split
/// into chunks of consecutive rays (keeping camera rays coherent within a chunk);
/// `batched` traces each chunk with the backend's batch query (Embree: packets of `BuildOptions::packets`)
/// instead of one ray at a time.
pub fn trace_rate<A: Accel>(accel: &A, rays: &[QueryRay], query: Query, batched: bool) -> f64 {
    // The batched query's input form, made before the clock starts (the wavefront engine
    // makes its batches as its paths go on, not in a pass of its own).
    let batches: Vec<RayBatch> = if batched {
        rays.chunks(CHUNK)
            .map(|chunk| chunk.iter().copied().collect())
            .collect()
    } else {
        Vec::new()
    };
    let start = Instant::now();
    let hits: usize = if batched {
        batches
            .par_iter()
            .map(|batch| match query {
                // Answers on the stack: no allocation inside the timed loop.
                Query::Intersect => {
                    let mut out = [None; CHUNK];
                    let out = &mut out[..batch.len()];
                    accel.intersect_batch(batch, out);
                    out.iter().filter(|h| h.is_some()).count()
                }
                Query::Occluded => {
                    let mut out = [false; CHUNK];
                    let out = &mut out[..batch.len()];
                    accel.occluded_batch(batch, out);
                    out.iter().filter(|&&o| o).count()
                }
            })
            .sum()
    } else {
        rays.par_chunks(CHUNK)
            .map(|chunk| {
                chunk
                    .iter()
                    .filter(|(r, t)| match query {
                        Query::Intersect => accel.intersect(r, *t).is_some(),
                        Query::Occluded => accel.occluded(r, *t),
                    })
                    .count()
            })
            .sum()
    };
    std::hint::black_box(hits);
    rays.len() as f64 / start.elapsed().as_secs_f64().max(1e-9)
}

/// The median of `v` (NaN when empty).
pub fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
