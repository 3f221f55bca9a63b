//! The render loop: passes of samples over all pixels, each pass parallel over tiles.
//!
//! Determinism: a pixel sample depends only on (seed, pixel, sample index, dimension), and
//! each pixel's sums are exact ([`crate::film`]) and extended in sample order by one
//! thread, so the image is identical for any thread count, tile order, division into
//! passes, and division into pieces ([`RenderJob`]: sample ranges, crop windows, resumed
//! checkpoints, merged by [`crate::farm`]).
//!
//! The scheduler is generic over the [`Engine`] that renders a tile's samples, and over
//! the accelerator; engines share the estimator ([`crate::integrator`]).
//!
//! A render stops at a pass boundary: when all samples are done, when the time limit is
//! reached, or when the cancel flag is raised (Ctrl-C), and the film holds exactly
//! `film.spp()` samples in every pixel.

use crate::accel::Accel;
use crate::engine::{Discards, Engine, Tile, TileSamples};
use crate::film::Film;
use crate::integrator::{PathEngine, RayCounts, WavefrontEngine};
use crate::scene::Scene;
use rayon::prelude::*;
use std::ops::Range;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// Tile edge in pixels: small enough that the last tiles of a pass do not leave a core
/// idle for long (tiles are also handed out costliest first, by the previous pass's
/// times), large enough to amortise scheduling.
pub const TILE_SIZE: u32 = 16;

/// How a render is driven.
#[derive(Default)]
pub struct RenderControl<'a> {
    /// Stop after the pass during which this much time has passed (and render as many
    /// samples as fit, up to the scene's spp, which may be set very high).
    pub time_limit: Option<Duration>,
    /// Raised (e.g. by a Ctrl-C handler) to stop after the current pass.
    pub cancel: Option<&'a AtomicBool>,
    /// Called after each tile with (samples done, samples planned); must be cheap.
    pub progress: Option<&'a (dyn Fn(u64, u64) + Sync)>,
    /// Called after each whole pass with the film so far (e.g. to write a checkpoint).
    pub after_pass: Option<&'a (dyn Fn(&Film) + Sync)>,
}

/// Which samples of which pixels a render takes: a piece of a larger render.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RenderJob {
    /// Sample indices to take in every pixel of `window`.
    pub samples: Range<u32>,
    /// The pixels to render (inside the image).
    pub window: Tile,
}

impl RenderJob {
    /// Samples `0..scene.settings.spp` of every pixel: a whole render.
    pub fn whole(scene: &Scene) -> RenderJob {
        let s = &scene.settings;
        RenderJob::whole_of((s.width, s.height), s.spp)
    }

    /// Samples `0..spp` of every pixel of an image of `width` × `height`.
    pub fn whole_of((width, height): (u32, u32), spp: u32) -> RenderJob {
        RenderJob {
            samples: 0..spp,
            window: Tile::full(width, height),
        }
    }
}

/// What a render did.
#[derive(Clone, Debug, Default)]
pub struct RenderStats {
    /// Wall time of the sampling loop.
    pub time: Duration,
    /// When the first tile (hence the first pixel) was finished, from the loop's start.
    pub first_tile: Duration,
    /// Rays traced.
    pub rays: RayCounts,
    /// Camera samples taken (pixels × spp).
    pub samples: u64,
    /// Samples discarded (NaN, infinite or negative values, broken paths): the sum of
    /// `discards`.
    pub discarded: u64,
    /// Why samples were discarded.
    pub discards: Discards,
    /// Passes run.
    pub passes: u32,
    /// Whether the render stopped early (time limit or cancel).
    pub stopped_early: bool,
    /// Time spent rendering tiles, summed over threads.
    pub busy: Duration,
    /// Threads of the pool the render ran on.
    pub threads: usize,
}

impl RenderStats {
    /// All rays per second.
    pub fn rays_per_second(&self) -> f64 {
        (self.rays.intersect + self.rays.shadow) as f64 / self.time.as_secs_f64().max(1e-9)
    }

    /// Camera samples per second.
    pub fn samples_per_second(&self) -> f64 {
        self.samples as f64 / self.time.as_secs_f64().max(1e-9)
    }

    /// The fraction of the threads' wall time spent rendering tiles: what is left is
    /// waiting at pass ends for the last tile, merging passes and scheduling. Unlike a
    /// thread-scaling ratio, it does not depend on how fast the machine ran at the time.
    pub fn utilisation(&self) -> f64 {
        self.busy.as_secs_f64() / (self.time.as_secs_f64() * self.threads.max(1) as f64).max(1e-9)
    }
}

