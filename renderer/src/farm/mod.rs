//! Render farms: a render cut into pieces that merge to exactly the image of one run.
//!
//! A piece is a [`RenderJob`]: a range of sample indices of every pixel of a crop window
//! of one frame. Samples depend only on (seed, pixel, sample index, dimension) and the
//! film's sums are exact ([`crate::film`]), so pieces that cover samples `0..spp` of every
//! pixel merge ([`merge()`]) to a mean that is bit-identical to a one-process render at
//! `spp`, whatever the division into pieces, passes, checkpoints or threads. (The f64 sums
//! of squares, and so the variance layer, may differ from one run in their last bits.)
//!
//! A piece file ([`piece`]) is an EXR holding the exact per-pixel sums, sums of squares and
//! sample counts, with the [`JobIdentity`] (scene content hash, settings, frame, target
//! spp) and the [`RenderJob`] in its metadata. A checkpoint ([`checkpoint`]) is a piece file
//! that holds fewer samples than its job asks for: a render resumes from it, and a merge
//! with `allow_partial` may use it.

pub mod checkpoint;
pub mod merge;
pub mod piece;

pub use merge::{merge, Gap, Merged};
pub use piece::{read_piece, write_piece, Piece};

use crate::engine::Tile;
use crate::render::RenderJob;
use crate::scene::{Scene, SceneError};
use std::ops::Range;
use std::path::PathBuf;

/// Why a piece, a checkpoint or a merge was refused.
#[derive(Debug, thiserror::Error)]
pub enum FarmError {
    /// Reading or writing a file failed.
    #[error(transparent)]
    Image(#[from] crate::film::ImageError),
    /// The scene's files could not be read for its content hash.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The file is not a piece written by this version of Ember.
    #[error("{}: not an Ember piece or checkpoint: {why}", path.display())]
    NotAPiece {
        /// The file.
        path: PathBuf,
        /// What is missing or malformed.
        why: String,
    },
    /// Two pieces, or a checkpoint and the render resuming from it, are of different
    /// renders.
    #[error("{}: {what} differs from {}'s: {theirs} against {ours}", path.display(), other.display())]
    Mismatch {
        /// The file refused.
        path: PathBuf,
        /// The file (or render) it was compared with.
        other: PathBuf,
        /// Which part of the identity differs ("scene content hash", "settings", ...).
        what: &'static str,
        /// The refused file's value.
        theirs: String,
        /// The other's value.
        ours: String,
    },
    /// Two pieces hold the same samples of the same pixels.
    #[error(
        "{} and {} overlap: both hold samples {}..{} of pixels [{}, {}) × [{}, {})",
        a.display(), b.display(), samples.start, samples.end, pixels.x0, pixels.x1, pixels.y0, pixels.y1
    )]
    Overlap {
        /// One piece.
        a: PathBuf,
        /// The other.
        b: PathBuf,
        /// The pixels both cover.
        pixels: Tile,
        /// The sample indices both hold there.
        samples: Range<u32>,
    },
    /// Samples are missing and the merge was not asked to allow it.
    #[error("the pieces do not cover the image (use --allow-partial to write what there is):\n{}", merge::describe_gaps(.0))]
    Missing(Vec<Gap>),
    /// No pieces were given.
    #[error("no pieces to merge")]
    NoPieces,
}

/// What every piece of one image shares: two pieces merge only when these are equal.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct JobIdentity {
    /// [`Scene::content_hash`]: the scene file and every file it read.
    pub scene_hash: String,
    /// The settings that change a sample's value ([`settings_key`]).
    pub settings: String,
    /// The animation frame (0 for a still).
    pub frame: u32,
    /// Image width and height.
    pub resolution: (u32, u32),
    /// Samples per pixel of the whole image.
    pub spp: u32,
}

impl JobIdentity {
    /// The identity of frame `frame` of `scene` (reads the scene's files for the hash).
    pub fn of(scene: &Scene, frame: u32) -> Result<JobIdentity, SceneError> {
        let s = &scene.settings;
        Ok(JobIdentity {
            scene_hash: scene.content_hash()?,
            settings: settings_key(scene),
            frame,
            resolution: (s.width, s.height),
            spp: s.spp,
        })
    }

    /// The first part of the identity that differs from `o`'s: (what, ours, theirs).
    pub fn difference(&self, o: &JobIdentity) -> Option<(&'static str, String, String)> {
        let res = |r: (u32, u32)| format!("{}x{}", r.0, r.1);
        [
            (
                "scene content hash",
                self.scene_hash.clone(),
                o.scene_hash.clone(),
            ),
            ("settings", self.settings.clone(), o.settings.clone()),
            ("frame", self.frame.to_string(), o.frame.to_string()),
            ("resolution", res(self.resolution), res(o.resolution)),
            ("target spp", self.spp.to_string(), o.spp.to_string()),
        ]
        .into_iter()
        .find(|(_, a, b)| a != b)
    }
}

