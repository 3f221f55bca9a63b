//! The wavefront engine: many paths of a tile at once, advanced one segment per step, so
//! that each step hands the accelerator a batch of rays (Embree: packets of the CPU's native width, 8 with AVX2 and 16 with AVX-512) instead
//! of one ray at a time.
//!
//! A tile's camera samples are taken in batches of at most [`WavefrontEngine::batch`]
//! paths. Per step, the live paths' rays are traced together, each path is shaded with
//! the same estimator steps as the path engine ([`super`]), the shadow rays of the step
//! are traced together, and paths that ended are dropped from the live list
//! (compaction). Results are added to the film in (pixel, sample) order, and every
//! random number comes from its fixed dimension, so the image is the path engine's
//! wherever the backend's batched queries answer exactly as its single ones.

use super::lanes::{shade_lanes, Chunk, LaneScene};
use super::{
    emission, escaped, next_event, scatter, within_depth, PathState, SceneFeatures, ShadowQuery,
    Vertex,
};
use crate::accel::{Accel, RayBatch};
use crate::bsdf::{Bsdf, Diffuse};
use crate::engine::{Engine, SampleResult, Tile, TileSamples};
use crate::geometry::{Hit, Ray};
use crate::integrator::{camera_ray, camera_ray_of};
use crate::material::MaterialModel;
use crate::math::Rgb;
use crate::sampler::{pixel_seed, CameraBatch, PixelSampler, SamplerKind, VertexBatch};
use crate::scene::Scene;

/// Traces a batch of paths breadth first.
#[derive(Clone, Copy, Debug)]
pub struct WavefrontEngine {
    /// Most paths in flight per thread.
    pub batch: usize,
    /// Whether kernels are specialised on the scene's features ([`SceneFeatures`]); off,
    /// every scene runs the general kernel (for tests and measurements: the image is the
    /// same).
    pub specialise: bool,
    /// Whether the kernels run in the widest instruction set the CPU has
    /// ([`kernel_isa`]); off, in baseline x86-64 code (for tests: the image is the same,
    /// since no arithmetic is reordered or fused).
    pub dispatch: bool,
    /// How each step draws its paths' vertex numbers (the same numbers every way).
    pub vertex_numbers: VertexNumbers,
    /// Where the hits the lane kernel covers ([`LaneScene`]) are shaded by it,
    /// [`super::LANES`] paths at a time in SIMD lanes, rather than path by path (the
    /// same image either way). Only with `specialise`.
    pub lanes: LaneKernel,
}

/// Where the wavefront engine shades with the lane kernel ([`LaneScene`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LaneKernel {
    /// In the AVX-512 and AVX2 kernels, else path by path: LLVM vectorises the lane
    /// loops there (on a Zen 3 with AVX2, 0.78× the Cornell box's per-path render time),
    /// while in the baseline kernel (SSE2, no blends) they stay scalar (README, "The
    /// lane kernel").
    #[default]
    Auto,
    /// Never: every path shaded on its own.
    Off,
    /// In every instruction set (for tests and measurements).
    On,
}

/// How a wavefront batch draws the random numbers of its camera samples and of its live
/// paths' vertices ([`crate::sampler::CameraSamples`], [`crate::sampler::VertexSamples`]);
/// every way gives the same numbers, bit for bit.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum VertexNumbers {
    /// Across paths where that is cheaper: for the independent sampler where the
    /// kernel's instruction set has a SIMD 64-bit multiply (AVX-512), for the Sobol
    /// sampler from AVX2 on; else per path.
    #[default]
    Auto,
    /// Per path, as the path engine draws them.
    PerPath,
    /// Across paths ([`VertexBatch`]), in any instruction set (for tests).
    AcrossPaths,
}

impl Default for WavefrontEngine {
    fn default() -> Self {
        WavefrontEngine {
            batch: Self::DEFAULT_BATCH,
            specialise: true,
            dispatch: true,
            vertex_numbers: VertexNumbers::Auto,
            lanes: LaneKernel::Auto,
        }
    }
}

/// One path in flight: its state and its sampler.
pub(super) struct Lane {
    pub(super) state: PathState,
    pub(super) sampler: PixelSampler,
}

