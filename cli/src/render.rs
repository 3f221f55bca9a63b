//! `ember render`: load, build the accelerator, render with progress, write the image,
//! and report time per phase, rays/s, samples/s and peak memory.
//!
//! With `--samples` or `--crop` the output is a piece ([`renderer::farm`]) for
//! `ember merge`; with `--checkpoint` the film is saved beside the output after whole
//! passes, and `--resume` continues from that file. SIGTERM (how Slurm preempts or ends a
//! job) writes a checkpoint and exits with [`crate::EXIT_TERMINATED`].

use crate::UsageError;
use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use renderer::accel::backend::{AccelKind, AccelTask, Backend};
use renderer::accel::{Accel, BuildOptions, BuildQuality, PacketWidth};
use renderer::farm::checkpoint::{checkpoint_path, Checkpointer};
use renderer::farm::{parse_crop, parse_samples, JobIdentity};
use renderer::film::{check_writable, write_image, Film};
use renderer::light::LightChoice;
use renderer::render::{render_job, EngineKind, RenderControl, RenderJob, RenderStats};
use renderer::sampler::SamplerKind;
use renderer::scene::{builtin_cornell_box, load_scene, IntegratorKind, RouletteKind, Scene};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Arguments of `ember render`; flags override the scene file.
#[derive(Args, Debug)]
pub struct RenderArgs {
    /// The scene file (TOML); the built-in Cornell box when omitted.
    pub scene: Option<PathBuf>,
    /// Output image: .exr (linear, with metadata) or .png (sRGB).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Samples per pixel.
    #[arg(long)]
    pub spp: Option<u32>,
    /// Resolution, WIDTHxHEIGHT.
    #[arg(long, value_parser = parse_resolution)]
    pub res: Option<(u32, u32)>,
    /// Sampler seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Estimator: bsdf, nee or mis.
    #[arg(long)]
    pub integrator: Option<IntegratorKind>,
    /// Sampler: independent, sobol or multijitter.
    #[arg(long)]
    pub sampler: Option<SamplerKind>,
    /// Russian roulette: off, throughput, or a fixed survival probability.
    #[arg(long)]
    pub roulette: Option<RouletteKind>,
    /// How the light sampled at each vertex is chosen: spatial (by estimated contribution
    /// at the receiver, for up to 16 fixed emissive triangles that can differ there: not
    /// one planar emitter alone; else by power: `ember check` says which) or power.
    #[arg(long)]
    pub light_choice: Option<LightChoice>,
    /// Maximum path length in segments (camera ray included).
    #[arg(long)]
    pub max_depth: Option<u32>,
    /// Stop after this many seconds (at a pass boundary) and write what was rendered.
    #[arg(long)]
    pub time_limit: Option<f64>,
    /// Exposure in stops for PNG output.
    #[arg(long)]
    pub exposure: Option<f32>,
    /// Also write the per-pixel variance of the mean into EXR output.
    #[arg(long)]
    pub variance: bool,
    /// No progress bar.
    #[arg(short, long)]
    pub quiet: bool,
    /// Refuse scenes whose build and film are estimated to need more than this many bytes
    /// (default: the memory the system has available).
    #[arg(long)]
    pub memory_limit: Option<u64>,
    /// Ray traversal backend: embree, or bvh (the pure-Rust BVH)
    #[arg(long, default_value_t = AccelKind::Embree)]
    pub accel: AccelKind,
    /// Embree build quality: low, medium or high (high's spatial splits speed up packets
    /// of sorted rays on some scenes, not this renderer's single rays: `ember bench`)
    #[arg(long, default_value = "medium")]
    pub build_quality: BuildQuality,
    /// Embree packet width of the wavefront engine's batched queries: auto (the CPU's
    /// native width: 16 with AVX-512, 8 with AVX2), 16, 8 or 1
    #[arg(long, default_value_t = PacketWidth::Auto)]
    pub packets: PacketWidth,
    /// Integrator engine: path (one path at a time) or wavefront (batches of paths, rays
    /// traced in packets); both give the same image
    #[arg(long, default_value_t = EngineKind::default())]
    pub engine: EngineKind,
    /// Render only sample indices A..B (half-open) of every pixel, as a piece for
    /// `ember merge` (EXR with exact sums, sums of squares and counts)
    #[arg(long, value_parser = parse_samples, value_name = "A..B")]
    pub samples: Option<std::ops::Range<u32>>,
    /// Render only a window of pixels x0,y0,x1,y1 (half-open; pixels, or fractions of the
    /// image such as 0,0,0.5,1), as a piece for `ember merge`
    #[arg(long, value_name = "X0,Y0,X1,Y1")]
    pub crop: Option<String>,
    /// Write the film state beside the output (NAME.checkpoint.exr) every SECONDS, after
    /// a whole pass
    #[arg(long, value_name = "SECONDS")]
    pub checkpoint: Option<f64>,
    /// Continue from the checkpoint beside the output, if there is one (refused if it is
    /// of another scene, settings or piece); do nothing if the output is already complete
    #[arg(long)]
    pub resume: bool,
    /// Render frame N of the scene's [animation] (default 0)
    #[arg(long)]
    pub frame: Option<u32>,
    /// Render frames A..B (half-open), one file each: the output's #### becomes the frame
    /// number; the scene is loaded and built once for all of them
    #[arg(long, value_parser = parse_samples, value_name = "A..B")]
    pub frames: Option<std::ops::Range<u32>>,
}