impl Film {
    /// Replaces the sums of `tile`'s pixels by the pass's.
    fn set_tile(&mut self, tile: &Tile, samples: &TileSamples) {
        let w = self.resolution().0;
        let mut k = 0;
        for y in tile.y0..tile.y1 {
            for x in tile.x0..tile.x1 {
                let p = (y * w + x) as usize;
                self.sum[p] = samples.sum[k];
                self.sum_sq[p] = samples.sum_sq[k];
                k += 1;
            }
        }
    }
}

struct TileResult {
    samples: TileSamples,
    busy: Duration,
}

fn render_tile<A: Accel, E: Engine>(
    scene: &Scene,
    accel: &A,
    engine: &E,
    film: &Film,
    tile: &Tile,
    samples: Range<u32>,
    scratch: &mut E::Scratch,
) -> TileResult {
    let start = Instant::now();
    let mut out = TileSamples::new(film, *tile, samples);
    engine.render_tile(scene, accel, tile, &mut out, scratch);
    TileResult {
        samples: out,
        busy: start.elapsed(),
    }
}

/// What every tile of a pass shares.
struct Pass<'a, A, E> {
    scene: &'a Scene,
    accel: &'a A,
    engine: &'a E,
    film: &'a Film,
    tiles: &'a [Tile],
    control: &'a RenderControl<'a>,
    /// Samples done so far (for progress).
    done: &'a AtomicU64,
    planned: u64,
    first_tile: &'a std::sync::OnceLock<Duration>,
    start: Instant,
}

/// Renders samples `samples` of every tile on `threads` workers. Tiles are handed out
/// from one queue in `order`: the previous pass's costliest first
/// (longest-processing-time-first), so that a pass ends on cheap tiles and no core waits
/// long for another's last tile. One atomic add per tile, none per sample.
fn run_pass<A: Accel, E: Engine>(
    pass: &Pass<A, E>,
    order: &[usize],
    samples: Range<u32>,
    threads: usize,
) -> Vec<(usize, TileResult)> {
    let next = AtomicUsize::new(0);
    let finished: Vec<Vec<(usize, TileResult)>> = (0..threads)
        .into_par_iter()
        .map(|_| {
            let mut mine = Vec::new();
            let mut scratch = E::Scratch::default();
            while let Some(&i) = order.get(next.fetch_add(1, Ordering::Relaxed)) {
                let t = &pass.tiles[i];
                let r = render_tile(
                    pass.scene,
                    pass.accel,
                    pass.engine,
                    pass.film,
                    t,
                    samples.clone(),
                    &mut scratch,
                );
                pass.first_tile.get_or_init(|| pass.start.elapsed());
                let n = t.pixels() as u64 * samples.len() as u64;
                let d = pass.done.fetch_add(n, Ordering::Relaxed);
                if let Some(p) = pass.control.progress {
                    p(d, pass.planned);
                }
                mine.push((i, r));
            }
            mine
        })
        .collect();
    finished.into_iter().flatten().collect()
}

/// The tiles of `window`, on the image's grid of [`TILE_SIZE`] (a crop's tiles are the
/// whole render's tiles, cut to the crop).
fn tiles(window: &Tile) -> Vec<Tile> {
    let mut t = Vec::new();
    let grid = |a: u32| a / TILE_SIZE * TILE_SIZE;
    for y0 in (grid(window.y0)..window.y1).step_by(TILE_SIZE as usize) {
        for x0 in (grid(window.x0)..window.x1).step_by(TILE_SIZE as usize) {
            let cell = Tile {
                x0,
                y0,
                x1: x0 + TILE_SIZE,
                y1: y0 + TILE_SIZE,
            };
            t.extend(cell.intersect(window));
        }
    }
    t
}

/// Renders `scene.settings.spp` samples per pixel (fewer if stopped early) on the current
/// rayon pool, with the path engine.
pub fn render<A: Accel>(scene: &Scene, accel: &A, control: &RenderControl) -> (Film, RenderStats) {
    render_with(scene, accel, &PathEngine, control)
}

/// The engines, as the command line names them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum EngineKind {
    /// One path at a time ([`PathEngine`]).
    Path,
    /// Batches of paths, rays traced in packets ([`WavefrontEngine`], default batch): the
    /// default, as it measured faster on four of the five benchmark scenes (README,
    /// "The two engines"); both make the same image.
    #[default]
    Wavefront,
    /// The wavefront engine with its lane kernel off: every path shaded on its own, as
    /// the hits the lane kernel does not cover are ([`crate::integrator::LaneScene`]:
    /// those through instances). For measuring what the lanes buy; the same image.
    WavefrontPerPath,
}