/// The paths a step traces (indices into the batch's [`Lane`]s) and their rays, in the
/// same order: the next step's list is made as the paths go on, so each step's rays are
/// ready for the accelerator's batched query without a pass over the paths.
#[derive(Default)]
pub(super) struct LivePaths {
    pub(super) paths: Vec<u32>,
    /// `rays[j]` is `paths[j]`'s ray (its `state.ray`), unbounded.
    pub(super) rays: RayBatch,
}

impl LivePaths {
    /// Empties the list, with room for `n` paths.
    fn clear_with_room(&mut self, n: usize) {
        self.clear();
        self.paths.reserve(n);
        self.rays.reserve(n);
    }

    fn clear(&mut self) {
        self.paths.clear();
        self.rays.clear();
    }

    /// Path `i` goes on with `ray` (its new `state.ray`).
    #[inline(always)]
    pub(super) fn push(&mut self, i: u32, ray: &Ray) {
        self.paths.push(i);
        self.rays.push(ray, f32::INFINITY);
    }

    fn is_empty(&self) -> bool {
        self.paths.is_empty()
    }
}

/// A step's shadow rays, with the path each is for and what it adds to that path's
/// radiance where nothing blocks it ([`ShadowQuery`], in parts).
#[derive(Default)]
pub(super) struct ShadowQueue {
    rays: RayBatch,
    paths: Vec<u32>,
    contributions: Vec<Rgb>,
}

impl ShadowQueue {
    /// Empties the queue, with room for `n` queries.
    fn clear_with_room(&mut self, n: usize) {
        self.clear();
        self.rays.reserve(n);
        self.paths.reserve(n);
        self.contributions.reserve(n);
    }

    fn clear(&mut self) {
        self.rays.clear();
        self.paths.clear();
        self.contributions.clear();
    }

    /// Queues path `i`'s shadow query.
    #[inline(always)]
    pub(super) fn push(&mut self, i: u32, q: &ShadowQuery) {
        self.rays.push(&q.ray, q.t_max);
        self.paths.push(i);
        self.contributions.push(q.contribution);
    }
}

impl WavefrontEngine {
    /// The default batch: a few thousand paths stay in a core's L2 cache.
    pub const DEFAULT_BATCH: usize = 1024;

    /// Bytes of batch state one thread holds: the lanes, the ray and hit lists, the
    /// shadow queries, the pixels, samplers and numbers, and the lane kernel's chunk
    /// scratch.
    pub fn state_bytes(&self) -> usize {
        use std::mem::size_of;
        super::lanes::CHUNK_BYTES
            + self.batch
                * (size_of::<Lane>()
                    + size_of::<u32>() * 4
                    + RayBatch::BYTES_PER_RAY * 3
                    + size_of::<Option<Hit>>()
                    + size_of::<Rgb>()
                    + size_of::<bool>()
                    + VertexBatch::BYTES_PER_PATH
                    + size_of::<(u32, u32)>()
                    + size_of::<PixelSampler>()
                    + CameraBatch::BYTES_PER_SAMPLE)
    }
}

/// The pixel and sample index of job `j` of a tile (pixels in row order, each pixel's
/// samples consecutive).
fn job(tile: &Tile, samples: &std::ops::Range<u32>, j: usize) -> (u32, u32, u32) {
    let per_pixel = samples.len();
    let (p, s) = (j / per_pixel, j % per_pixel);
    let w = (tile.x1 - tile.x0) as usize;
    (
        tile.x0 + (p % w) as u32,
        tile.y0 + (p / w) as u32,
        samples.start + s as u32,
    )
}

/// A worker's batch state, kept from tile to tile ([`Engine::Scratch`]): the tiles of a
/// pass need the same room, so after the first tile no list is allocated or paged in
/// again (made per tile, the Cornell box's 16-pixel tiles spent 3 % of their time in page
/// faults and the allocator: glibc gave the freed lists back to the system).
#[derive(Default)]
pub struct WavefrontScratch {
    buf: Buffers,
    /// The batch's paths.
    lanes: Vec<Lane>,
}

