//! The `ember` command line: argument parsing, progress and reporting over `renderer`.
//!
//! Exit codes: 0 success, 1 runtime error, 2 scene or usage error (also: pieces that do
//! not merge), [`EXIT_TERMINATED`] (75) stopped by SIGTERM after writing a checkpoint.
#![deny(unsafe_code)]

mod bench;
mod check;
mod converge;
mod diff;
mod export;
mod farm;
mod merge;
mod plot;
mod render;

use clap::{Parser, Subcommand};
use renderer::scene::SceneError;
use std::process::ExitCode;

/// Ember: an offline path tracer on Intel Embree.
#[derive(Parser, Debug)]
#[command(name = "ember", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Render a scene (the built-in Cornell box when no scene is given).
    Render(render::RenderArgs),
    /// Validate a scene without rendering and print a summary.
    Check(check::CheckArgs),
    /// Measure the traversal backends on the path tracer's ray mix.
    Bench(bench::BenchArgs),
    /// Error metrics of an image against a reference.
    Diff(diff::DiffArgs),
    /// Speed against error: render a ladder of spp or time per configuration.
    Converge(converge::ConvergeArgs),
    /// Write the loaded scene's meshes (PLY) and materials (JSON) for other renderers.
    Export(export::ExportArgs),
    /// Merge pieces (`render --samples/--crop`) into one image.
    Merge(merge::MergeArgs),
    /// Render farms: write (and submit) Slurm jobs, report on them.
    #[command(subcommand)]
    Farm(farm::FarmCommand),
}

/// An error that is the user's input (exit code 2) rather than a runtime failure.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

/// The exit code of a render stopped by SIGTERM after it wrote its checkpoint (75, BSD's
/// `EX_TEMPFAIL`: try again later, with `--resume`).
pub const EXIT_TERMINATED: u8 = 75;

/// A render was stopped by SIGTERM and wrote a checkpoint (exit [`EXIT_TERMINATED`]).
#[derive(Debug, thiserror::Error)]
#[error("stopped by SIGTERM")]
pub struct Terminated;

/// Runs the command line and maps errors to exit codes.
pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    let result = match cli.command {
        Command::Render(a) => render::run(a),
        Command::Check(a) => check::run(a),
        Command::Export(a) => export::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Diff(a) => diff::run(a),
        Command::Converge(a) => converge::run(a),
        Command::Merge(a) => merge::run(a),
        Command::Farm(c) => farm::run(c),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.downcast_ref::<Terminated>().is_some() => ExitCode::from(EXIT_TERMINATED),
        Err(e) => {
            eprintln!("error: {e:#}");
            let input = e.chain().any(|c| {
                c.downcast_ref::<UsageError>().is_some()
                    || matches!(
                        c.downcast_ref::<SceneError>(),
                        Some(SceneError::Invalid { .. } | SceneError::Io { .. })
                    )
            });
            ExitCode::from(if input { 2 } else { 1 })
        }
    }
}
