//! `ember converge`: speed against error. Renders each configuration at each step of an
//! spp (or time) ladder, with K independent seeds, measures wall time and the error
//! against a reference, and writes `samples.csv`, `summary.csv`, `fit.json` and `plot.png`.
//!
//! - Error: relMSE (and relative RMSE = sqrt(relMSE)) against the reference, with the
//!   reference's own noise removed when it has a variance layer (`ember render --variance`).
//! - Fit: least-squares slope of log rel-RMSE against log spp and against log time, with a
//!   95 % interval; an unbiased estimator with the independent sampler has slope −0.5.
//! - Efficiency: 1 / (relMSE × time) at the last step.
//! - Bias: from the K runs of a step, per pixel, (mean − ref)² − s²/K − Var(ref) has the
//!   squared bias as expectation; its relative mean over pixels is reported with its
//!   standard error, so an unbiased configuration shows an estimate consistent with zero.

use crate::UsageError;
use anyhow::{Context, Result};
use clap::Args;
use renderer::accel::backend::{AccelKind, AccelTask, Backend};
use renderer::accel::{Accel, BuildOptions};
use renderer::film::{read_exr, RgbImage};
use renderer::light::{EnvSampling, LightChoice};
use renderer::metrics::{compare_pixels, fit_line, LineFit, REL_EPSILON};
use renderer::render::{render_kind, EngineKind, RenderControl};
use renderer::sampler::SamplerKind;
use renderer::scene::{IntegratorKind, RouletteKind, Scene, DEFAULT_ROULETTE_DEPTH};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Duration;

/// Arguments of `ember converge`.
#[derive(Args, Debug)]
pub struct ConvergeArgs {
    /// The scene (the built-in Cornell box when omitted).
    pub scene: Option<PathBuf>,
    /// The reference image (EXR, ideally with `--variance`), at the resolution used here.
    #[arg(long)]
    pub reference: PathBuf,
    /// Samples per pixel of each step.
    #[arg(long, value_delimiter = ',', default_values_t = [1u32, 2, 4, 8, 16, 32, 64])]
    pub spp_ladder: Vec<u32>,
    /// Seconds of each step instead (time-limited renders; spp reached is recorded).
    #[arg(long, value_delimiter = ',')]
    pub time_ladder: Vec<f64>,
    /// Independent runs (seeds) per step.
    #[arg(long, default_value_t = 4)]
    pub runs: u32,
    /// One setting to vary: integrator=bsdf,nee,mis | roulette=off,throughput,0.95 |
    /// sampler=independent,sobol | accel=embree,bvh | engine=path,wavefront |
    /// env_sampling=importance,uniform (how an environment map is sampled) |
    /// light_choice=spatial,power (how the light to sample is chosen).
    #[arg(long)]
    pub vary: Option<String>,
    /// Sampler of every configuration (unless `--vary sampler=...`).
    #[arg(long)]
    pub sampler: Option<SamplerKind>,
    /// Resolution (must match the reference), WxH.
    #[arg(long, value_parser = crate::render::parse_resolution)]
    pub res: Option<(u32, u32)>,
    /// Worker threads (default: all).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Output directory.
    #[arg(short, long)]
    pub output: PathBuf,
}

#[derive(Clone, Debug)]
struct Config {
    label: String,
    accel: AccelKind,
    engine: EngineKind,
    apply: fn(&mut Scene, &str),
    value: String,
}