/// Scratch lists reused from step to step.
#[derive(Default)]
struct Buffers {
    live: LivePaths,
    next_live: LivePaths,
    hits: Vec<Option<Hit>>,
    shadows: ShadowQueue,
    occluded: Vec<bool>,
    /// The vertex numbers of the paths shaded path by path (without the lane kernel),
    /// structure of arrays (the lane kernel draws its own chunks').
    numbers: VertexBatch,
    /// The pixel of each path of the batch.
    pixels: Vec<(u32, u32)>,
    /// The samplers of the batch's paths, before their camera rays are made.
    samplers: Vec<PixelSampler>,
    /// The batch's camera numbers, structure of arrays.
    camera: CameraBatch,
}

impl Engine for WavefrontEngine {
    type Scratch = WavefrontScratch;

    fn render_tile<A: Accel>(
        &self,
        scene: &Scene,
        accel: &A,
        tile: &Tile,
        out: &mut TileSamples,
        scratch: &mut WavefrontScratch,
    ) {
        self.render_tile_on(scene, accel, tile, out, scratch)
    }
}

impl WavefrontEngine {
    /// [`Engine::render_tile`] on any accelerator, behind its batch queries' dynamic
    /// dispatch. Not generic, so the kernels are compiled once, in this crate, and not
    /// again for each accelerator in every crate that renders: the traversal is two calls
    /// per batch step (closest hits, then shadow rays), whose dispatch costs nothing
    /// measurable, while each instantiation of the kernels (two material models in three
    /// instruction sets) took about 90 s of a test build: `ember-cli` built in 229.6 s with
    /// two of them, in 36.4 s with none (README, "Testing").
    pub fn render_tile_on(
        &self,
        scene: &Scene,
        accel: &dyn Accel,
        tile: &Tile,
        out: &mut TileSamples,
        scratch: &mut WavefrontScratch,
    ) {
        let features = SceneFeatures::of(scene);
        // Specialised once per tile: a scene of diffuse materials only is shaded without
        // the switch over material kinds (README, "The two engines": 5.3 % fewer
        // instructions on the Cornell box), and the hits the lane kernel covers are shaded
        // in SIMD lanes.
        let lane_scene =
            (self.specialise && self.lanes != LaneKernel::Off).then(|| LaneScene::new(scene));
        let k = Kernel {
            batch: self.batch,
            features: &features,
            lanes: lane_scene.as_ref(),
            lane_kernel: self.lanes,
        };
        let numbers = self.vertex_numbers;
        match (self.specialise && features.diffuse_only, self.dispatch) {
            (true, true) => {
                render_tile_with::<Diffuse>(&k, scene, accel, tile, out, scratch, numbers)
            }
            (true, false) => render_tile_body::<Diffuse>(
                &k.baseline(),
                scene,
                accel,
                tile,
                out,
                scratch,
                numbers == VertexNumbers::AcrossPaths,
            ),
            (false, true) => {
                render_tile_with::<Bsdf>(&k, scene, accel, tile, out, scratch, numbers)
            }
            (false, false) => render_tile_body::<Bsdf>(
                &k.baseline(),
                scene,
                accel,
                tile,
                out,
                scratch,
                numbers == VertexNumbers::AcrossPaths,
            ),
        }
    }
}

/// What a tile's kernel is specialised on, chosen once per tile.
#[derive(Clone, Copy)]
struct Kernel<'a, 's> {
    /// Most paths in flight.
    batch: usize,
    /// The scene's features.
    features: &'a SceneFeatures,
    /// The lane kernel's view of the scene, where the lanes are on.
    lanes: Option<&'a LaneScene<'s>>,
    /// In which instruction sets the lane kernel runs.
    lane_kernel: LaneKernel,
}

impl Kernel<'_, '_> {
    /// The kernel for baseline code: the lane kernel only where forced on.
    fn baseline(&self) -> Self {
        Kernel {
            lanes: self.lanes.filter(|_| self.lane_kernel == LaneKernel::On),
            ..*self
        }
    }
}

