//! `ember farm`: Slurm batch scripts for a render cut into pieces (`slurm`), and the state
//! of such a render (`status`). The scheduler stays Slurm: Ember only writes scripts,
//! calls `sbatch` when asked, and reads the pieces and checkpoints back.
//!
//! Layout of the farm folder: `farm.json` (what each array task renders), `render.sbatch`
//! (the array job: task i renders piece i with `--checkpoint` and `--resume`, submitted
//! with `--requeue` so a preempted task continues from its checkpoint), `merge.sbatch`
//! (the dependent merge), `README.txt` (how to submit), `pieces/`, `logs/`, and the merged
//! `image.exr`.

use crate::render::{load_scene_arg, parse_resolution};
use crate::UsageError;
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use renderer::accel::backend::AccelKind;
use renderer::farm::checkpoint::checkpoint_path;
use renderer::farm::{read_piece, sample_piece};
use renderer::render::EngineKind;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::process::Command;

/// `ember farm` subcommands.
#[derive(Subcommand, Debug)]
pub enum FarmCommand {
    /// Write an array job (one sample range per task) and a dependent merge job.
    Slurm(SlurmArgs),
    /// Report which pieces of a farm folder are done, in progress or missing.
    Status(StatusArgs),
}

/// Arguments of `ember farm slurm`.
#[derive(Args, Debug)]
pub struct SlurmArgs {
    /// The scene file.
    pub scene: PathBuf,
    /// Pieces: sample ranges of the whole image, one per array task.
    #[arg(long)]
    pub pieces: u32,
    /// The farm folder (created).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Samples per pixel of the whole image (default: the scene's).
    #[arg(long)]
    pub spp: Option<u32>,
    /// Resolution, WIDTHxHEIGHT (default: the scene's).
    #[arg(long, value_parser = parse_resolution)]
    pub res: Option<(u32, u32)>,
    /// Frames A..B (half-open) of the scene's [animation]: every frame is cut into the
    /// same pieces, one array task per (frame, piece). Default: frame 0, or all frames of
    /// an animation.
    #[arg(long, value_parser = renderer::farm::parse_samples, value_name = "A..B")]
    pub frames: Option<std::ops::Range<u32>>,
    /// Seconds between checkpoints of each task.
    #[arg(long, default_value_t = 60.0)]
    pub checkpoint: f64,
    /// Integrator engine of the tasks.
    #[arg(long, default_value_t = EngineKind::default())]
    pub engine: EngineKind,
    /// Traversal backend of the tasks.
    #[arg(long, default_value_t = AccelKind::Embree)]
    pub accel: AccelKind,
    /// Slurm partition (`sbatch --partition`).
    #[arg(long)]
    pub partition: Option<String>,
    /// Time limit per task (`sbatch --time`, e.g. 1:00:00).
    #[arg(long)]
    pub time: Option<String>,
    /// CPUs per task (`sbatch --cpus-per-task`); each task renders on that many threads.
    #[arg(long)]
    pub cpus_per_task: Option<u32>,
    /// Submit with sbatch and print the job ids.
    #[arg(long)]
    pub submit: bool,
}

/// Arguments of `ember farm status`.
#[derive(Args, Debug)]
pub struct StatusArgs {
    /// The farm folder written by `ember farm slurm`.
    pub dir: PathBuf,
}

/// What `farm.json` records.
#[derive(Serialize, Deserialize, Debug)]
struct Manifest {
    scene: PathBuf,
    spp: u32,
    /// The merged image of each frame, relative to the farm folder.
    images: Vec<(u32, PathBuf)>,
    pieces: Vec<PieceEntry>,
}

#[derive(Serialize, Deserialize, Debug)]
struct PieceEntry {
    /// The animation frame.
    frame: u32,
    /// Sample range A..B.
    samples: (u32, u32),
    /// The piece file, relative to the farm folder.
    output: PathBuf,
}

/// Runs `ember farm`.
pub fn run(c: FarmCommand) -> Result<()> {
    match c {
        FarmCommand::Slurm(a) => slurm(a),
        FarmCommand::Status(a) => status(a),
    }
}

/// `'…'` for bash, with embedded quotes escaped.
fn quote(p: &Path) -> String {
    format!("'{}'", p.to_string_lossy().replace('\'', r"'\''"))
}