crate::names::named_enum!(EngineKind, "engine", {
    Path => "path",
    Wavefront => "wavefront",
    WavefrontPerPath => "wavefront-per-path",
});

impl EngineKind {
    /// Bytes of per-thread state the engine keeps beside the film (0 for the path
    /// engine, whose state is on the stack).
    pub fn state_bytes(self) -> usize {
        match self {
            EngineKind::Path => 0,
            EngineKind::Wavefront | EngineKind::WavefrontPerPath => {
                WavefrontEngine::default().state_bytes()
            }
        }
    }
}

/// [`render`] with the engine `kind`.
pub fn render_kind<A: Accel>(
    scene: &Scene,
    accel: &A,
    kind: EngineKind,
    control: &RenderControl,
) -> (Film, RenderStats) {
    let job = RenderJob::whole(scene);
    let (w, h) = (scene.settings.width, scene.settings.height);
    render_job(
        scene,
        accel,
        kind,
        control,
        &job,
        Film::piece(w, h, 0, job.window),
    )
}

/// Renders the rest of `job` with the engine `kind`, continuing `film` (empty, or a
/// checkpoint of the same job: its sample range must start at `job.samples.start` and its
/// window be `job.window`).
pub fn render_job<A: Accel>(
    scene: &Scene,
    accel: &A,
    kind: EngineKind,
    control: &RenderControl,
    job: &RenderJob,
    film: Film,
) -> (Film, RenderStats) {
    match kind {
        EngineKind::Path => continue_with(scene, accel, &PathEngine, control, job, film),
        EngineKind::Wavefront => continue_with(
            scene,
            accel,
            &WavefrontEngine::default(),
            control,
            job,
            film,
        ),
        EngineKind::WavefrontPerPath => continue_with(
            scene,
            accel,
            &WavefrontEngine {
                lanes: crate::integrator::LaneKernel::Off,
                ..WavefrontEngine::default()
            },
            control,
            job,
            film,
        ),
    }
}

/// [`render`] with a chosen engine.
pub fn render_with<A: Accel, E: Engine>(
    scene: &Scene,
    accel: &A,
    engine: &E,
    control: &RenderControl,
) -> (Film, RenderStats) {
    let job = RenderJob::whole(scene);
    let (w, h) = (scene.settings.width, scene.settings.height);
    continue_with(
        scene,
        accel,
        engine,
        control,
        &job,
        Film::piece(w, h, 0, job.window),
    )
}