/// The instruction set the wavefront kernels run in on this CPU: `"AVX-512"`, `"AVX2"`
/// or `"baseline"` (x86-64's SSE2, or any other architecture): the version of a function
/// compiled through `per_kernel_isa!` that the CPU runs, so it names what the kernels'
/// dispatch chooses, from the same list of targets.
pub fn kernel_isa() -> &'static str {
    per_kernel_isa! {
        /// The version's rank: 2 for AVX-512, 1 for AVX2, 0 for baseline (a number:
        /// `multiversion` does not take a `'static` in a signature).
        fn dispatched() -> usize {
            let isa = multiversion::target::selected_target!();
            if crate::x86_isa_has(&isa, "avx512f") {
                2
            } else {
                usize::from(crate::x86_isa_has(&isa, "avx2"))
            }
        }
    }
    ["baseline", "AVX2", "AVX-512"][dispatched()]
}

per_kernel_isa! {
    /// [`Engine::render_tile`] with scattering model `B` at every vertex, compiled once per
    /// instruction set ([`multiversion`]; the whole per-vertex chain is inlined into it, so
    /// all of it gets the wider encodings): the widest the CPU has is chosen at run time,
    /// and the binary `cargo build --release` makes runs on any x86-64. No arithmetic is
    /// fused or reordered, so every version makes the same image.
    fn render_tile_with<B: MaterialModel>(
        k: &Kernel,
        scene: &Scene,
        accel: &dyn Accel,
        tile: &Tile,
        out: &mut TileSamples,
        scratch: &mut WavefrontScratch,
        numbers: VertexNumbers,
    ) {
        // The independent sampler's hashes multiply 64-bit words: across lanes that pays
        // only where SIMD has a 64-bit multiply (AVX-512DQ's `vpmullq`; AVX2 and SSE2 emulate
        // it with three 32-bit ones, and there the vectorised draws cost 1.8 % more
        // instructions than the scalar ones, and on a Zen 3 1.05× the time: README, "SIMD
        // across paths"). The Sobol sampler's work is all in 32-bit words, which AVX2
        // multiplies natively (on a Zen 3, 0.88× the time of per-path draws). Same numbers
        // either way.
        let batch_numbers = match numbers {
            VertexNumbers::Auto => {
                let isa = multiversion::target::selected_target!();
                match scene.settings.sampler {
                    SamplerKind::Independent => crate::x86_isa_has(&isa, "avx512dq"),
                    SamplerKind::Sobol | SamplerKind::Multijitter => {
                        crate::x86_isa_has(&isa, "avx2")
                    }
                }
            }
            VertexNumbers::PerPath => false,
            VertexNumbers::AcrossPaths => true,
        };
        let lanes = match k.lane_kernel {
            // Every dispatched kernel has AVX2 (the AVX-512 one too).
            LaneKernel::Auto => {
                crate::x86_isa_has(&multiversion::target::selected_target!(), "avx2")
            }
            LaneKernel::Off => false,
            LaneKernel::On => true,
        };
        let k = Kernel {
            lanes: k.lanes.filter(|_| lanes),
            ..*k
        };
        render_tile_body::<B>(&k, scene, accel, tile, out, scratch, batch_numbers)
    }
}