pub(crate) fn parse_resolution(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{s}`: expected WIDTHxHEIGHT, e.g. 640x480"))?;
    let parse = |v: &str| {
        v.trim()
            .parse::<u32>()
            .ok()
            .filter(|&n| n > 0 && n <= 1 << 15)
    };
    match (parse(w), parse(h)) {
        (Some(w), Some(h)) => Ok((w, h)),
        _ => Err(format!(
            "`{s}`: width and height must be integers in 1..=32768"
        )),
    }
}

/// Loads the scene named on the command line, or the built-in Cornell box, at the
/// requested resolution.
pub(crate) fn load_scene_arg(scene: &Option<PathBuf>, res: Option<(u32, u32)>) -> Result<Scene> {
    let mut s = match scene {
        Some(p) => load_scene(p).with_context(|| format!("loading scene {}", p.display()))?,
        None => builtin_cornell_box().context("loading the built-in Cornell box")?,
    };
    if let Some((w, h)) = res {
        s.set_resolution(w, h);
    }
    Ok(s)
}

/// Applies the CLI overrides to the scene's settings.
fn apply_overrides(scene: &mut Scene, a: &RenderArgs) -> Result<()> {
    let s = &mut scene.settings;
    if let Some(spp) = a.spp {
        if spp == 0 {
            return Err(UsageError("--spp must be at least 1".into()).into());
        }
        s.spp = spp;
    }
    if let Some(d) = a.max_depth {
        if d == 0 {
            return Err(UsageError("--max-depth must be at least 1".into()).into());
        }
        s.max_depth = d;
    }
    if let Some(seed) = a.seed {
        s.seed = seed;
    }
    if let Some(i) = a.integrator {
        s.integrator = i;
    }
    if let Some(k) = a.sampler {
        s.sampler = k;
    }
    if let Some(r) = a.roulette {
        s.roulette = r;
    }
    if let Some(e) = a.exposure {
        s.exposure = e;
    }
    if let Some((w, h)) = a.res {
        scene.set_resolution(w, h);
    }
    if let Some(c) = a.light_choice {
        scene.set_light_choice(c);
    }
    if let Some(t) = a.time_limit {
        if !(t > 0.0 && t.is_finite()) {
            return Err(
                UsageError("--time-limit must be a positive number of seconds".into()).into(),
            );
        }
        // With a time limit, spp is the cap: render until the time is used up.
        if a.spp.is_none() {
            scene.settings.spp = u32::MAX / 2;
            if scene.settings.sampler == SamplerKind::Multijitter {
                // Its patterns are sized by spp: here the largest, of which a render
                // stopped early uses a part (unbiased, but little stratified).
                scene.info.warnings.push(
                    "the multi-jittered sampler stratifies over the render's spp: with \
                     --time-limit and no --spp its patterns are 65536 samples long, and a \
                     render stopped early is barely stratified (give --spp as the cap)"
                        .into(),
                );
            }
        }
    }
    Ok(())
}

fn default_output(scene: &Option<PathBuf>) -> PathBuf {
    let stem = scene
        .as_ref()
        .and_then(|p| p.file_stem())
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "cornell-box".into());
    PathBuf::from(format!("{stem}.exr"))
}

/// Refuses a scene too large for the machine, before building anything.
pub fn check_memory(scene: &Scene, limit: Option<u64>) -> Result<()> {
    let Some(limit) = limit.or_else(renderer::memory::available_memory) else {
        return Ok(());
    };
    let need = scene.memory_estimate();
    if need > limit {
        let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
        let steps = scene
            .geometry
            .meshes
            .iter()
            .map(|m| m.keys.len())
            .max()
            .unwrap_or(1);
        anyhow::bail!(
            "the scene needs an estimated {:.2} GiB to build and render ({} triangles, up to {} time steps, {}x{} film), \
             but only {:.2} GiB are available (--memory-limit); reduce the mesh, the motion keys or the resolution",
            gib(need),
            scene.geometry.triangle_count(),
            steps,
            scene.settings.width,
            scene.settings.height,
            gib(limit)
        );
    }
    Ok(())
}

/// Runs `ember render`.
pub fn run(a: RenderArgs) -> Result<()> {
    let output = a.output.clone().unwrap_or_else(|| default_output(&a.scene));
    match output
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("exr" | "png") => {}
        _ => {
            return Err(UsageError(format!(
                "{}: output must end in .exr or .png",
                output.display()
            ))
            .into())
        }
    }
    // A render whose image cannot be written is refused before any work is done.
    check_writable(&output).map_err(|e| UsageError(e.to_string()))?;
    let is_piece = a.samples.is_some() || a.crop.is_some();
    if is_piece
        && !output
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("exr"))
    {
        return Err(UsageError(format!(
            "{}: a piece (--samples, --crop) is written as EXR: name the output .exr",
            output.display()
        ))
        .into());
    }
    if let Some(c) = a.checkpoint {
        if !(c > 0.0 && c.is_finite()) {
            return Err(
                UsageError("--checkpoint must be a positive number of seconds".into()).into(),
            );
        }
    }
    let frames = frames_of(&a)?;
    if frames.len() > 1 && !output.to_string_lossy().contains('#') {
        return Err(UsageError(format!(
            "{}: --frames writes one file per frame: put #### in the output name for the frame number, e.g. out_####.exr",
            output.display()
        ))
        .into());
    }
    let t0 = Instant::now();
    let mut scene = load_scene_arg(&a.scene, None)?;
    apply_overrides(&mut scene, &a)?;
    for w in &scene.info.warnings {
        eprintln!("warning: {w}");
    }
    if frames.end > scene.frames() {
        return Err(UsageError(match scene.animation {
            Some(an) => format!(
                "frames {}..{}: the scene's [animation] has frames 0..{}",
                frames.start, frames.end, an.frames
            ),
            None => format!(
                "frame {}: the scene has no [animation], only frame 0",
                frames.end - 1
            ),
        })
        .into());
    }
    let job = render_job_of(&scene, &a)?;
    // Pieces and checkpoints know the render they belong to: hash the scene's files once.
    let identity = if is_piece || a.checkpoint.is_some() || a.resume {
        Some(JobIdentity::of(&scene, 0).context("hashing the scene's files")?)
    } else {
        None
    };
    let load_time = t0.elapsed();
    check_memory(&scene, a.memory_limit)?;

    let threads = a.threads.unwrap_or(0);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("starting worker threads")?;
    let t1 = Instant::now();
    let options = BuildOptions {
        quality: a.build_quality,
        packets: a.packets,
        ..BuildOptions::default()
    };
    // One build for every frame: geometry keys span the whole sequence, so a frame only
    // changes the camera's shutter interval.
    let backend = pool
        .install(|| Backend::build(a.accel, &scene.geometry, &options, threads))
        .with_context(|| format!("building the {} scene", a.accel))?;
    let phases = Phases {
        load: load_time,
        build: t1.elapsed(),
        accel_bytes: backend.memory_bytes(),
    };
    let label = backend.label();
    let signals = Signals::install()?;
    for frame in frames {
        scene.set_frame(frame).map_err(UsageError)?;
        let output = frame_output(&output, frame);
        let farm = match &identity {
            Some(id) => Some(FarmState::new(&scene, &a, &output, &job, id, frame)?),
            None => None,
        };
        let film = match &farm {
            Some(f) if a.resume => match f.resume(&output, &job)? {
                Resumed::Complete => {
                    eprintln!("{} is already complete: nothing to do", output.display());
                    continue;
                }
                Resumed::From(film) => {
                    eprintln!(
                        "resuming from {} at sample {} of {}..{}",
                        f.checkpointer.path().display(),
                        film.samples().end,
                        job.samples.start,
                        job.samples.end
                    );
                    film
                }
                Resumed::Fresh => empty_film(&scene, &job),
            },
            _ => empty_film(&scene, &job),
        };
        backend.run(Finish {
            scene: &scene,
            pool: &pool,
            args: &a,
            output: &output,
            phases: &phases,
            accel_label: &label,
            job: &job,
            film,
            farm: farm.as_ref(),
            signals: &signals,
            frame,
        })?;
    }
    Ok(())
}

/// The frames to render: `--frame N`, `--frames A..B` (half-open), or frame 0.
fn frames_of(a: &RenderArgs) -> Result<std::ops::Range<u32>> {
    Ok(match (a.frame, &a.frames) {
        (Some(_), Some(_)) => {
            return Err(UsageError("give --frame or --frames, not both".into()).into())
        }
        (Some(n), None) => n..n + 1,
        (None, Some(r)) => r.clone(),
        (None, None) => 0..1,
    })
}

/// `output` with its first run of `#` replaced by `frame`, zero-padded to the run's length
/// (`out_####.exr`, frame 7: `out_0007.exr`); `output` itself when it has no `#`.
pub(crate) fn frame_output(output: &std::path::Path, frame: u32) -> PathBuf {
    let s = output.to_string_lossy();
    let Some(start) = s.find('#') else {
        return output.to_path_buf();
    };
    let len = s[start..].chars().take_while(|&c| c == '#').count();
    PathBuf::from(format!("{}{frame:0len$}{}", &s[..start], &s[start + len..]))
}

fn empty_film(scene: &Scene, job: &RenderJob) -> Film {
    let s = &scene.settings;
    Film::piece(s.width, s.height, job.samples.start, job.window)
}

/// The samples and pixels to render, from `--samples` and `--crop`.
fn render_job_of(scene: &Scene, a: &RenderArgs) -> Result<RenderJob> {
    let mut job = RenderJob::whole(scene);
    let s = &scene.settings;
    if let Some(r) = &a.samples {
        if r.end > s.spp {
            return Err(UsageError(format!(
                "--samples {}..{} reaches past the render's {} spp (set --spp to the whole render's)",
                r.start, r.end, s.spp
            ))
            .into());
        }
        job.samples = r.clone();
    }
    if let Some(c) = &a.crop {
        job.window =
            parse_crop(c, s.width, s.height).map_err(|e| UsageError(format!("--crop {e}")))?;
    }
    Ok(job)
}

/// What a piece or checkpointed render knows of the farm: its identity and checkpoint.
struct FarmState {
    identity: JobIdentity,
    checkpointer: Checkpointer,
}

/// What `--resume` found.
enum Resumed {
    /// The output is a complete piece of this job.
    Complete,
    /// A checkpoint of this job.
    From(Film),
    /// Nothing to resume from.
    Fresh,
}

impl FarmState {
    fn new(
        scene: &Scene,
        a: &RenderArgs,
        output: &std::path::Path,
        job: &RenderJob,
        identity: &JobIdentity,
        frame: u32,
    ) -> Result<FarmState> {
        let identity = JobIdentity {
            frame,
            ..identity.clone()
        };
        let path = checkpoint_path(output);
        check_writable(&path).map_err(|e| UsageError(e.to_string()))?;
        let interval = a.checkpoint.map(Duration::from_secs_f64);
        let meta = base_metadata(scene, a);
        Ok(FarmState {
            checkpointer: Checkpointer::new(path, identity.clone(), job.clone(), meta, interval),
            identity,
        })
    }

    fn resume(&self, output: &std::path::Path, job: &RenderJob) -> Result<Resumed> {
        let usage = |e: renderer::farm::FarmError| anyhow::Error::new(UsageError(e.to_string()));
        if output.exists() {
            if let Ok(p) = renderer::farm::read_piece(output) {
                if p.is_complete() && p.difference(&self.identity, job).is_none() {
                    return Ok(Resumed::Complete);
                }
            } else if let Ok(img) = renderer::film::read_exr(output) {
                // A whole image: complete if written by this render with every sample.
                let id = &self.identity;
                let want = [
                    ("ember.scene_hash", id.scene_hash.clone()),
                    ("ember.settings", id.settings.clone()),
                    ("ember.frame", id.frame.to_string()),
                    ("ember.spp", id.spp.to_string()),
                    ("ember.stopped_early", "false".to_string()),
                ];
                if *job == RenderJob::whole_of(id.resolution, id.spp)
                    && want
                        .iter()
                        .all(|w| img.metadata.contains(&(w.0.to_string(), w.1.clone())))
                {
                    return Ok(Resumed::Complete);
                }
            }
        }
        Ok(
            match renderer::farm::checkpoint::resume(self.checkpointer.path(), &self.identity, job)
                .map_err(usage)?
            {
                Some(f) => Resumed::From(f),
                None => Resumed::Fresh,
            },
        )
    }
}

/// Writes the film of a render whose output could not be written to a fallback EXR (all
/// of the data: mean and variance, or the piece's sums): in the current folder, else in
/// the temporary folder.
fn rescue(
    output: &std::path::Path,
    write: impl Fn(&std::path::Path) -> std::result::Result<(), String>,
) -> std::result::Result<PathBuf, String> {
    let stem = output
        .file_stem()
        .map_or("render".into(), |s| s.to_string_lossy().into_owned());
    let name = format!("ember-rescue-{stem}-{}.exr", std::process::id());
    let mut why = Vec::new();
    for dir in [PathBuf::from("."), std::env::temp_dir()] {
        let path = dir.join(&name);
        match write(&path) {
            Ok(()) => return Ok(path),
            Err(e) => why.push(e),
        }
    }
    Err(why.join("; "))
}

/// What happened before rendering, for the report.
struct Phases {
    load: Duration,
    build: Duration,
    /// Bytes the built accelerator holds (Embree: its memory monitor's count, which
    /// includes its copy of the vertices and indices).
    accel_bytes: u64,
}

/// Renders on the built accelerator, writes the image and reports.
struct Finish<'a> {
    scene: &'a Scene,
    pool: &'a rayon::ThreadPool,
    args: &'a RenderArgs,
    output: &'a std::path::Path,
    phases: &'a Phases,
    accel_label: &'a str,
    job: &'a RenderJob,
    /// The film to continue (empty, or a checkpoint's).
    film: Film,
    farm: Option<&'a FarmState>,
    signals: &'a Signals,
    frame: u32,
}