/// Renders samples `film.samples().end..job.samples.end` of `job.window` into `film`.
fn continue_with<A: Accel, E: Engine>(
    scene: &Scene,
    accel: &A,
    engine: &E,
    control: &RenderControl,
    job: &RenderJob,
    mut film: Film,
) -> (Film, RenderStats) {
    assert!(
        film.samples().start == job.samples.start && film.window() == job.window,
        "the film continued is not of this job"
    );
    let mut stats = RenderStats {
        threads: rayon::current_num_threads(),
        ..RenderStats::default()
    };
    let tiles = tiles(&job.window);
    let mut order: Vec<usize> = (0..tiles.len()).collect();
    let end = job.samples.end;
    let pixels = job.window.pixels() as u64;
    let planned = pixels * (end - film.samples().end.min(end)) as u64;
    let done = AtomicU64::new(0);
    let first_tile = std::sync::OnceLock::new();
    let start = Instant::now();
    let mut pass_spp = 1u32;
    while film.samples().end < end {
        let first = film.samples().end;
        let count = pass_spp.min(end - first);
        let pass_start = Instant::now();
        let finished = run_pass(
            &Pass {
                scene,
                accel,
                engine,
                film: &film,
                tiles: &tiles,
                control,
                done: &done,
                planned,
                first_tile: &first_tile,
                start,
            },
            &order,
            first..first + count,
            stats.threads,
        );
        // The queue hands out every index of `order` once: each tile is merged once.
        let mut cost = vec![Duration::ZERO; tiles.len()];
        for (i, r) in finished {
            cost[i] = r.busy;
            film.set_tile(&tiles[i], &r.samples);
            stats.rays += r.samples.rays;
            stats.discards.add(&r.samples.discards);
            stats.busy += r.busy;
        }
        order.sort_by_key(|&i| std::cmp::Reverse(cost[i]));
        film.add_pass(count);
        stats.passes += 1;
        stats.samples += pixels * count as u64;
        if let Some(f) = control.after_pass {
            f(&film);
        }
        let elapsed = start.elapsed();
        let cancelled = control.cancel.is_some_and(|c| c.load(Ordering::Relaxed));
        let out_of_time = control.time_limit.is_some_and(|l| elapsed >= l);
        if film.samples().end < end && (cancelled || out_of_time) {
            stats.stopped_early = true;
            break;
        }
        // Aim for passes of about half a second (and never past the time limit), so that
        // Ctrl-C and time limits are honoured promptly.
        let per_spp = pass_start.elapsed().as_secs_f64() / count as f64;
        let mut target = 0.5;
        if let Some(l) = control.time_limit {
            target = f64::min(target, (l.saturating_sub(elapsed)).as_secs_f64());
        }
        pass_spp = ((target / per_spp.max(1e-9)) as u32).clamp(1, 1 << 16);
    }
    stats.discarded = stats.discards.total();
    stats.time = start.elapsed();
    stats.first_tile = first_tile.get().copied().unwrap_or(stats.time);
    (film, stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::brute::BruteForce;
    use crate::engine::{PathFault, SampleResult};
    use crate::math::Rgb;
    use crate::scene::load_scene_str;
    use std::path::Path;

    /// What the test engine gives for sample `index` of pixel `(x, y)`: every kind of
    /// discard, and kept values, in a pattern that differs between pixels and samples.
    fn planted(x: u32, y: u32, index: u32) -> SampleResult {
        match (x + 3 * y + 7 * index) % 6 {
            0 => SampleResult::Fault(PathFault::NonFiniteThroughput),
            1 => SampleResult::Value(Rgb::new(0.5, f32::NAN, 0.5)),
            2 => SampleResult::Value(Rgb::new(f32::INFINITY, 0.0, 0.0)),
            3 => SampleResult::Value(Rgb::new(0.25, -1e-3, 0.25)),
            _ => SampleResult::Value(Rgb::splat(1.0 + index as f32)),
        }
    }

    /// Adds [`planted`] samples, whatever the scene.
    struct PlantedEngine;

    impl Engine for PlantedEngine {
        type Scratch = ();

        fn render_tile<A: Accel>(
            &self,
            _: &Scene,
            _: &A,
            tile: &Tile,
            out: &mut TileSamples,
            _: &mut (),
        ) {
            for y in tile.y0..tile.y1 {
                for x in tile.x0..tile.x1 {
                    for index in out.samples() {
                        out.add(x, y, planted(x, y, index));
                    }
                }
            }
        }
    }

    /// Each discarded sample is counted once, under its reason (a faulted path as
    /// `non_finite_throughput`, not as a bad value), in every tile and pass; kept
    /// samples reach the film and discarded ones do not.
    #[test]
    fn discarded_samples_are_counted_by_reason() {
        let mut scene = load_scene_str(
            "version = 1\n[camera]\nlook_from = [0, 0, 5]\nlook_at = [0, 0, 0]\n",
            Path::new("discards.toml"),
        )
        .unwrap();
        // Partial tiles on both edges; several passes.
        let (w, h, spp) = (TILE_SIZE + 5, TILE_SIZE + 3, 9);
        scene.set_resolution(w, h);
        scene.settings.spp = spp;
        let accel = BruteForce::new(&scene.geometry);
        let (film, stats) = render_with(&scene, &accel, &PlantedEngine, &RenderControl::default());
        let mut expected = Discards::default();
        let mut kept = vec![0.0f64; (w * h) as usize];
        for y in 0..h {
            for x in 0..w {
                for index in 0..spp {
                    match (x + 3 * y + 7 * index) % 6 {
                        0 => expected.non_finite_throughput += 1,
                        1 | 2 => expected.non_finite_value += 1,
                        3 => expected.negative_value += 1,
                        _ => kept[(y * w + x) as usize] += 1.0 + index as f64,
                    }
                }
            }
        }
        assert!(expected.non_finite_throughput > 0);
        assert_eq!(stats.discards, expected);
        assert_eq!(stats.discarded, expected.total());
        assert_eq!(stats.samples, (w * h * spp) as u64);
        for (p, (m, k)) in film.mean().iter().zip(&kept).enumerate() {
            let want = (k / spp as f64) as f32;
            assert!(
                m.is_finite() && (m.x - want).abs() <= 1e-6 * want && m.y == m.x && m.z == m.x,
                "pixel {p}: {m:?}, expected {want}"
            );
        }
    }
}
