//! `ember bench`: build time, acceleration-structure memory and ray rates of each backend on
//! the path tracer's own ray mix, at each thread count, plus full-render samples/s.
//! Backends are alternated run by run so that they share the machine's conditions;
//! figures are medians over the runs.

use anyhow::{Context, Result};
use clap::Args;
use renderer::accel::backend::{AccelKind, AccelTask, Backend};
use renderer::accel::{Accel, BuildOptions, BuildQuality, PacketWidth};
use renderer::bench::{median, record_ray_mix, trace_rate, Query, RayMix};
use renderer::render::{render_kind, EngineKind, RenderControl};
use renderer::scene::Scene;
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `ember bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// The scene file; the built-in Cornell box when omitted.
    pub scene: Option<PathBuf>,
    /// Backends to measure.
    #[arg(long, value_delimiter = ',', default_values_t = AccelKind::ALL)]
    pub accel: Vec<AccelKind>,
    /// Thread counts (default: 1 and all cores).
    #[arg(long, value_delimiter = ',')]
    pub threads: Vec<usize>,
    /// Camera rays in the recorded mix (bounce and shadow rays follow from the render).
    #[arg(long, default_value_t = 200_000)]
    pub rays: usize,
    /// Runs per measurement (the median is reported).
    #[arg(long, default_value_t = 5)]
    pub runs: usize,
    /// Samples per pixel of the full-render measurement (0: skip it).
    #[arg(long, default_value_t = 4)]
    pub render_spp: u32,
    /// Resolution of the full-render measurement and of the recorded mix, WxH.
    #[arg(long, value_parser = crate::render::parse_resolution)]
    pub res: Option<(u32, u32)>,
    /// Also write the results as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Make every mesh deform: a second time step displaced by 1% of the scene's size
    /// (so both backends trace the same scene with linear motion blur).
    #[arg(long)]
    pub motion: bool,
    /// Embree build quality: low, medium or high
    #[arg(long, default_value = "medium")]
    pub build_quality: renderer::accel::BuildQuality,
    /// Trace the ray mix with the backends' batch queries (Embree: packets of `--packets`)
    #[arg(long)]
    pub batched: bool,
    /// Embree's packet width in batch queries and the ceiling: auto (the CPU's native
    /// width: 16 with AVX-512, 8 with AVX2), 16, 8 or 1
    #[arg(long, default_value_t = PacketWidth::Auto)]
    pub packets: PacketWidth,
    /// The engine of the full render (path or wavefront)
    #[arg(long, default_value_t = EngineKind::default())]
    pub engine: EngineKind,
    /// Also measure the traversal ceiling: the mix traced in packets as recorded and
    /// sorted for coherence (as a wavefront renderer could order it, sorting not timed),
    /// and the samples/s the render could reach if everything but traversal cost nothing
    /// (each kind of ray in its fastest query mode)
    #[arg(long)]
    pub ceiling: bool,
    /// Ablations of the Rust BVH's motion BVH, comma-separated: `no-temporal-splits`,
    /// `binary` (no 8-wide collapse), `whole-shutter-top` (moving instances found through
    /// an obvhs BVH over their boxes over the whole shutter, not linear bounds)
    #[arg(long, value_delimiter = ',')]
    pub bvh_ablation: Vec<BvhAblation>,
}

/// One construction choice of the motion BVH turned off (`ember bench --bvh-ablation`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum BvhAblation {
    /// No temporal splits.
    NoTemporalSplits,
    /// Binary nodes (no 8-wide collapse).
    Binary,
    /// The top level over moving instances bounds them over the whole shutter.
    WholeShutterTop,
}

impl BvhAblation {
    /// The motion-BVH options with the given choices turned off.
    pub fn options(ablations: &[BvhAblation]) -> renderer::accel::mbvh::MotionBuildOptions {
        let mut o = renderer::accel::mbvh::MotionBuildOptions::default();
        for a in ablations {
            match a {
                BvhAblation::NoTemporalSplits => o.temporal_splits = false,
                BvhAblation::Binary => o.wide = false,
                BvhAblation::WholeShutterTop => o.top_linear_bounds = false,
            }
        }
        o
    }
}

/// Rates of the three kinds of ray in one query mode, in Mrays/s.
#[derive(Serialize, Default, Clone, Copy)]
struct MixRates {
    camera: f64,
    bounce: f64,
    shadow: f64,
}

impl MixRates {
    fn measure<A: Accel>(accel: &A, mix: &RayMix, batched: bool) -> Self {
        Self {
            camera: trace_rate(accel, &mix.camera, Query::Intersect, batched) / 1e6,
            bounce: trace_rate(accel, &mix.bounce, Query::Intersect, batched) / 1e6,
            shadow: trace_rate(accel, &mix.shadow, Query::Occluded, batched) / 1e6,
        }
    }

    /// Traversal time of one camera sample's rays (its camera ray and the mix's average
    /// numbers of bounce and shadow rays per camera ray), in µs.
    fn us_per_sample(&self, mix: &RayMix) -> f64 {
        let per_camera = |n: usize| n as f64 / mix.camera.len().max(1) as f64;
        1.0 / self.camera
            + per_camera(mix.bounce.len()) / self.bounce
            + per_camera(mix.shadow.len()) / self.shadow
    }

    /// The faster of the two per kind of ray.
    fn best(&self, other: &Self) -> Self {
        Self {
            camera: self.camera.max(other.camera),
            bounce: self.bounce.max(other.bounce),
            shadow: self.shadow.max(other.shadow),
        }
    }

    /// The per-field median of `v`.
    fn median(v: &[Self]) -> Self {
        let med = |f: fn(&Self) -> f64| median(v.iter().map(f).collect());
        Self {
            camera: med(|r| r.camera),
            bounce: med(|r| r.bounce),
            shadow: med(|r| r.shadow),
        }
    }
}

/// The traversal ceiling of one thread count (`--ceiling`).
#[derive(Serialize, Default, Clone)]
struct Ceiling {
    /// The mix traced one ray at a time (with `--batched`, the rates `Rates` holds are
    /// the packets').
    single: MixRates,
    /// The mix traced in packets, in recorded order.
    packets: MixRates,
    /// The mix traced in packets after sorting for coherence.
    sorted_packets: MixRates,
    /// Traversal time per camera sample with each kind of ray in its fastest mode (single
    /// rays, packets or sorted packets), in µs.
    floor_us_per_sample: f64,
    /// Samples/s at that traversal time and zero cost for everything else: no renderer
    /// tracing this mix through this backend can be faster, in M samples/s.
    ceiling_msamples_s: f64,
    /// The render's time per camera sample beyond the packets' traversal of its rays in
    /// recorded order, in µs (None without a render): for the wavefront engine, which
    /// traces packets, an estimate of its shading, sampling, light selection and film (the
    /// recorded order is path by path, not the engine's).
    above_packets_us_per_sample: Option<f64>,
}

#[derive(Serialize, Default, Clone)]
struct Rates {
    threads: usize,
    camera_mrays_s: f64,
    bounce_mrays_s: f64,
    shadow_mrays_s: f64,
    render_msamples_s: Option<f64>,
    /// Fraction of the render threads' time spent in tiles (`RenderStats::utilisation`).
    render_busy: Option<f64>,
    /// Raw traversal time of one camera sample's rays (its camera ray and the mix's
    /// average numbers of bounce and shadow rays per camera ray), in µs.
    traversal_us_per_sample: f64,
    /// Full render time per camera sample, in µs.
    render_us_per_sample: Option<f64>,
    /// Share of the render's time that raw traversal accounts for: the path tracer's rays/s
    /// as a fraction of raw traversal's on the same mix.
    traversal_share: Option<f64>,
    /// With `--ceiling`.
    ceiling: Option<Ceiling>,
}

impl Rates {
    /// Fills the per-sample breakdown from the medians and the mix's composition.
    fn derive_shares(&mut self, mix: &RayMix) {
        let measured = self.mix_rates();
        self.traversal_us_per_sample = measured.us_per_sample(mix);
        if let Some(c) = &mut self.ceiling {
            let best = c.single.best(&c.packets).best(&c.sorted_packets);
            c.floor_us_per_sample = best.us_per_sample(mix);
            c.ceiling_msamples_s = 1.0 / c.floor_us_per_sample;
        }
        self.render_us_per_sample = self.render_msamples_s.map(|r| 1.0 / r);
        if let (Some(c), Some(r)) = (&mut self.ceiling, self.render_us_per_sample) {
            c.above_packets_us_per_sample = Some(r - c.packets.us_per_sample(mix));
        }
        self.traversal_share = self
            .render_us_per_sample
            .map(|r| self.traversal_us_per_sample / r);
    }

    fn mix_rates(&self) -> MixRates {
        MixRates {
            camera: self.camera_mrays_s,
            bounce: self.bounce_mrays_s,
            shadow: self.shadow_mrays_s,
        }
    }
}

/// What one run measures.
#[derive(Clone, Copy)]
struct Plan<'a> {
    mix: &'a RayMix,
    /// The mix sorted for coherence, when the ceiling is measured.
    sorted: Option<&'a RayMix>,
    render: bool,
    batched: bool,
    /// The engine of the full render.
    engine: EngineKind,
}

#[derive(Serialize, Clone)]
struct BackendResult {
    backend: String,
    build_s: f64,
    accel_mib: f64,
    rates: Vec<Rates>,
}

#[derive(Serialize)]
struct Report {
    scene: String,
    triangles: usize,
    moving: bool,
    rays: [usize; 3],
    runs: usize,
    backends: Vec<BackendResult>,
}

/// Builds one backend; returns it with its build time (s) and size (MiB).
fn build(
    kind: AccelKind,
    scene: &Scene,
    quality: BuildQuality,
    packets: PacketWidth,
    motion: renderer::accel::mbvh::MotionBuildOptions,
) -> Result<(Backend, f64, f64)> {
    let t = Instant::now();
    let options = BuildOptions {
        quality,
        packets,
        motion,
        ..BuildOptions::default()
    };
    let built = Backend::build(kind, &scene.geometry, &options, 0)
        .with_context(|| format!("building the {kind} scene"))?;
    let secs = t.elapsed().as_secs_f64();
    let mib = built.memory_bytes() as f64 / (1 << 20) as f64;
    Ok((built, secs, mib))
}

/// Ray rates on the mix, and (when `render` is set) the full render of `scene` at its own
/// settings (whose spp `run` sets to `--render-spp` once, rather than per measurement).
fn rates<A: Accel>(accel: &A, scene: &Scene, plan: Plan) -> Rates {
    let measured = MixRates::measure(accel, plan.mix, plan.batched);
    let mut r = Rates {
        threads: rayon::current_num_threads(),
        camera_mrays_s: measured.camera,
        bounce_mrays_s: measured.bounce,
        shadow_mrays_s: measured.shadow,
        ceiling: plan.sorted.map(|sorted| Ceiling {
            single: if plan.batched {
                MixRates::measure(accel, plan.mix, false)
            } else {
                measured
            },
            packets: MixRates::measure(accel, plan.mix, true),
            sorted_packets: MixRates::measure(accel, sorted, true),
            ..Ceiling::default()
        }),
        ..Rates::default()
    };
    if plan.render {
        let stats = render_kind(scene, accel, plan.engine, &RenderControl::default()).1;
        r.render_msamples_s = Some(stats.samples_per_second() / 1e6);
        r.render_busy = Some(stats.utilisation());
    }
    r
}

/// [`rates`] as a task for whichever backend is built.
struct Measure<'a> {
    scene: &'a Scene,
    plan: Plan<'a>,
}

impl AccelTask for Measure<'_> {
    type Output = Rates;
    fn run<A: Accel>(self, accel: &A) -> Rates {
        rates(accel, self.scene, self.plan)
    }
}

/// Records the render's ray mix on whichever backend is built.
struct RecordMix<'a> {
    scene: &'a Scene,
    camera_rays: usize,
}

impl AccelTask for RecordMix<'_> {
    type Output = RayMix;
    fn run<A: Accel>(self, accel: &A) -> RayMix {
        record_ray_mix(self.scene, accel, self.camera_rays)
    }
}

/// Moves every mesh by 1 % of the scene's size over the shutter (`--motion`): the same
/// scene, with every triangle moving.
fn displace_for_motion(scene: &mut Scene) {
    let shift = scene.geometry.bounds().diagonal() * 0.01;
    for m in &mut scene.geometry.meshes {
        let moved: Vec<_> = m.keys[0].iter().map(|p| *p + shift).collect();
        m.keys.truncate(1);
        m.keys.push(moved);
    }
    for s in &mut scene.shading {
        if let Some(n) = &mut s.normals {
            n.truncate(1);
            let k = n[0].clone();
            n.push(k);
        }
    }
}

/// The median of each rate over runs `r` at `t` threads.
fn median_rates(t: usize, r: &[Rates]) -> Rates {
    let med = |f: fn(&Rates) -> f64| median(r.iter().map(f).collect());
    Rates {
        threads: t,
        camera_mrays_s: med(|r| r.camera_mrays_s),
        bounce_mrays_s: med(|r| r.bounce_mrays_s),
        shadow_mrays_s: med(|r| r.shadow_mrays_s),
        render_msamples_s: r[0]
            .render_msamples_s
            .map(|_| med(|r| r.render_msamples_s.unwrap_or(f64::NAN))),
        render_busy: r[0]
            .render_busy
            .map(|_| med(|r| r.render_busy.unwrap_or(f64::NAN))),
        ceiling: r[0].ceiling.as_ref().map(|_| {
            let of = |f: fn(&Ceiling) -> MixRates| {
                MixRates::median(
                    &r.iter()
                        .filter_map(|x| x.ceiling.as_ref().map(f))
                        .collect::<Vec<_>>(),
                )
            };
            Ceiling {
                single: of(|c| c.single),
                packets: of(|c| c.packets),
                sorted_packets: of(|c| c.sorted_packets),
                ..Ceiling::default()
            }
        }),
        ..Rates::default()
    }
}

/// Writes the `--json` report.
fn write_report(
    path: &std::path::Path,
    a: &BenchArgs,
    scene: &Scene,
    mix: &RayMix,
    results: Vec<BackendResult>,
) -> Result<()> {
    let report = Report {
        scene: a
            .scene
            .as_ref()
            .map_or("<built-in cornell-box>".into(), |p| p.display().to_string()),
        triangles: scene.geometry.triangle_count(),
        moving: scene.has_motion(),
        rays: [mix.camera.len(), mix.bounce.len(), mix.shadow.len()],
        runs: a.runs,
        backends: results,
    };
    std::fs::write(path, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Runs `ember bench`.
pub fn run(a: BenchArgs) -> Result<()> {
    let mut scene = crate::render::load_scene_arg(&a.scene, a.res)?;
    if a.motion {
        displace_for_motion(&mut scene);
    }
    let all = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = if a.threads.is_empty() {
        vec![1, all]
    } else {
        a.threads.clone()
    };
    // Builds alternate backend by backend, `--runs` times, and the median is reported: a
    // single build (milliseconds on the small scenes) is the noisiest figure here.
    let motion = BvhAblation::options(&a.bvh_ablation);
    let runs = a.runs.max(1);
    let mut build_secs: Vec<Vec<f64>> = vec![Vec::new(); a.accel.len()];
    let mut built = Vec::new();
    for run in 0..runs {
        for (i, &kind) in a.accel.iter().enumerate() {
            let (b, secs, mib) = build(kind, &scene, a.build_quality, a.packets, motion)?;
            build_secs[i].push(secs);
            if run + 1 == runs {
                built.push((kind, b, median(build_secs[i].clone()), mib));
            }
        }
    }
    // The ray mix comes from the first backend (the rays are the renderer's, not the
    // backend's: both backends return the same hits up to float ties).
    let mix = built[0].1.run(RecordMix {
        scene: &scene,
        camera_rays: a.rays,
    });
    let sorted = a.ceiling.then(|| mix.sorted_for_coherence());
    let plan = Plan {
        mix: &mix,
        sorted: sorted.as_ref(),
        render: a.render_spp > 0,
        batched: a.batched,
        engine: a.engine,
    };
    scene.settings.spp = a.render_spp.max(1);
    eprintln!(
        "{}: {} triangles{}; ray mix: {} camera, {} bounce, {} shadow rays; {} runs each",
        a.scene
            .as_ref()
            .map_or("<built-in cornell-box>".into(), |p| p.display().to_string()),
        scene.geometry.triangle_count(),
        if scene.has_motion() {
            ", motion blur"
        } else {
            ""
        },
        mix.camera.len(),
        mix.bounce.len(),
        mix.shadow.len(),
        a.runs
    );
    let mut results: Vec<BackendResult> = built
        .iter()
        .map(|(k, _, secs, mib)| BackendResult {
            backend: k.to_string(),
            build_s: *secs,
            accel_mib: *mib,
            rates: Vec::new(),
        })
        .collect();
    for &t in &threads {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build()?;
        let mut runs: Vec<Vec<Rates>> = vec![Vec::new(); built.len()];
        for _ in 0..a.runs.max(1) {
            for (i, (_, b, _, _)) in built.iter().enumerate() {
                runs[i].push(pool.install(|| {
                    b.run(Measure {
                        scene: &scene,
                        plan,
                    })
                }));
            }
        }
        for (i, r) in runs.into_iter().enumerate() {
            results[i].rates.push(median_rates(t, &r));
            if let Some(x) = results[i].rates.last_mut() {
                x.derive_shares(&mix);
            }
        }
    }
    print_table(&results);
    print_breakdown(&results);
    print_ceiling(&results);
    if let Some(path) = &a.json {
        write_report(path, &a, &scene, &mix, results)?;
    }
    Ok(())
}

fn print_table(results: &[BackendResult]) {
    println!(
        "| backend | threads | build (s) | accel (MiB) | camera (Mrays/s) | bounce (Mrays/s) | shadow (Mrays/s) | render (Msamples/s) |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    for r in results {
        for x in &r.rates {
            println!(
                "| {} | {} | {:.3} | {:.1} | {:.2} | {:.2} | {:.2} | {} |",
                r.backend,
                x.threads,
                r.build_s,
                r.accel_mib,
                x.camera_mrays_s,
                x.bounce_mrays_s,
                x.shadow_mrays_s,
                x.render_msamples_s
                    .map_or("-".into(), |v| format!("{v:.3}"))
            );
        }
    }
    if results.len() == 2 {
        for (a, b) in results[0].rates.iter().zip(&results[1].rates) {
            println!(
                "| {}/{} | {} | {:.2}× | | {:.2}× | {:.2}× | {:.2}× | {} |",
                results[0].backend,
                results[1].backend,
                a.threads,
                results[1].build_s / results[0].build_s.max(1e-9),
                a.camera_mrays_s / b.camera_mrays_s,
                a.bounce_mrays_s / b.bounce_mrays_s,
                a.shadow_mrays_s / b.shadow_mrays_s,
                match (a.render_msamples_s, b.render_msamples_s) {
                    (Some(x), Some(y)) => format!("{:.2}×", x / y),
                    _ => "-".into(),
                }
            );
        }
    }
}

/// Where the render's time goes: raw traversal of its rays against everything else.
fn print_breakdown(results: &[BackendResult]) {
    if results
        .iter()
        .any(|r| r.rates.iter().any(|x| x.render_us_per_sample.is_some()))
    {
        println!();
        println!("| backend | threads | render (µs/sample) | raw traversal (µs/sample) | shading, sampling, film (µs/sample) | traversal share |");
        println!("|---|---:|---:|---:|---:|---:|");
        for r in results {
            for x in &r.rates {
                if let (Some(total), Some(share)) = (x.render_us_per_sample, x.traversal_share) {
                    println!(
                        "| {} | {} | {:.3} | {:.3} | {:.3} | {:.0} % |",
                        r.backend,
                        x.threads,
                        total,
                        x.traversal_us_per_sample,
                        total - x.traversal_us_per_sample,
                        100.0 * share
                    );
                }
            }
        }
    }
}

/// The traversal ceiling (`--ceiling`): each kind of ray's rate per query mode, and the
/// samples/s no renderer tracing this mix through the backend can exceed.
fn print_ceiling(results: &[BackendResult]) {
    if !results
        .iter()
        .any(|r| r.rates.iter().any(|x| x.ceiling.is_some()))
    {
        return;
    }
    println!();
    println!("| backend | threads | camera Mrays/s (single / packets / sorted packets) | bounce | shadow | traversal floor (µs/sample) | ceiling (M samples/s) | render (M samples/s) | render beyond packets' traversal (µs/sample) |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    for r in results {
        for x in &r.rates {
            if let Some(c) = &x.ceiling {
                let modes = |f: fn(&MixRates) -> f64| {
                    format!(
                        "{:.2} / {:.2} / {:.2}",
                        f(&c.single),
                        f(&c.packets),
                        f(&c.sorted_packets)
                    )
                };
                let or_dash = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.3}"));
                println!(
                    "| {} | {} | {} | {} | {} | {:.3} | {:.3} | {} | {} |",
                    r.backend,
                    x.threads,
                    modes(|m| m.camera),
                    modes(|m| m.bounce),
                    modes(|m| m.shadow),
                    c.floor_us_per_sample,
                    c.ceiling_msamples_s,
                    or_dash(x.render_msamples_s),
                    or_dash(c.above_packets_us_per_sample)
                );
            }
        }
    }
}