fn parse_vary(v: &Option<String>) -> Result<Vec<Config>> {
    let none = || Config {
        label: "default".into(),
        accel: AccelKind::Embree,
        engine: EngineKind::default(),
        apply: |_, _| {},
        value: String::new(),
    };
    let Some(v) = v else { return Ok(vec![none()]) };
    let (key, values) = v
        .split_once('=')
        .ok_or_else(|| UsageError(format!("--vary `{v}`: expected KEY=V1,V2,...")))?;
    let apply: fn(&mut Scene, &str) = match key {
        "integrator" => |s, v| s.settings.integrator = v.parse().unwrap_or_default(),
        "roulette" => |s, v| s.settings.roulette = v.parse().unwrap_or_default(),
        "sampler" => |s, v| s.settings.sampler = v.parse().unwrap_or_default(),
        "roulette_depth" => |s, v| {
            s.settings.roulette_depth = v.parse().unwrap_or(DEFAULT_ROULETTE_DEPTH)
        },
        "light_choice" => |s, v| s.set_light_choice(v.parse().unwrap_or_default()),
        "env_sampling" => |s, v| {
            s.lights
                .set_environment_sampling(v.parse().unwrap_or_default())
        },
        "accel" | "engine" => |_, _| {},
        _ => {
            return Err(UsageError(format!(
                "--vary: unknown key `{key}` (integrator, roulette, roulette_depth, sampler, accel, engine, env_sampling, light_choice)"
            ))
            .into())
        }
    };
    values
        .split(',')
        .map(|val| {
            let ok = match key {
                "integrator" => val.parse::<IntegratorKind>().is_ok(),
                "roulette" => val.parse::<RouletteKind>().is_ok(),
                "sampler" => val.parse::<SamplerKind>().is_ok(),
                "engine" => val.parse::<EngineKind>().is_ok(),
                "roulette_depth" => val.parse::<u32>().is_ok(),
                "env_sampling" => val.parse::<EnvSampling>().is_ok(),
                "light_choice" => val.parse::<LightChoice>().is_ok(),
                _ => val.parse::<AccelKind>().is_ok(),
            };
            if !ok {
                return Err(UsageError(format!("--vary {key}: invalid value `{val}`")).into());
            }
            Ok(Config {
                label: format!("{key}={val}"),
                accel: val.parse().unwrap_or_default(),
                engine: val.parse().unwrap_or_default(),
                apply,
                value: val.to_string(),
            })
        })
        .collect()
}

#[derive(Serialize, Clone)]
struct Sample {
    config: String,
    step: usize,
    run: u32,
    spp: u32,
    seconds: f64,
    rays: u64,
    relmse: f64,
    rmse: f64,
    mape: f64,
}

#[derive(Serialize, Clone)]
struct StepSummary {
    config: String,
    step: usize,
    spp: f64,
    seconds: f64,
    relmse: f64,
    relmse_se: f64,
    efficiency: f64,
    bias2_rel: f64,
    bias2_rel_se: f64,
}

#[derive(Serialize)]
struct ConfigFit {
    config: String,
    rel_rmse_vs_spp: Option<LineFit>,
    rel_rmse_vs_time: Option<LineFit>,
    efficiency_last_step: f64,
    bias2_rel_last_step: f64,
    bias2_rel_se_last_step: f64,
}

/// Per-pixel squared bias estimate (relative) from K runs, with its standard error.
fn bias_estimate(images: &[Vec<glam::Vec3>], reference: &RgbImage) -> (f64, f64) {
    let k = images.len() as f64;
    if k < 2.0 {
        return (f64::NAN, f64::NAN);
    }
    let grey = |c: glam::Vec3| c.element_sum() as f64 / 3.0;
    let n = reference.pixels.len();
    let mut d = Vec::with_capacity(n);
    for i in 0..n {
        let xs: Vec<f64> = images.iter().map(|im| grey(im[i])).collect();
        let m = xs.iter().sum::<f64>() / k;
        let s2 = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (k - 1.0);
        let r = grey(reference.pixels[i]);
        let vr = reference.variance.as_ref().map_or(0.0, |v| grey(v[i]));
        d.push(((m - r).powi(2) - s2 / k - vr) / (r * r + REL_EPSILON));
    }
    let mean = d.iter().sum::<f64>() / n as f64;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0).max(1.0);
    (mean, (var / n as f64).sqrt())
}

/// What every configuration is measured against.
struct Study<'a> {
    args: &'a ConvergeArgs,
    reference: &'a RgbImage,
    pool: &'a rayon::ThreadPool,
}

/// The measurements so far.
#[derive(Default)]
struct Results {
    samples: Vec<Sample>,
    summary: Vec<StepSummary>,
}