fn slurm(a: SlurmArgs) -> Result<()> {
    if !(a.checkpoint > 0.0 && a.checkpoint.is_finite()) {
        return Err(UsageError("--checkpoint must be a positive number of seconds".into()).into());
    }
    let mut scene = load_scene_arg(&Some(a.scene.clone()), a.res)?;
    if let Some(spp) = a.spp {
        scene.settings.spp = spp;
    }
    let spp = scene.settings.spp;
    if a.pieces == 0 || a.pieces > spp {
        return Err(UsageError(format!(
            "--pieces must be in 1..={spp} (one sample range of at least one sample per piece)"
        ))
        .into());
    }
    // #SBATCH lines are not parsed by a shell: no quoting can protect these there.
    if std::path::absolute(&a.output)?
        .to_string_lossy()
        .contains(|c: char| c.is_whitespace() || "'\"%\\".contains(c))
    {
        return Err(UsageError(format!(
            "{}: the farm folder's path must not contain spaces, quotes, % or \\ (Slurm's #SBATCH lines cannot quote them)",
            a.output.display()
        ))
        .into());
    }
    std::fs::create_dir_all(a.output.join("pieces"))
        .and_then(|()| std::fs::create_dir_all(a.output.join("logs")))
        .with_context(|| format!("creating {}", a.output.display()))?;
    let dir = std::fs::canonicalize(&a.output)?;
    let scene_path = std::fs::canonicalize(&a.scene)?;
    let ember = std::env::current_exe().context("finding the ember binary")?;
    let frames = match (&a.frames, scene.animation) {
        (Some(f), _) if f.end > scene.frames() => {
            return Err(UsageError(format!(
                "--frames {}..{}: the scene has frames 0..{}",
                f.start,
                f.end,
                scene.frames()
            ))
            .into())
        }
        (Some(f), _) => f.clone(),
        (None, Some(an)) => 0..an.frames,
        (None, None) => 0..1,
    };
    // A still's files are piece-P.exr and image.exr; an animation's fF-pP.exr and
    // image_F.exr (F and P zero-padded to 4 digits).
    let animated = scene.animation.is_some();
    let piece_name = |f: u32, p: u32| match animated {
        true => format!("pieces/f{f:04}-p{p:04}.exr"),
        false => format!("pieces/piece-{p:04}.exr"),
    };
    let image_name = |f: u32| match animated {
        true => format!("image_{f:04}.exr"),
        false => "image.exr".to_string(),
    };
    let mut pieces = Vec::new();
    for f in frames.clone() {
        for p in 0..a.pieces {
            let r = sample_piece(&scene, p, a.pieces).samples;
            pieces.push(PieceEntry {
                frame: f,
                samples: (r.start, r.end),
                output: PathBuf::from(piece_name(f, p)),
            });
        }
    }
    let manifest = Manifest {
        scene: scene_path.clone(),
        spp,
        images: frames
            .clone()
            .map(|f| (f, PathBuf::from(image_name(f))))
            .collect(),
        pieces,
    };
    let tasks = manifest.pieces.len();
    let mut sbatch = String::new();
    if let Some(p) = &a.partition {
        sbatch += &format!("#SBATCH --partition={p}\n");
    }
    if let Some(t) = &a.time {
        sbatch += &format!("#SBATCH --time={t}\n");
    }
    if let Some(c) = a.cpus_per_task {
        sbatch += &format!("#SBATCH --cpus-per-task={c}\n");
    }
    let (w, h) = (scene.settings.width, scene.settings.height);
    let column = |f: &dyn Fn(&PieceEntry) -> String| {
        manifest.pieces.iter().map(f).collect::<Vec<_>>().join(" ")
    };
    let render = format!(
        "#!/bin/bash\n\
         # Ember render farm: array task i renders frame frames[i], sample range ranges[i] of\n\
         # {spp} spp of the whole image. A preempted or requeued task gets SIGTERM, writes its\n\
         # checkpoint (exit 75) and, run again by Slurm, continues from it (--resume).\n\
         #SBATCH --job-name=ember-render\n\
         #SBATCH --array=0-{last}\n\
         #SBATCH --requeue\n\
         #SBATCH --open-mode=append\n\
         #SBATCH --output={raw}/logs/task-%a.out\n\
         {sbatch}\
         set -euo pipefail\n\
         dir={dir}\n\
         frames=({frames})\n\
         ranges=({ranges})\n\
         outputs=({outputs})\n\
         i=$SLURM_ARRAY_TASK_ID\n\
         echo \"task $i (restart ${{SLURM_RESTART_COUNT:-0}}): frame ${{frames[$i]}}, samples ${{ranges[$i]}}\"\n\
         exec {ember} render {scene} --spp {spp} --res {w}x{h} --engine {engine} --accel {accel} \\\n\
         \x20   --frame \"${{frames[$i]}}\" --samples \"${{ranges[$i]}}\" --checkpoint {ck} --resume \\\n\
         \x20   --threads \"${{SLURM_CPUS_PER_TASK:-1}}\" -q -o \"$dir/${{outputs[$i]}}\"\n",
        last = tasks - 1,
        raw = dir.display(),
        dir = quote(&dir),
        frames = column(&|p| p.frame.to_string()),
        ranges = column(&|p| format!("{}..{}", p.samples.0, p.samples.1)),
        outputs = column(&|p| p.output.display().to_string()),
        ember = quote(&ember),
        scene = quote(&scene_path),
        engine = a.engine,
        accel = a.accel,
        ck = a.checkpoint,
    );
    let merges: String = manifest
        .images
        .iter()
        .map(|(f, img)| {
            let parts: Vec<String> = manifest
                .pieces
                .iter()
                .filter(|p| p.frame == *f)
                .map(|p| format!("\"$dir/{}\"", p.output.display()))
                .collect();
            format!(
                "{} merge \"$dir/{}\" {}\n",
                quote(&ember),
                img.display(),
                parts.join(" ")
            )
        })
        .collect();
    let merge = format!(
        "#!/bin/bash\n\
         # Ember render farm: merges each frame's pieces once every array task has succeeded.\n\
         #SBATCH --job-name=ember-merge\n\
         #SBATCH --output={raw}/logs/merge.out\n\
         {partition}\
         set -euo pipefail\n\
         dir={dir}\n\
         {merges}",
        raw = dir.display(),
        dir = quote(&dir),
        partition = a
            .partition
            .as_ref()
            .map(|p| format!("#SBATCH --partition={p}\n"))
            .unwrap_or_default(),
    );
    let submit_line = format!(
        "ARRAY=$(sbatch --parsable {d}/render.sbatch) && sbatch --dependency=afterok:$ARRAY {d}/merge.sbatch",
        d = quote(&dir)
    );
    let readme = format!(
        "Ember render farm for {} ({w}x{h}, {spp} spp, frames {}..{}, {} pieces per frame).\n\
         Submit:\n  {submit_line}\n\
         (or: ember farm slurm ... --submit). Progress: ember farm status {}\n\
         The merged images: {}/image*.exr\n",
        scene_path.display(),
        frames.start,
        frames.end,
        a.pieces,
        dir.display(),
        dir.display()
    );
    for (name, text) in [
        ("render.sbatch", render),
        ("merge.sbatch", merge),
        ("README.txt", readme),
        ("farm.json", serde_json::to_string_pretty(&manifest)?),
    ] {
        std::fs::write(dir.join(name), text).with_context(|| format!("writing {name}"))?;
    }
    println!(
        "wrote {}/render.sbatch ({tasks} tasks: frames {}..{}, {} pieces of {spp} spp each), merge.sbatch, README.txt",
        dir.display(),
        frames.start,
        frames.end,
        a.pieces
    );
    if !a.submit {
        println!("submit with:\n  {submit_line}");
        return Ok(());
    }
    let sbatch = |args: &[&str]| -> Result<String> {
        let o = Command::new("sbatch")
            .args(args)
            .output()
            .context("running sbatch (is Slurm installed?)")?;
        if !o.status.success() {
            anyhow::bail!(
                "sbatch {}: {}",
                args.join(" "),
                String::from_utf8_lossy(&o.stderr).trim()
            );
        }
        // --parsable prints `id` or `id;cluster`.
        let out = String::from_utf8_lossy(&o.stdout);
        Ok(out.trim().split(';').next().unwrap_or_default().to_string())
    };
    let render_path = dir.join("render.sbatch");
    let array = sbatch(&["--parsable", &render_path.to_string_lossy()])?;
    let merge_path = dir.join("merge.sbatch");
    let merge = sbatch(&[
        "--parsable",
        &format!("--dependency=afterok:{array}"),
        &merge_path.to_string_lossy(),
    ])?;
    println!(
        "submitted array job {array} ({tasks} tasks: {} frames × {} pieces) and merge job {merge} (after {array})",
        frames.len(),
        a.pieces
    );
    Ok(())
}