impl AccelTask for Finish<'_> {
    type Output = Result<()>;
    fn run<A: Accel>(self, accel: &A) -> Result<()> {
        let Finish {
            scene,
            pool,
            args: a,
            output,
            phases,
            accel_label,
            job,
            film,
            farm,
            signals,
            frame,
        } = self;
        let s = &scene.settings;
        if !a.quiet {
            let piece = if job == &RenderJob::whole(scene) {
                String::new()
            } else {
                let w = &job.window;
                format!(
                    ", samples {}..{} of pixels [{}, {}) × [{}, {})",
                    job.samples.start, job.samples.end, w.x0, w.x1, w.y0, w.y1
                )
            };
            eprintln!(
                "rendering {}x{} at {} spp{piece}, max depth {}, seed {}, {:?} / {:?}, {} engine, {accel_label}, {} threads",
                s.width,
                s.height,
                if a.time_limit.is_some() && a.spp.is_none() { "as many".to_string() } else { s.spp.to_string() },
                s.max_depth,
                s.seed,
                s.integrator,
                s.sampler,
                a.engine,
                pool.current_num_threads()
            );
        }
        let (film, stats) = render_with_progress(scene, accel, pool, a, job, film, farm, signals)?;
        if let Some(e) = farm.and_then(|f| f.checkpointer.take_error()) {
            eprintln!("warning: a checkpoint could not be written: {e}");
        }
        if signals.terminated.load(Ordering::SeqCst) && film.samples().end < job.samples.end {
            // SIGTERM: save the film where --resume finds it, and say so by the exit code.
            let owned;
            let farm = match farm {
                Some(f) => f,
                None => {
                    let id = JobIdentity::of(scene, frame).context("hashing the scene's files")?;
                    owned = FarmState::new(scene, a, output, job, &id, frame)?;
                    &owned
                }
            };
            farm.checkpointer
                .write(&film)
                .with_context(|| "writing the checkpoint after SIGTERM")?;
            eprintln!(
                "terminated: checkpoint at sample {} of {}..{} written to {}; continue with --resume",
                film.samples().end,
                job.samples.start,
                job.samples.end,
                farm.checkpointer.path().display()
            );
            return Err(crate::Terminated.into());
        }
        let mut meta = metadata(scene, a, &stats, &film, accel_label);
        let (open, close) = scene.camera.shutter();
        meta.push(("frame".into(), frame.to_string()));
        meta.push(("shutter".into(), format!("{open}..{close}")));
        if let Some(f) = farm {
            // What `--resume` checks to know this image is complete.
            meta.push(("scene_hash".into(), f.identity.scene_hash.clone()));
            meta.push(("settings".into(), f.identity.settings.clone()));
        }
        // A piece is written with its sums for `ember merge`; a whole render as an image.
        let piece = farm.filter(|_| a.samples.is_some() || a.crop.is_some());
        let write = |path: &std::path::Path, variance: bool| match piece {
            Some(f) => renderer::farm::write_piece(path, &film, &f.identity, job, &meta)
                .map_err(|e| e.to_string()),
            None => write_image(&film, path, &meta, scene.settings.exposure, variance)
                .map_err(|e| e.to_string()),
        };
        if let Err(e) = write(output, a.variance) {
            // The rescue keeps all the data: the piece's sums, or mean and variance.
            let rescue = rescue(output, |p| write(p, true));
            return Err(anyhow::anyhow!(e).context(format!(
                "writing {} failed; {}",
                output.display(),
                match rescue {
                    Ok(p) => format!("the render was saved to {} instead", p.display()),
                    Err(why) => format!("saving it elsewhere failed too: {why}"),
                }
            )));
        }
        if let Some(f) = farm {
            // The output holds everything the checkpoint did (and more).
            if film.samples().end == job.samples.end {
                let _ = std::fs::remove_file(f.checkpointer.path());
            }
        }
        report(output, scene, phases, &stats, film.spp());
        if a.engine.state_bytes() > 0 {
            eprintln!(
                "engine state: {:.1} KiB per thread ({} engine, {} kernels)",
                a.engine.state_bytes() as f64 / 1024.0,
                a.engine,
                renderer::integrator::kernel_isa()
            );
        }
        Ok(())
    }
}