/// The body of [`render_tile_with`], in whatever instruction set its caller has;
/// `batch_numbers`: whether the camera and vertex numbers are drawn across paths
/// ([`CameraBatch`], [`VertexBatch`]) or per path (the same numbers).
#[inline(always)]
fn render_tile_body<B: MaterialModel>(
    k: &Kernel,
    scene: &Scene,
    accel: &dyn Accel,
    tile: &Tile,
    out: &mut TileSamples,
    scratch: &mut WavefrontScratch,
    batch_numbers: bool,
) {
    let s = &scene.settings;
    let samples = out.samples();
    let jobs = tile.pixels() * samples.len();
    let batch = k.batch.max(1);
    let WavefrontScratch { buf, lanes } = scratch;
    // The lane kernel's scratch, made once per tile (a local, not a field of `buf`: behind
    // a pointer LLVM no longer vectorised the lane loops, 21 % more instructions).
    let mut chunk_scratch = Chunk::default();
    // Room for a batch's paths in each list (growing them in the first steps costs more
    // than the shading of a small tile); a no-op after the worker's first tile.
    let paths = batch.min(jobs);
    buf.numbers.clear();
    buf.numbers.reserve(paths);
    for live in [&mut buf.live, &mut buf.next_live] {
        live.clear_with_room(paths);
    }
    buf.shadows.clear_with_room(paths);
    lanes.clear();
    lanes.reserve(paths);
    let spread = k.features.cone_spread;
    for first in (0..jobs).step_by(batch) {
        let chunk = first..(first + batch).min(jobs);
        // The chunk's pixels and samplers; a pixel's seed is hashed once for its
        // consecutive samples.
        buf.pixels.clear();
        buf.samplers.clear();
        let mut last: Option<((u32, u32), u64)> = None;
        for j in chunk.clone() {
            let (x, y, index) = job(tile, &samples, j);
            let seed = match last {
                Some((p, seed)) if p == (x, y) => seed,
                _ => pixel_seed(s.seed, x, y),
            };
            last = Some(((x, y), seed));
            buf.pixels.push((x, y));
            // The render's whole sample count (the multi-jittered pattern's size), in a
            // piece of it too, so that pieces merge to the one-process image.
            buf.samplers
                .push(PixelSampler::of_pixel(s.sampler, seed, index, s.spp));
        }
        lanes.clear();
        buf.live.clear();
        if batch_numbers {
            // The camera numbers across samples, as the vertex numbers below.
            buf.camera.clear();
            for sampler in &buf.samplers {
                buf.camera.push(sampler);
            }
            buf.camera.draw(scene.camera.has_lens());
            // Loops, not `extend` with a closure: a closure is compiled without the
            // kernel's instruction set (see `lanes::flush`), and the camera rays with it.
            let camera = &buf.camera;
            for (i, (&(x, y), sampler)) in buf.pixels.iter().zip(buf.samplers.drain(..)).enumerate()
            {
                let ray = camera_ray_of(&scene.camera, x, y, &camera.get(i));
                buf.live.push(lanes.len() as u32, &ray);
                lanes.push(Lane {
                    state: PathState::new(ray, spread),
                    sampler,
                });
            }
        } else {
            for (&(x, y), mut sampler) in buf.pixels.iter().zip(buf.samplers.drain(..)) {
                let ray = camera_ray(&scene.camera, x, y, &mut sampler);
                buf.live.push(lanes.len() as u32, &ray);
                lanes.push(Lane {
                    state: PathState::new(ray, spread),
                    sampler,
                });
            }
        }
        while !buf.live.is_empty() {
            step::<B>(
                scene,
                accel,
                k.lanes,
                lanes,
                buf,
                &mut chunk_scratch,
                out,
                batch_numbers,
            );
        }
        for (&(x, y), lane) in buf.pixels.iter().zip(lanes.iter()) {
            out.add(x, y, SampleResult::of(&lane.state));
        }
    }
}

/// Advances every live path by one segment: trace, shade, trace the shadow rays.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn step<B: MaterialModel>(
    scene: &Scene,
    accel: &dyn Accel,
    lane_scene: Option<&LaneScene>,
    lanes: &mut [Lane],
    buf: &mut Buffers,
    scratch: &mut Chunk,
    out: &mut TileSamples,
    batch_numbers: bool,
) {
    buf.hits.clear();
    buf.hits.resize(buf.live.paths.len(), None);
    // Camera rays too are traced as incoherent: Embree 3.13.5's coherent packet traversal
    // answered the same packet differently from run to run on the conference room
    // (README, "Coherent camera packets, withdrawn").
    accel.intersect_batch(&buf.live.rays, &mut buf.hits);
    out.rays.intersect += buf.hits.len() as u64;
    buf.shadows.clear();
    buf.next_live.clear();
    // Vertex numbers drawn across paths (SIMD), where `batch_numbers`: every sampler's
    // numbers are a pure function of (pixel, sample, dimension), so drawing them for
    // paths that escape or end here changes nothing.
    match lane_scene {
        // The lanes shade every hit, drawing their numbers across each chunk.
        Some(ls) => shade_lanes::<B>(
            ls,
            lanes,
            &buf.live.paths,
            &buf.hits,
            batch_numbers,
            &mut buf.shadows,
            &mut buf.next_live,
            scratch,
        ),
        None => {
            let numbers = draw_across(
                batch_numbers,
                &mut buf.numbers,
                lanes,
                buf.live.paths.iter().copied(),
            );
            for (j, (&i, hit)) in buf.live.paths.iter().zip(&buf.hits).enumerate() {
                shade_path::<B>(
                    scene,
                    lanes,
                    i,
                    hit,
                    numbers,
                    j,
                    &mut buf.shadows,
                    &mut buf.next_live,
                );
            }
        }
    }
    // Shadow contributions were computed before scattering; adding them now keeps each
    // path's sum in the path engine's order (emission, then NEE, at every vertex).
    let shadows = &buf.shadows;
    buf.occluded.clear();
    buf.occluded.resize(shadows.rays.len(), false);
    accel.occluded_batch(&shadows.rays, &mut buf.occluded);
    out.rays.shadow += shadows.rays.len() as u64;
    let unblocked = shadows.paths.iter().zip(&shadows.contributions);
    for ((&i, &contribution), &blocked) in unblocked.zip(&buf.occluded) {
        if !blocked {
            lanes[i as usize].state.l += contribution;
        }
    }
    std::mem::swap(&mut buf.live, &mut buf.next_live);
}