/// [`run_config`] as a task for whichever backend the configuration uses.
struct RunConfig<'a> {
    scene: &'a Scene,
    cfg: &'a Config,
    study: &'a Study<'a>,
    out: &'a mut Results,
}

impl AccelTask for RunConfig<'_> {
    type Output = ();
    fn run<A: Accel>(self, accel: &A) {
        run_config(self.scene, accel, self.cfg, self.study, self.out);
    }
}

fn run_config<A: Accel>(scene: &Scene, accel: &A, cfg: &Config, study: &Study, out: &mut Results) {
    let (a, reference, pool) = (study.args, study.reference, study.pool);
    let steps: Vec<(u32, Option<f64>)> = if a.time_ladder.is_empty() {
        a.spp_ladder.iter().map(|&s| (s, None)).collect()
    } else {
        a.time_ladder
            .iter()
            .map(|&t| (u32::MAX / 2, Some(t)))
            .collect()
    };
    // One copy of the scene per configuration; runs only change its settings.
    let mut s = scene.clone();
    (cfg.apply)(&mut s, &cfg.value);
    for (step, (spp, time)) in steps.into_iter().enumerate() {
        let mut images = Vec::new();
        let mut rows = Vec::new();
        for run in 0..a.runs.max(1) {
            s.settings.spp = spp;
            // Independent seeds per run and step.
            s.settings.seed = 1_000_003 * run as u64 + 7919 * step as u64 + 17;
            let control = RenderControl {
                time_limit: time.map(Duration::from_secs_f64),
                ..RenderControl::default()
            };
            let (film, stats) = pool.install(|| render_kind(&s, accel, cfg.engine, &control));
            let mean = film.mean();
            let m =
                compare_pixels(&mean, reference, film.resolution()).expect("sizes checked before");
            rows.push(Sample {
                config: cfg.label.clone(),
                step,
                run,
                spp: film.spp(),
                seconds: stats.time.as_secs_f64(),
                rays: stats.rays.intersect + stats.rays.shadow,
                relmse: m.relmse,
                rmse: m.rmse,
                mape: m.mape,
            });
            images.push(mean);
        }
        let k = rows.len() as f64;
        let avg = |f: fn(&Sample) -> f64| rows.iter().map(f).sum::<f64>() / k;
        let relmse = avg(|r| r.relmse);
        let relmse_se = (rows
            .iter()
            .map(|r| (r.relmse - relmse).powi(2))
            .sum::<f64>()
            / (k - 1.0).max(1.0)
            / k)
            .sqrt();
        let seconds = avg(|r| r.seconds);
        let (b, bse) = bias_estimate(&images, reference);
        eprintln!(
            "{}: step {step}: {:.0} spp, {:.3} s, relMSE {:.3e}",
            cfg.label,
            avg(|r| r.spp as f64),
            seconds,
            relmse
        );
        out.summary.push(StepSummary {
            config: cfg.label.clone(),
            step,
            spp: avg(|r| r.spp as f64),
            seconds,
            relmse,
            relmse_se,
            efficiency: 1.0 / (relmse * seconds).max(1e-300),
            bias2_rel: b,
            bias2_rel_se: bse,
        });
        out.samples.extend(rows);
    }
}

fn csv<T: Serialize>(rows: &[T]) -> Result<String> {
    let mut out = String::new();
    for (i, r) in rows.iter().enumerate() {
        let v = serde_json::to_value(r)?;
        let obj = v.as_object().expect("rows are structs");
        if i == 0 {
            let _ = writeln!(out, "{}", obj.keys().cloned().collect::<Vec<_>>().join(","));
        }
        let _ = writeln!(
            out,
            "{}",
            obj.values()
                .map(|x| x.to_string().trim_matches('"').to_string())
                .collect::<Vec<_>>()
                .join(",")
        );
    }
    Ok(out)
}