/// The stop flags raised by signals: Ctrl-C (SIGINT) stops at the end of the pass and
/// writes what there is; SIGTERM stops there too and writes a checkpoint.
struct Signals {
    cancel: Arc<AtomicBool>,
    terminated: Arc<AtomicBool>,
}

impl Signals {
    fn install() -> Result<Signals> {
        let cancel = Arc::new(AtomicBool::new(false));
        let terminated = Arc::new(AtomicBool::new(false));
        {
            let cancel = cancel.clone();
            // A second Ctrl-C aborts at once.
            let _ = ctrlc::set_handler(move || {
                if cancel.swap(true, Ordering::SeqCst) {
                    std::process::exit(130);
                }
                eprintln!("\ninterrupted: finishing the current pass (Ctrl-C again to abort)");
            });
        }
        for flag in [&terminated, &cancel] {
            signal_hook::flag::register(signal_hook::consts::SIGTERM, Arc::clone(flag))
                .context("installing the SIGTERM handler")?;
        }
        Ok(Signals { cancel, terminated })
    }
}

#[allow(clippy::too_many_arguments)]
fn render_with_progress<A: Accel>(
    scene: &Scene,
    accel: &A,
    pool: &rayon::ThreadPool,
    a: &RenderArgs,
    job: &RenderJob,
    film: Film,
    farm: Option<&FarmState>,
    signals: &Signals,
) -> Result<(Film, RenderStats)> {
    let bar = if a.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(100)
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {percent:>3}% {elapsed_precise} ETA {eta} {msg}")
            .expect("the template is valid"),
    );
    let start = Instant::now();
    let time_limit = a.time_limit.map(Duration::from_secs_f64);
    let progress = |done: u64, planned: u64| {
        let secs = start.elapsed().as_secs_f64().max(1e-6);
        let frac = match time_limit {
            Some(l) => (secs / l.as_secs_f64()).min(1.0),
            None => done as f64 / planned.max(1) as f64,
        };
        bar.set_position((frac * 100.0) as u64);
        bar.set_message(format!("{:.2} M samples/s", done as f64 / secs / 1e6));
    };
    let checkpoint = |f: &Film| {
        if let Some(farm) = farm {
            farm.checkpointer.after_pass(f);
        }
    };
    let control = RenderControl {
        time_limit,
        cancel: Some(&signals.cancel),
        progress: Some(&progress),
        after_pass: Some(&checkpoint),
    };
    let out = pool.install(|| render_job(scene, accel, a.engine, &control, job, film));
    bar.finish_and_clear();
    Ok(out)
}

