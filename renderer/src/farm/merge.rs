//! Merging pieces: exact sums added, overlaps refused, gaps found.
//!
//! The sums are exact integers, so the merged mean is the one-run mean bit for bit. The
//! sums of squares (f64) are added in a fixed order (pieces sorted by first sample, then
//! window), so a merge of the same pieces always gives the same variance.

use super::{FarmError, JobIdentity, Piece};
use crate::engine::Tile;
use crate::film::{
    mean_of, rgb_channels, variance_of_mean, write_atomically, write_exr_channels, FixedSum,
    Metadata,
};
use crate::math::Rgb;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Samples missing from a rectangle of pixels.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Gap {
    /// The pixels.
    pub pixels: Tile,
    /// The sample indices of `0..spp` no piece holds there.
    pub samples: Vec<Range<u32>>,
}

/// Describes gaps, one line each.
pub fn describe_gaps(gaps: &[Gap]) -> String {
    gaps.iter()
        .map(|g| {
            let p = &g.pixels;
            let r: Vec<String> = g
                .samples
                .iter()
                .map(|r| format!("{}..{}", r.start, r.end))
                .collect();
            format!(
                "  pixels [{}, {}) × [{}, {}): samples {} missing",
                p.x0,
                p.x1,
                p.y0,
                p.y1,
                r.join(", ")
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The merge of some pieces of one render.
#[derive(Clone, Debug)]
pub struct Merged {
    /// The render.
    pub identity: JobIdentity,
    /// Exact sums per pixel.
    pub sum: Vec<FixedSum>,
    /// Sums of squares per pixel.
    pub sum_sq: Vec<[f64; 3]>,
    /// Samples per pixel.
    pub count: Vec<u32>,
    /// What no piece holds (empty when the pieces cover `0..spp` of every pixel).
    pub gaps: Vec<Gap>,
}

impl Merged {
    /// Mean per pixel (zero where no samples are).
    pub fn mean(&self) -> Vec<Rgb> {
        self.sum
            .iter()
            .zip(&self.count)
            .map(|(s, &n)| mean_of(s, n))
            .collect()
    }

    /// Variance of the mean per pixel.
    pub fn variance_of_mean(&self) -> Vec<Rgb> {
        (0..self.sum.len())
            .map(|i| variance_of_mean(&self.sum[i], &self.sum_sq[i], self.count[i]))
            .collect()
    }

    /// The fewest and most samples any pixel has.
    pub fn spp_range(&self) -> (u32, u32) {
        let min = self.count.iter().copied().min().unwrap_or(0);
        (min, self.count.iter().copied().max().unwrap_or(0))
    }

    /// Writes the merged image to `path` (EXR) atomically: the mean, the variance layer
    /// with `variance`, and, when pixels have different sample counts, a `spp` channel
    /// (u32) with the true count of each pixel. `metadata` gets `spp` (the count, or the
    /// fewest when they differ) and `spp_per_pixel` (`uniform` or `channel spp, min..max`).
    pub fn write(&self, path: &Path, metadata: &Metadata, variance: bool) -> Result<(), FarmError> {
        use exr::prelude::*;
        let (min, max) = self.spp_range();
        let mut meta = metadata.clone();
        meta.push(("spp".into(), min.to_string()));
        meta.push((
            "spp_per_pixel".into(),
            if min == max {
                "uniform".into()
            } else {
                format!("channel spp, {min}..={max}")
            },
        ));
        write_atomically(path, |tmp| {
            let mut list = rgb_channels("", &self.mean());
            if variance {
                list.extend(rgb_channels("variance.", &self.variance_of_mean()));
            }
            if min != max {
                list.push(AnyChannel::new("spp", FlatSamples::U32(self.count.clone())));
            }
            write_exr_channels(tmp, self.identity.resolution, list, &meta)
                .map_err(|e| e.to_string())
        })?;
        Ok(())
    }
}

/// Merges `pieces` (with the files they came from, for errors). Refuses pieces of
/// different renders ([`FarmError::Mismatch`]) and pieces that hold the same samples of
/// the same pixels ([`FarmError::Overlap`]); reports what is missing in
/// [`Merged::gaps`] (the caller decides whether that is an error).
pub fn merge(pieces: &[(PathBuf, Piece)]) -> Result<Merged, FarmError> {
    let (first_path, first) = pieces.first().ok_or(FarmError::NoPieces)?;
    for (path, p) in &pieces[1..] {
        if let Some((what, ours, theirs)) = first.identity.difference(&p.identity) {
            return Err(FarmError::Mismatch {
                path: path.clone(),
                other: first_path.clone(),
                what,
                theirs,
                ours,
            });
        }
    }
    for (i, (pa, a)) in pieces.iter().enumerate() {
        for (pb, b) in &pieces[i + 1..] {
            let (ra, rb) = (a.film.samples(), b.film.samples());
            let samples = ra.start.max(rb.start)..ra.end.min(rb.end);
            if samples.is_empty() {
                continue;
            }
            if let Some(pixels) = a.film.window().intersect(&b.film.window()) {
                return Err(FarmError::Overlap {
                    a: pa.clone(),
                    b: pb.clone(),
                    pixels,
                    samples,
                });
            }
        }
    }
    let identity = first.identity.clone();
    let (w, h) = identity.resolution;
    let n = w as usize * h as usize;
    let mut merged = Merged {
        gaps: gaps(pieces.iter().map(|(_, p)| p), &identity),
        identity,
        sum: vec![[0; 3]; n],
        sum_sq: vec![[0.0; 3]; n],
        count: vec![0; n],
    };
    let mut order: Vec<&Piece> = pieces.iter().map(|(_, p)| p).collect();
    order.sort_by_key(|p| {
        let t = p.film.window();
        (p.film.samples().start, t.y0, t.x0)
    });
    for p in order {
        let t = p.film.window();
        let spp = p.film.spp();
        for y in t.y0..t.y1 {
            for x in t.x0..t.x1 {
                let i = (y * w + x) as usize;
                for c in 0..3 {
                    merged.sum[i][c] += p.film.sums()[i][c];
                    merged.sum_sq[i][c] += p.film.sums_of_squares()[i][c];
                }
                merged.count[i] += spp;
            }
        }
    }
    Ok(merged)
}

/// The samples of `0..identity.spp` that no piece holds, per rectangle of the grid cut
/// by every piece's window edges (so each cell is covered by the same pieces throughout);
/// adjacent cells along a row with the same gaps are joined.
fn gaps<'a>(pieces: impl Iterator<Item = &'a Piece> + Clone, identity: &JobIdentity) -> Vec<Gap> {
    let (w, h) = identity.resolution;
    let mut xs = vec![0, w];
    let mut ys = vec![0, h];
    for p in pieces.clone() {
        let t = p.film.window();
        xs.extend([t.x0, t.x1]);
        ys.extend([t.y0, t.y1]);
    }
    for v in [&mut xs, &mut ys] {
        v.sort_unstable();
        v.dedup();
    }
    let mut out: Vec<Gap> = Vec::new();
    for yw in ys.windows(2) {
        let mut row: Vec<Gap> = Vec::new();
        for xw in xs.windows(2) {
            let cell = Tile {
                x0: xw[0],
                y0: yw[0],
                x1: xw[1],
                y1: yw[1],
            };
            let mut held: Vec<Range<u32>> = pieces
                .clone()
                .filter(|p| p.film.window().intersect(&cell).is_some())
                .map(|p| p.film.samples())
                .filter(|r| !r.is_empty())
                .collect();
            held.sort_by_key(|r| r.start);
            let mut missing = Vec::new();
            let mut at = 0;
            for r in held {
                if r.start > at {
                    missing.push(at..r.start.min(identity.spp));
                }
                at = at.max(r.end);
            }
            if at < identity.spp {
                missing.push(at..identity.spp);
            }
            missing.retain(|r| !r.is_empty());
            if missing.is_empty() {
                continue;
            }
            match row.last_mut() {
                Some(g) if g.pixels.x1 == cell.x0 && g.samples == missing => g.pixels.x1 = cell.x1,
                _ => row.push(Gap {
                    pixels: cell,
                    samples: missing,
                }),
            }
        }
        out.extend(row);
    }
    out
}