fn status(a: StatusArgs) -> Result<()> {
    let path = a.dir.join("farm.json");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| UsageError(format!("{}: {e} (not a farm folder?)", path.display())))?;
    let m: Manifest =
        serde_json::from_str(&text).map_err(|e| UsageError(format!("{}: {e}", path.display())))?;
    let (mut done, mut running, mut missing, mut reached) = (0, 0, 0, 0u64);
    for (i, p) in m.pieces.iter().enumerate() {
        let out = a.dir.join(&p.output);
        let want = p.samples.1 - p.samples.0;
        let line = match read_piece(&out) {
            Ok(piece) if piece.is_complete() => {
                done += 1;
                reached += want as u64;
                "done".to_string()
            }
            _ => match read_piece(&checkpoint_path(&out)) {
                Ok(c) => {
                    running += 1;
                    let held = c.film.spp();
                    reached += held as u64;
                    format!("running (checkpoint: {held} of {want} samples)")
                }
                Err(_) => {
                    missing += 1;
                    "missing".to_string()
                }
            },
        };
        println!(
            "task {i}: frame {}, samples {}..{}: {line}",
            p.frame, p.samples.0, p.samples.1
        );
    }
    let frames = m.images.len().max(1) as u64;
    let merged = m
        .images
        .iter()
        .filter(|(_, img)| a.dir.join(img).exists())
        .count();
    println!(
        "{done} done, {running} running, {missing} missing; {:.1} of {} spp reached per frame ({:.0} %); {merged} of {} frames merged",
        reached as f64 / frames as f64,
        m.spp,
        100.0 * reached as f64 / (m.spp as u64 * frames).max(1) as f64,
        m.images.len()
    );
    Ok(())
}