/// The settings part of the metadata (what a checkpoint records besides the film).
fn base_metadata(scene: &Scene, a: &RenderArgs) -> Vec<(String, String)> {
    let s = &scene.settings;
    let scene_name = a
        .scene
        .as_ref()
        .map_or("<built-in cornell-box>".to_string(), |p| {
            p.display().to_string()
        });
    [
        ("scene", scene_name),
        ("seed", s.seed.to_string()),
        ("max_depth", s.max_depth.to_string()),
        ("integrator", format!("{:?}", s.integrator).to_lowercase()),
        ("sampler", format!("{:?}", s.sampler).to_lowercase()),
        ("roulette", format!("{:?}", s.roulette).to_lowercase()),
        ("roulette_depth", s.roulette_depth.to_string()),
        // As resolved for the scene's lights (`spatial` resolves to power for some).
        ("light_choice", scene.lights.sampler().choice().to_string()),
        ("engine", a.engine.to_string()),
        ("version", env!("CARGO_PKG_VERSION").to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

fn metadata(
    scene: &Scene,
    a: &RenderArgs,
    stats: &RenderStats,
    film: &Film,
    accel: &str,
) -> Vec<(String, String)> {
    let mut m = base_metadata(scene, a);
    m.extend(
        [
            ("spp", film.spp().to_string()),
            ("render_time_s", format!("{:.6}", stats.time.as_secs_f64())),
            (
                "rays",
                (stats.rays.intersect + stats.rays.shadow).to_string(),
            ),
            ("discarded_samples", stats.discarded.to_string()),
            ("stopped_early", stats.stopped_early.to_string()),
            ("accel", accel.to_string()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v)),
    );
    m
}

fn report(output: &std::path::Path, scene: &Scene, phases: &Phases, stats: &RenderStats, spp: u32) {
    let (load, build) = (phases.load, phases.build);
    let rays = stats.rays.intersect + stats.rays.shadow;
    eprintln!(
        "wrote {} ({} spp{})\n\
         time: load {:.3} s, build {:.3} s, render {:.3} s (first pixel {:.3} s after the scene file was opened)\n\
         rays: {} ({} closest-hit, {} shadow), {:.2} M rays/s, {:.3} M samples/s\n\
         threads: {}, busy {:.1} % of the time (the rest: waiting for a pass's last tile, merging)",
        output.display(),
        spp,
        if stats.stopped_early {
            ", stopped early"
        } else {
            ""
        },
        load.as_secs_f64(),
        build.as_secs_f64(),
        stats.time.as_secs_f64(),
        (load + build + stats.first_tile).as_secs_f64(),
        rays,
        stats.rays.intersect,
        stats.rays.shadow,
        stats.rays_per_second() / 1e6,
        stats.samples_per_second() / 1e6,
        stats.threads,
        100.0 * stats.utilisation(),
    );
    if let Some(m) = renderer::memory::peak_memory() {
        let mib = |b: u64| b as f64 / (1 << 20) as f64;
        let data = scene.mesh_bytes() + scene.info.texture_bytes + phases.accel_bytes;
        // The ratio means something once the scene outweighs the process itself (code,
        // libraries, threads: about 15 MiB).
        let ratio = if data >= 64 << 20 {
            format!(
                " = {:.2}× meshes + textures + accelerator",
                m as f64 / data as f64
            )
        } else {
            String::new()
        };
        eprintln!(
            "peak memory: {:.1} MiB (meshes {:.1} MiB, textures {:.1} MiB in {} image(s), accelerator {:.1} MiB){ratio}",
            mib(m),
            mib(scene.mesh_bytes()),
            mib(scene.info.texture_bytes),
            scene.info.textures,
            mib(phases.accel_bytes),
        );
    }
    if stats.discarded > 0 {
        let d = &stats.discards;
        eprintln!(
            "warning: {} sample(s) were discarded: {} NaN or infinite, {} negative, {} with a non-finite path throughput, {} too large (>= 2^56)",
            stats.discarded, d.non_finite_value, d.negative_value, d.non_finite_throughput, d.too_large
        );
    } else {
        eprintln!("discarded samples: 0");
    }
}
