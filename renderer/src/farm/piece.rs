//! Piece files: a film's exact state as an EXR, with the job it belongs to.
//!
//! Channels (one value per pixel of the whole image; pixels outside the window hold 0):
//! `R`, `G`, `B` the mean (f32, for viewers); `sum.R.0` … `sum.B.3` the exact sums
//! ([`crate::film::FixedSum`], u128 as four u32 limbs, least significant first);
//! `sum_sq.R.hi`, `sum_sq.R.lo` … the f64 sums of squares as their bit patterns' two u32
//! halves; `count` the samples held (u32). The metadata (`ember.piece.*`) holds the
//! [`JobIdentity`], the job's sample range and window, and the samples held.

use super::{FarmError, JobIdentity};
use crate::engine::Tile;
use crate::film::{rgb_channels, write_atomically, write_exr_channels, Channel, Film, Metadata};
use crate::render::RenderJob;
use std::ops::Range;
use std::path::Path;

/// The version of the piece format, in `ember.piece.format`.
pub const FORMAT: &str = "1";

/// A piece read back: its film, the render it belongs to and the job it is a part of.
#[derive(Clone, Debug)]
pub struct Piece {
    /// The samples held (`film.samples()`, `film.window()`).
    pub film: Film,
    /// The render.
    pub identity: JobIdentity,
    /// What the piece was asked to render; it is complete when the film holds all of it.
    pub job: RenderJob,
}

impl Piece {
    /// Whether the film holds every sample the job asked for.
    pub fn is_complete(&self) -> bool {
        self.film.samples() == self.job.samples
    }

    /// The first difference between this piece's identity or job and `(identity, job)`.
    pub fn difference(
        &self,
        identity: &JobIdentity,
        job: &RenderJob,
    ) -> Option<(&'static str, String, String)> {
        let range = |r: &Range<u32>| format!("{}..{}", r.start, r.end);
        identity.difference(&self.identity).or_else(|| {
            [
                (
                    "sample range",
                    range(&job.samples),
                    range(&self.job.samples),
                ),
                (
                    "crop window",
                    crop_text(&job.window),
                    crop_text(&self.job.window),
                ),
            ]
            .into_iter()
            .find(|(_, a, b)| a != b)
        })
    }
}

fn crop_text(t: &Tile) -> String {
    format!("{},{},{},{}", t.x0, t.y0, t.x1, t.y1)
}

