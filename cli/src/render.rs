//! `ember render`: load, build the accelerator, render with progress, write the image,
//! and report time per phase, rays/s, samples/s and peak memory.

use crate::UsageError;
use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use renderer::accel::backend::{AccelKind, AccelTask, Backend};
use renderer::accel::{Accel, BuildOptions, BuildQuality};
use renderer::film::{check_writable, write_image};
use renderer::render::{render_kind, EngineKind, RenderControl, RenderStats};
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
    /// Sampler: independent or sobol.
    #[arg(long)]
    pub sampler: Option<SamplerKind>,
    /// Russian roulette: off, throughput, or a fixed survival probability.
    #[arg(long)]
    pub roulette: Option<RouletteKind>,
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
    /// Integrator engine: path (one path at a time) or wavefront (batches of paths, rays
    /// traced in packets); both give the same image
    #[arg(long, default_value_t = EngineKind::Path)]
    pub engine: EngineKind,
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
    if let Some(t) = a.time_limit {
        if !(t > 0.0 && t.is_finite()) {
            return Err(
                UsageError("--time-limit must be a positive number of seconds".into()).into(),
            );
        }
        // With a time limit, spp is the cap: render until the time is used up.
        if a.spp.is_none() {
            scene.settings.spp = u32::MAX / 2;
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
    let t0 = Instant::now();
    let mut scene = load_scene_arg(&a.scene, None)?;
    apply_overrides(&mut scene, &a)?;
    for w in &scene.info.warnings {
        eprintln!("warning: {w}");
    }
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
        ..BuildOptions::default()
    };
    let backend = pool
        .install(|| Backend::build(a.accel, &scene.geometry, &options, threads))
        .with_context(|| format!("building the {} scene", a.accel))?;
    let phases = Phases {
        load: load_time,
        build: t1.elapsed(),
        accel_bytes: backend.memory_bytes(),
    };
    let label = backend.label();
    backend.run(Finish {
        scene: &scene,
        pool: &pool,
        args: &a,
        output: &output,
        phases: &phases,
        accel_label: &label,
    })
}

/// Writes the film of a render whose output could not be written to a fallback EXR (all
/// of the data: mean and variance): in the current folder, else in the temporary folder.
fn rescue(
    film: &renderer::film::Film,
    output: &std::path::Path,
    meta: &renderer::film::Metadata,
) -> std::result::Result<PathBuf, String> {
    let stem = output
        .file_stem()
        .map_or("render".into(), |s| s.to_string_lossy().into_owned());
    let name = format!("ember-rescue-{stem}-{}.exr", std::process::id());
    let mut why = Vec::new();
    for dir in [PathBuf::from("."), std::env::temp_dir()] {
        let path = dir.join(&name);
        match write_image(film, &path, meta, 0.0, true) {
            Ok(()) => return Ok(path),
            Err(e) => why.push(e.to_string()),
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
        } = self;
        let s = &scene.settings;
        if !a.quiet {
            eprintln!(
                "rendering {}x{} at {} spp, max depth {}, seed {}, {:?} / {:?}, {} engine, {accel_label}, {} threads",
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
        let (film, stats) = render_with_progress(scene, accel, pool, a)?;
        let meta = metadata(scene, a, &stats, &film, accel_label);
        if let Err(e) = write_image(&film, output, &meta, scene.settings.exposure, a.variance) {
            let rescue = rescue(&film, output, &meta);
            return Err(anyhow::Error::new(e).context(format!(
                "writing {} failed; {}",
                output.display(),
                match rescue {
                    Ok(p) => format!("the render was saved to {} instead", p.display()),
                    Err(why) => format!("saving it elsewhere failed too: {why}"),
                }
            )));
        }
        report(output, scene, phases, &stats, film.spp());
        if a.engine.state_bytes() > 0 {
            eprintln!(
                "engine state: {:.1} KiB per thread ({} engine)",
                a.engine.state_bytes() as f64 / 1024.0,
                a.engine
            );
        }
        Ok(())
    }
}

fn render_with_progress<A: Accel>(
    scene: &Scene,
    accel: &A,
    pool: &rayon::ThreadPool,
    a: &RenderArgs,
) -> Result<(renderer::film::Film, RenderStats)> {
    let cancel = Arc::new(AtomicBool::new(false));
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
    let control = RenderControl {
        time_limit,
        cancel: Some(&cancel),
        progress: Some(&progress),
    };
    let out = pool.install(|| render_kind(scene, accel, a.engine, &control));
    bar.finish_and_clear();
    Ok(out)
}

fn metadata(
    scene: &Scene,
    a: &RenderArgs,
    stats: &RenderStats,
    film: &renderer::film::Film,
    accel: &str,
) -> Vec<(String, String)> {
    let s = &scene.settings;
    let scene_name = a
        .scene
        .as_ref()
        .map_or("<built-in cornell-box>".to_string(), |p| {
            p.display().to_string()
        });
    [
        ("scene", scene_name),
        ("spp", film.spp().to_string()),
        ("seed", s.seed.to_string()),
        ("max_depth", s.max_depth.to_string()),
        ("integrator", format!("{:?}", s.integrator).to_lowercase()),
        ("sampler", format!("{:?}", s.sampler).to_lowercase()),
        ("roulette", format!("{:?}", s.roulette).to_lowercase()),
        ("render_time_s", format!("{:.6}", stats.time.as_secs_f64())),
        (
            "rays",
            (stats.rays.intersect + stats.rays.shadow).to_string(),
        ),
        ("discarded_samples", stats.discarded.to_string()),
        ("stopped_early", stats.stopped_early.to_string()),
        ("accel", accel.to_string()),
        ("engine", a.engine.to_string()),
        ("version", env!("CARGO_PKG_VERSION").to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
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
            "warning: {} sample(s) were discarded: {} NaN or infinite, {} negative, {} with a non-finite path throughput",
            stats.discarded, d.non_finite_value, d.negative_value, d.non_finite_throughput
        );
    } else {
        eprintln!("discarded samples: 0");
    }
}
