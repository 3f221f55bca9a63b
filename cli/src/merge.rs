//! `ember merge OUT PIECES...`: combines pieces (`ember render --samples/--crop`) into the
//! final image; refuses mixed or overlapping pieces and reports what is missing.

use crate::UsageError;
use anyhow::Result;
use clap::Args;
use renderer::farm::{merge, read_piece, FarmError};
use renderer::film::check_writable;
use std::path::PathBuf;

/// Arguments of `ember merge`.
#[derive(Args, Debug)]
pub struct MergeArgs {
    /// The merged image (.exr).
    pub output: PathBuf,
    /// The pieces (and, with --allow-partial, checkpoints).
    #[arg(required = true)]
    pub pieces: Vec<PathBuf>,
    /// Also write the per-pixel variance of the mean.
    #[arg(long)]
    pub variance: bool,
    /// Write what the pieces hold even when samples or pixels are missing (each pixel's
    /// true spp goes into an `spp` channel when they differ).
    #[arg(long)]
    pub allow_partial: bool,
}

/// Runs `ember merge`.
pub fn run(a: MergeArgs) -> Result<()> {
    if !a
        .output
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("exr"))
    {
        return Err(UsageError(format!(
            "{}: the merged image must be .exr",
            a.output.display()
        ))
        .into());
    }
    check_writable(&a.output).map_err(|e| UsageError(e.to_string()))?;
    // Every refusal is about the input: exit 2.
    let usage = |e: FarmError| anyhow::Error::new(UsageError(e.to_string()));
    let mut pieces = Vec::with_capacity(a.pieces.len());
    for p in &a.pieces {
        pieces.push((p.clone(), read_piece(p).map_err(usage)?));
    }
    let merged = merge(&pieces).map_err(usage)?;
    if !merged.gaps.is_empty() {
        let e = FarmError::Missing(merged.gaps.clone());
        if !a.allow_partial {
            return Err(usage(e));
        }
        eprintln!("warning: {e}");
    }
    let id = &merged.identity;
    let meta = vec![
        ("scene_hash".to_string(), id.scene_hash.clone()),
        ("settings".to_string(), id.settings.clone()),
        ("frame".to_string(), id.frame.to_string()),
        ("target_spp".to_string(), id.spp.to_string()),
        ("pieces".to_string(), pieces.len().to_string()),
        ("version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
    ];
    merged.write(&a.output, &meta, a.variance)?;
    let (min, max) = merged.spp_range();
    eprintln!(
        "merged {} pieces into {} ({}x{}, {})",
        pieces.len(),
        a.output.display(),
        id.resolution.0,
        id.resolution.1,
        if min == max {
            format!("{min} spp")
        } else {
            format!("{min} to {max} spp per pixel, of {}", id.spp)
        }
    );
    Ok(())
}