/// Slopes of the relative RMSE against spp and time, and the last step's figures, of
/// configuration `c`.
fn fit(c: &Config, summary: &[StepSummary]) -> ConfigFit {
    let rows: Vec<&StepSummary> = summary.iter().filter(|s| s.config == c.label).collect();
    let ly: Vec<f64> = rows
        .iter()
        .map(|s| 0.5 * s.relmse.max(1e-300).log10())
        .collect();
    let lspp: Vec<f64> = rows.iter().map(|s| s.spp.log10()).collect();
    let lt: Vec<f64> = rows.iter().map(|s| s.seconds.max(1e-9).log10()).collect();
    let last = rows.last();
    ConfigFit {
        config: c.label.clone(),
        rel_rmse_vs_spp: fit_line(&lspp, &ly),
        rel_rmse_vs_time: fit_line(&lt, &ly),
        efficiency_last_step: last.map_or(f64::NAN, |s| s.efficiency),
        bias2_rel_last_step: last.map_or(f64::NAN, |s| s.bias2_rel),
        bias2_rel_se_last_step: last.map_or(f64::NAN, |s| s.bias2_rel_se),
    }
}

/// Runs `ember converge`.
pub fn run(a: ConvergeArgs) -> Result<()> {
    let mut scene = crate::render::load_scene_arg(&a.scene, a.res)?;
    if let Some(k) = a.sampler {
        scene.settings.sampler = k;
    }
    let reference = read_exr(&a.reference).map_err(|e| UsageError(e.to_string()))?;
    if (reference.width, reference.height) != (scene.settings.width, scene.settings.height) {
        return Err(UsageError(format!(
            "reference is {}x{}, renders are {}x{} (use --res)",
            reference.width, reference.height, scene.settings.width, scene.settings.height
        ))
        .into());
    }
    if a.time_ladder.is_empty() && a.spp_ladder.contains(&0) {
        return Err(UsageError("--spp-ladder values must be at least 1".into()).into());
    }
    let configs = parse_vary(&a.vary)?;
    std::fs::create_dir_all(&a.output)
        .with_context(|| format!("creating {}", a.output.display()))?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads.unwrap_or(0))
        .build()?;
    // Each backend the study varies over, built once.
    let mut backends: Vec<Backend> = Vec::new();
    for cfg in &configs {
        if !backends.iter().any(|b| b.kind() == cfg.accel) {
            let b = Backend::build(cfg.accel, &scene.geometry, &BuildOptions::default(), 0)
                .with_context(|| format!("building the {} scene", cfg.accel))?;
            backends.push(b);
        }
    }
    let study = Study {
        args: &a,
        reference: &reference,
        pool: &pool,
    };
    let mut results = Results::default();
    for cfg in &configs {
        if let Some(b) = backends.iter().find(|b| b.kind() == cfg.accel) {
            b.run(RunConfig {
                scene: &scene,
                cfg,
                study: &study,
                out: &mut results,
            });
        }
    }
    let Results { samples, summary } = results;
    let fits: Vec<ConfigFit> = configs.iter().map(|c| fit(c, &summary)).collect();
    let out = &a.output;
    std::fs::write(out.join("samples.csv"), csv(&samples)?)?;
    std::fs::write(out.join("summary.csv"), csv(&summary)?)?;
    std::fs::write(out.join("fit.json"), serde_json::to_string_pretty(&fits)?)?;
    crate::plot::error_plot(&out.join("plot.png"), &summary, |s| {
        (s.config.clone(), s.spp, s.seconds, s.relmse)
    })
    .context("drawing plot.png")?;
    for f in &fits {
        println!(
            "{}: slope vs spp {}, vs time {}, efficiency {:.3e}, bias² (rel) {:.2e} ± {:.2e}",
            f.config,
            f.rel_rmse_vs_spp.map_or("-".into(), |l| format!(
                "{:.3} ± {:.3}",
                l.slope, l.slope_ci95
            )),
            f.rel_rmse_vs_time.map_or("-".into(), |l| format!(
                "{:.3} ± {:.3}",
                l.slope, l.slope_ci95
            )),
            f.efficiency_last_step,
            f.bias2_rel_last_step,
            f.bias2_rel_se_last_step
        );
    }
    Ok(())
}