/// Draws the vertex numbers of `paths` (indices into `lanes`, in order) across them into
/// `batch` where `across`; the batch, or None where the numbers are to be drawn per path
/// (not `across`, or paths of mixed sampler kinds).
#[inline(always)]
fn draw_across<'b>(
    across: bool,
    batch: &'b mut VertexBatch,
    lanes: &[Lane],
    mut paths: impl Iterator<Item = u32>,
) -> Option<&'b VertexBatch> {
    if !across {
        return None;
    }
    batch.clear();
    let all = paths.all(|i| {
        let lane = &lanes[i as usize];
        batch.push(&lane.sampler, lane.state.vertex())
    });
    all.then(|| {
        batch.draw();
        &*batch
    })
}

/// Shades path `i` (its ray's hit `hit`; its vertex numbers entry `j` of `numbers` when
/// drawn across paths, else drawn here) on its own: the estimator's steps, queueing its
/// shadow ray in `shadows` and pushing it to `next_live` if it goes on.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn shade_path<B: MaterialModel>(
    scene: &Scene,
    lanes: &mut [Lane],
    i: u32,
    hit: &Option<Hit>,
    numbers: Option<&VertexBatch>,
    j: usize,
    shadows: &mut ShadowQueue,
    next_live: &mut LivePaths,
) {
    let lane = &mut lanes[i as usize];
    let Some(hit) = hit else {
        escaped(scene, &mut lane.state);
        return;
    };
    let v = Vertex::<B>::new(scene, &lane.state, hit);
    emission(scene, &mut lane.state, &v);
    if !within_depth(scene, &lane.state) {
        return;
    }
    let u = match numbers {
        Some(batch) => batch.get(j),
        None => lane.sampler.vertex(lane.state.vertex()),
    };
    if let Some(q) = next_event(scene, &lane.state, &v, &u) {
        shadows.push(i, &q);
    }
    if scatter(scene, &mut lane.state, &v, &u) {
        next_live.push(i, &lane.state.ray);
    }
}

#[cfg(test)]
mod tests {
    use super::kernel_isa;

    /// `kernel_isa` names the widest of `per_kernel_isa!`'s targets whose features the CPU
    /// has (AVX-512 F, BW, CD, DQ, VL on top of AVX2, FMA, BMI1/2, LZCNT and POPCNT),
    /// checked against the CPU's features one by one.
    #[test]
    fn kernel_isa_names_the_widest_target_the_cpu_has() {
        #[cfg(target_arch = "x86_64")]
        let expected = {
            use std::arch::is_x86_feature_detected as has;
            let avx2 = has!("avx2")
                && has!("fma")
                && has!("bmi1")
                && has!("bmi2")
                && has!("lzcnt")
                && has!("popcnt");
            let avx512 = has!("avx512f")
                && has!("avx512bw")
                && has!("avx512cd")
                && has!("avx512dq")
                && has!("avx512vl");
            match (avx2, avx512) {
                (true, true) => "AVX-512",
                (true, false) => "AVX2",
                _ => "baseline",
            }
        };
        #[cfg(not(target_arch = "x86_64"))]
        let expected = "baseline";
        assert_eq!(kernel_isa(), expected);
    }
}