/// The render settings that change a sample's value, as one canonical line (exposure,
/// threads, engine and backend do not: the engines compute the same samples).
pub fn settings_key(scene: &Scene) -> String {
    let s = &scene.settings;
    format!(
        "seed={} max_depth={} integrator={:?} sampler={:?} roulette={:?} roulette_depth={} texture_filter={} light_choice={}",
        s.seed,
        s.max_depth,
        s.integrator,
        s.sampler,
        s.roulette,
        s.roulette_depth,
        s.texture_filter,
        // As resolved for the scene's lights (`spatial` resolves to power for some).
        scene.lights.sampler().choice()
    )
    .to_lowercase()
}

/// Parses a sample range `A..B` (half-open, `A < B`).
pub fn parse_samples(s: &str) -> Result<Range<u32>, String> {
    let bad = || format!("`{s}`: expected a sample range A..B with A < B, e.g. 0..64");
    let (a, b) = s.split_once("..").ok_or_else(bad)?;
    let (a, b) = (
        a.trim().parse::<u32>().map_err(|_| bad())?,
        b.trim().parse::<u32>().map_err(|_| bad())?,
    );
    if a >= b {
        return Err(bad());
    }
    Ok(a..b)
}

/// Parses a crop window `x0,y0,x1,y1` of an image of `width` × `height` pixels: half-open
/// pixel bounds (integers), or fractions of the image in [0, 1] when any of the four has a
/// decimal point (pbrt's cropwindow order is x0,x1,y0,y1; ours is the corner pair), rounded
/// to pixel edges as pbrt does (`ceil(width · x)`).
pub fn parse_crop(s: &str, width: u32, height: u32) -> Result<Tile, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let bad = |why: &str| {
        format!("`{s}`: {why} (expected x0,y0,x1,y1 in pixels, half-open, or fractions like 0.25,0,0.5,1)")
    };
    if parts.len() != 4 {
        return Err(bad("four numbers are needed"));
    }
    let t = if parts.iter().any(|p| p.contains('.')) {
        let f: Vec<f64> = parts
            .iter()
            .map(|p| p.parse::<f64>().ok().filter(|v| (0.0..=1.0).contains(v)))
            .collect::<Option<_>>()
            .ok_or_else(|| bad("fractions must be numbers in [0, 1]"))?;
        let px = |v: f64, n: u32| (v * n as f64).ceil() as u32;
        Tile {
            x0: px(f[0], width),
            y0: px(f[1], height),
            x1: px(f[2], width),
            y1: px(f[3], height),
        }
    } else {
        let p: Vec<u32> = parts
            .iter()
            .map(|p| p.parse::<u32>().ok())
            .collect::<Option<_>>()
            .ok_or_else(|| bad("pixel bounds must be non-negative integers"))?;
        Tile {
            x0: p[0],
            y0: p[1],
            x1: p[2],
            y1: p[3],
        }
    };
    if !(t.x0 < t.x1 && t.y0 < t.y1 && t.x1 <= width && t.y1 <= height) {
        return Err(bad(&format!(
            "the window [{}, {}) × [{}, {}) is empty or not inside the {width}x{height} image",
            t.x0, t.x1, t.y0, t.y1
        )));
    }
    Ok(t)
}

/// The piece of the `index`-th of `count` equal sample ranges of `0..spp` (the first
/// ranges one sample longer when `count` does not divide `spp`), over the whole image.
pub fn sample_piece(scene: &Scene, index: u32, count: u32) -> RenderJob {
    let spp = scene.settings.spp;
    let at = |i: u32| (spp as u64 * i as u64 / count as u64) as u32;
    RenderJob {
        samples: at(index)..at(index + 1),
        window: Tile::full(scene.settings.width, scene.settings.height),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crops_in_pixels_and_fractions() {
        let t = parse_crop("2,3,10,12", 16, 16).unwrap();
        assert_eq!((t.x0, t.y0, t.x1, t.y1), (2, 3, 10, 12));
        let f = parse_crop("0.25,0,0.5,1.0", 64, 32).unwrap();
        assert_eq!((f.x0, f.y0, f.x1, f.y1), (16, 0, 32, 32));
        for bad in ["1,2,3", "4,0,2,8", "0,0,17,8", "0,0,0.5,1.5", "a,b,c,d"] {
            assert!(parse_crop(bad, 16, 16).is_err(), "{bad}");
        }
    }

    #[test]
    fn sample_ranges() {
        assert_eq!(parse_samples("3..9").unwrap(), 3..9);
        for bad in ["3..3", "9..3", "3", "-1..4", "a..b"] {
            assert!(parse_samples(bad).is_err(), "{bad}");
        }
    }
}
