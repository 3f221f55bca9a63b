//! `ember diff A.exr B.exr`: error metrics of A against the reference B, and an optional
//! false-colour error image.

use crate::UsageError;
use anyhow::{Context, Result};
use clap::Args;
use renderer::film::read_exr;
use renderer::metrics::{compare, REL_EPSILON, TRIM_FRACTION};
use std::path::PathBuf;

/// Arguments of `ember diff`.
#[derive(Args, Debug)]
pub struct DiffArgs {
    /// The image to judge (EXR).
    pub image: PathBuf,
    /// The reference (EXR; its variance layer, if any, is taken into account).
    pub reference: PathBuf,
    /// Metrics to print (default: all): mean, rmse, relmse, mape.
    #[arg(long, value_delimiter = ',')]
    pub metric: Vec<String>,
    /// Write a false-colour PNG of the per-pixel relative error (blue 0 → red ≥ 1).
    #[arg(long)]
    pub error_png: Option<PathBuf>,
    /// Only check that the two images' R, G, B values are identical bit for bit (exit 1
    /// when they are not), e.g. a merge of pieces against a one-process render.
    #[arg(long)]
    pub exact: bool,
}

/// Runs `ember diff`.
pub fn run(a: DiffArgs) -> Result<()> {
    let img = read_exr(&a.image).map_err(|e| UsageError(e.to_string()))?;
    let reference = read_exr(&a.reference).map_err(|e| UsageError(e.to_string()))?;
    if a.exact {
        return exact(&img, &reference);
    }
    let m = compare(&img, &reference).map_err(|e| UsageError(e.to_string()))?;
    let all = a.metric.is_empty();
    let want = |k: &str| all || a.metric.iter().any(|m| m == k);
    for k in &a.metric {
        if !["mean", "rmse", "relmse", "mape"].contains(&k.as_str()) {
            return Err(
                UsageError(format!("unknown metric `{k}` (mean, rmse, relmse, mape)")).into(),
            );
        }
    }
    if want("mean") {
        println!(
            "mean: {:.6} vs reference {:.6} ({:+.3} %)",
            m.mean, m.reference_mean, m.mean_difference_percent
        );
    }
    if want("rmse") {
        println!("rmse: {:.6e}", m.rmse);
    }
    if want("relmse") {
        println!(
            "relmse: {:.6e} (ε = {REL_EPSILON}, top {} % of pixels trimmed{})",
            m.relmse,
            100.0 * TRIM_FRACTION,
            if reference.variance.is_some() {
                ", reference noise subtracted"
            } else {
                ""
            }
        );
    }
    if want("mape") {
        println!("mape: {:.6}", m.mape);
    }
    if let Some(path) = &a.error_png {
        let bytes: Vec<u8> = img
            .pixels
            .iter()
            .zip(&reference.pixels)
            .flat_map(|(x, r)| {
                let (x, r) = (x.element_sum() / 3.0, r.element_sum() / 3.0);
                let e = ((x - r).abs() / (r.abs() + REL_EPSILON as f32)).clamp(0.0, 1.0);
                // Blue → green → red.
                let c = if e < 0.5 {
                    [0.0, 2.0 * e, 1.0 - 2.0 * e]
                } else {
                    [2.0 * e - 1.0, 2.0 - 2.0 * e, 0.0]
                };
                c.map(|v| (v * 255.0 + 0.5) as u8)
            })
            .collect();
        image::RgbImage::from_raw(img.width, img.height, bytes)
            .expect("width·height·3 bytes")
            .save(path)
            .with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// `--exact`: R, G, B bit for bit.
fn exact(img: &renderer::film::RgbImage, reference: &renderer::film::RgbImage) -> Result<()> {
    if (img.width, img.height) != (reference.width, reference.height) {
        anyhow::bail!(
            "the images differ in size: {}x{} against {}x{}",
            img.width,
            img.height,
            reference.width,
            reference.height
        );
    }
    let bits = |c: &renderer::math::Rgb| c.to_array().map(f32::to_bits);
    let differ: Vec<usize> = (0..img.pixels.len())
        .filter(|&i| bits(&img.pixels[i]) != bits(&reference.pixels[i]))
        .collect();
    match differ.first() {
        None => {
            println!("identical: all {} pixels bit for bit", img.pixels.len());
            Ok(())
        }
        Some(&i) => anyhow::bail!(
            "{} of {} pixels differ; the first at ({}, {}): {:?} against {:?}",
            differ.len(),
            img.pixels.len(),
            i as u32 % img.width,
            i as u32 / img.width,
            img.pixels[i],
            reference.pixels[i]
        ),
    }
}