/// The `ember.piece.*` metadata of a piece.
fn piece_metadata(film: &Film, identity: &JobIdentity, job: &RenderJob) -> Metadata {
    let done = film.samples();
    [
        ("piece.format", FORMAT.to_string()),
        ("piece.scene_hash", identity.scene_hash.clone()),
        ("piece.settings", identity.settings.clone()),
        ("piece.frame", identity.frame.to_string()),
        (
            "piece.resolution",
            format!("{}x{}", identity.resolution.0, identity.resolution.1),
        ),
        ("piece.spp", identity.spp.to_string()),
        (
            "piece.samples",
            format!("{}..{}", job.samples.start, job.samples.end),
        ),
        ("piece.crop", crop_text(&job.window)),
        ("piece.held", format!("{}..{}", done.start, done.end)),
        ("piece.next_sample", done.end.to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

/// Writes `film`, a part of `job` of the render `identity`, to `path` atomically, with the
/// piece metadata and `extra` (the render's usual metadata).
pub fn write_piece(
    path: &Path,
    film: &Film,
    identity: &JobIdentity,
    job: &RenderJob,
    extra: &Metadata,
) -> std::result::Result<(), FarmError> {
    use exr::prelude::*;
    let mut meta = piece_metadata(film, identity, job);
    meta.extend(
        extra
            .iter()
            .filter(|(k, _)| !k.starts_with("piece."))
            .cloned(),
    );
    let window = film.window();
    let (w, h) = film.resolution();
    let count: Vec<u32> = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| if window.contains(x, y) { film.spp() } else { 0 })
        .collect();
    write_atomically(path, |tmp| {
        let mut list: Vec<Channel> = rgb_channels("", &film.mean());
        for (c, name) in ["R", "G", "B"].iter().enumerate() {
            for limb in 0..4 {
                let v = film.sums().iter().map(|s| (s[c] >> (32 * limb)) as u32);
                list.push(AnyChannel::new(
                    format!("sum.{name}.{limb}").as_str(),
                    FlatSamples::U32(v.collect()),
                ));
            }
            for (half, shift) in [("hi", 32), ("lo", 0)] {
                let v = film
                    .sums_of_squares()
                    .iter()
                    .map(|q| (q[c].to_bits() >> shift) as u32);
                list.push(AnyChannel::new(
                    format!("sum_sq.{name}.{half}").as_str(),
                    FlatSamples::U32(v.collect()),
                ));
            }
        }
        list.push(AnyChannel::new("count", FlatSamples::U32(count.clone())));
        write_exr_channels(tmp, (w, h), list, &meta).map_err(|e| e.to_string())
    })?;
    Ok(())
}

/// Reads a piece or checkpoint written by [`write_piece`].
pub fn read_piece(path: &Path) -> std::result::Result<Piece, FarmError> {
    use exr::prelude::*;
    let not = |why: String| FarmError::NotAPiece {
        path: path.to_path_buf(),
        why,
    };
    let image = read_first_flat_layer_from_file(path).map_err(|e| not(e.to_string()))?;
    let layer = &image.layer_data;
    let meta = |key: &str| -> std::result::Result<String, FarmError> {
        let key = format!("ember.piece.{key}");
        match layer.attributes.other.get(&Text::from(key.as_str())) {
            Some(AttributeValue::Text(t)) => Ok(t.to_string()),
            _ => Err(not(format!("no {key} attribute"))),
        }
    };
    if meta("format")? != FORMAT {
        return Err(not(format!(
            "piece format {}, this Ember reads {FORMAT}",
            meta("format")?
        )));
    }
    let number = |key: &str| -> std::result::Result<u32, FarmError> {
        meta(key)?
            .parse()
            .map_err(|_| not(format!("ember.piece.{key} is not a number")))
    };
    let range = |key: &str| -> std::result::Result<Range<u32>, FarmError> {
        let v = meta(key)?;
        v.split_once("..")
            .and_then(|(a, b)| Some(a.parse().ok()?..b.parse().ok()?))
            .filter(|r: &Range<u32>| r.start <= r.end)
            .ok_or_else(|| not(format!("ember.piece.{key} `{v}` is not a range A..B")))
    };
    let resolution = meta("resolution")?;
    let resolution = resolution
        .split_once('x')
        .and_then(|(a, b)| Some((a.parse().ok()?, b.parse().ok()?)))
        .ok_or_else(|| not(format!("ember.piece.resolution `{resolution}` is not WxH")))?;
    let (w, h) = resolution;
    if (layer.size.width(), layer.size.height()) != (w as usize, h as usize) {
        return Err(not(
            "the image size differs from ember.piece.resolution".into()
        ));
    }
    let window = super::parse_crop(&meta("crop")?, w, h).map_err(not)?;
    let identity = JobIdentity {
        scene_hash: meta("scene_hash")?,
        settings: meta("settings")?,
        frame: number("frame")?,
        resolution,
        spp: number("spp")?,
    };
    let job = RenderJob {
        samples: range("samples")?,
        window,
    };
    let held = range("held")?;
    if held.start != job.samples.start || held.end > job.samples.end {
        return Err(not(format!(
            "holds samples {}..{}, outside its job's {}..{}",
            held.start, held.end, job.samples.start, job.samples.end
        )));
    }
    let channel = |name: &str| -> std::result::Result<Vec<u32>, FarmError> {
        let c = layer
            .channel_data
            .list
            .iter()
            .find(|c| c.name.to_string() == name)
            .ok_or_else(|| not(format!("no {name} channel")))?;
        match &c.sample_data {
            FlatSamples::U32(v) => Ok(v.clone()),
            _ => Err(not(format!("channel {name} is not u32"))),
        }
    };
    let n = w as usize * h as usize;
    let mut sum = vec![[0u128; 3]; n];
    let mut sum_sq = vec![[0f64; 3]; n];
    for (c, name) in ["R", "G", "B"].iter().enumerate() {
        for limb in 0..4 {
            for (s, v) in sum.iter_mut().zip(channel(&format!("sum.{name}.{limb}"))?) {
                s[c] |= (v as u128) << (32 * limb);
            }
        }
        let (hi, lo) = (
            channel(&format!("sum_sq.{name}.hi"))?,
            channel(&format!("sum_sq.{name}.lo"))?,
        );
        for (q, (hi, lo)) in sum_sq.iter_mut().zip(hi.into_iter().zip(lo)) {
            q[c] = f64::from_bits(((hi as u64) << 32) | lo as u64);
        }
    }
    // The count channel must say what the metadata says: samples `held` in the window.
    let count = channel("count")?;
    for (i, &k) in count.iter().enumerate() {
        let (x, y) = ((i % w as usize) as u32, (i / w as usize) as u32);
        let want = if window.contains(x, y) {
            held.len() as u32
        } else {
            0
        };
        if k != want {
            return Err(not(format!(
                "pixel ({x}, {y}) holds {k} samples, the metadata says {want}"
            )));
        }
    }
    Ok(Piece {
        film: Film::from_parts(resolution, sum, sum_sq, held, window),
        identity,
        job,
    })
}
