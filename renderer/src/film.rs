//! The film: per-pixel sums and sums of squares of radiance samples (box filter: each
//! sample counts for the pixel it was taken in), and image output.
//!
//! Sums are exact: each sample value (an f32) is added as a fixed-point integer with
//! [`FIXED_FRACTION_BITS`] fractional bits, so a pixel's sum does not depend on the order
//! its samples were added in. That is what makes pieces of a render (sample ranges, crop
//! windows, checkpoints: [`crate::farm`]) merge to the image of one run bit for bit, and
//! the two engines agree bit for bit whatever order they finish samples in. Sums of
//! squares stay f64 (they only feed the variance estimate, whose last bits may depend on
//! the order pieces are merged in).
//!
//! Output is chosen by extension: `.exr` is linear float RGB with the metadata of the render
//! (and optionally a per-pixel variance-of-the-mean layer); `.png` is 8-bit sRGB after
//! exposure. Files are written atomically: to a temporary file in the same directory, then
//! renamed, so a failed or interrupted write never replaces a good image with a bad one.

use crate::math::Rgb;
use std::path::{Path, PathBuf};

/// Fractional bits of the fixed-point sums: a sample value is rounded to a multiple of
/// 2⁻⁴⁰ (≈ 9·10⁻¹³, far below the f32 resolution of any value that shows in an image).
pub const FIXED_FRACTION_BITS: i32 = 40;

/// Sample values at or above this (2⁵⁶ ≈ 7·10¹⁶) do not fit the fixed-point sums with
/// room for 2³² samples per pixel; they are discarded and counted
/// ([`crate::engine::Discards::too_large`]).
pub const MAX_SAMPLE_VALUE: f32 = (1u64 << 56) as f32;

/// An exact per-channel sum of sample values, in units of 2^-[`FIXED_FRACTION_BITS`].
pub type FixedSum = [u128; 3];

/// Below this, [`to_fixed`] rounds in u64 arithmetic (exactly as `f64::round`).
const FAST_ROUND_LIMIT: f64 = (1u64 << 51) as f64;

/// The fixed-point value of a sample channel `v` in [0, [`MAX_SAMPLE_VALUE`]): exact up
/// to rounding to the nearest multiple of 2⁻⁴⁰ (ties away from zero).
#[inline]
pub fn to_fixed(v: f32) -> u128 {
    // v · 2⁴⁰ is exact in f64 (a power-of-two scale of an f32); below 2⁹⁶ it fits u128.
    let x = v as f64 * (1u64 << FIXED_FRACTION_BITS) as f64;
    if (0.0..FAST_ROUND_LIMIT).contains(&x) {
        // The common case, without libm's `round` and the f64 → u128 routine: x has at
        // most 24 significant bits and is below 2⁵¹, so x + 0.5 is exact and its floor is
        // x rounded half away from zero; it is positive, so the truncating conversion is
        // that floor (no `floor` call, which baseline x86-64 has no instruction for).
        return (x + 0.5) as u64 as u128;
    }
    x.round() as u128
}

/// A fixed-point sum back as f64 (rounded once).
#[inline]
pub fn from_fixed(s: u128) -> f64 {
    s as f64 / (1u64 << FIXED_FRACTION_BITS) as f64
}

/// Per-pixel accumulation of one image: samples `[start, start + spp)` of every pixel of
/// its window (all pixels unless it is a crop, [`Film::window`]). Two films are equal when
/// their sums, sums of squares, sample ranges and windows are identical bit for bit.
#[derive(Clone, Debug, PartialEq)]
pub struct Film {
    width: u32,
    height: u32,
    /// Σ L per pixel, exact ([`to_fixed`]).
    pub(crate) sum: Vec<FixedSum>,
    /// Σ L² per pixel (f64).
    pub(crate) sum_sq: Vec<[f64; 3]>,
    /// The first sample index the film holds.
    start: u32,
    /// Samples taken in every pixel of the window.
    spp: u32,
    /// The pixels rendered: `[x0, x1) × [y0, y1)`; the others hold no samples.
    window: crate::engine::Tile,
}

/// An error writing or reading an image.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// The extension names no format we write.
    #[error("{}: unknown image format (use .exr or .png)", .0.display())]
    UnknownFormat(PathBuf),
    /// I/O or encoding failed.
    #[error("{}: {message}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// A decoded linear RGB image (for comparisons).
#[derive(Clone, Debug)]
pub struct RgbImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major pixels, top row first.
    pub pixels: Vec<Rgb>,
    /// Per-pixel variance of the mean, if the file has it.
    pub variance: Option<Vec<Rgb>>,
    /// Text metadata (`ember.*` attributes).
    pub metadata: Vec<(String, String)>,
}

impl Film {
    /// An empty film.
    pub fn new(width: u32, height: u32) -> Film {
        Film::piece(
            width,
            height,
            0,
            crate::engine::Tile {
                x0: 0,
                y0: 0,
                x1: width,
                y1: height,
            },
        )
    }

    /// An empty film for samples from `start` on, in the pixels of `window` (which must lie
    /// inside the image).
    pub fn piece(width: u32, height: u32, start: u32, window: crate::engine::Tile) -> Film {
        let n = width as usize * height as usize;
        Film {
            width,
            height,
            sum: vec![[0; 3]; n],
            sum_sq: vec![[0.0; 3]; n],
            start,
            spp: 0,
            window,
        }
    }

    /// A film from stored sums (a checkpoint or a piece read back by [`crate::farm`]).
    pub(crate) fn from_parts(
        (width, height): (u32, u32),
        sum: Vec<FixedSum>,
        sum_sq: Vec<[f64; 3]>,
        samples: std::ops::Range<u32>,
        window: crate::engine::Tile,
    ) -> Film {
        Film {
            width,
            height,
            sum,
            sum_sq,
            start: samples.start,
            spp: samples.len() as u32,
            window,
        }
    }

    /// The sample indices the film holds in every pixel of its window.
    pub fn samples(&self) -> std::ops::Range<u32> {
        self.start..self.start + self.spp
    }

    /// The pixels that hold samples.
    pub fn window(&self) -> crate::engine::Tile {
        self.window
    }

    /// The exact sums per pixel (row-major), in units of 2⁻⁴⁰ ([`to_fixed`]).
    pub fn sums(&self) -> &[FixedSum] {
        &self.sum
    }

    /// The sums of squares per pixel (row-major).
    pub fn sums_of_squares(&self) -> &[[f64; 3]] {
        &self.sum_sq
    }

    /// Image size.
    pub fn resolution(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Samples per pixel accumulated so far.
    pub fn spp(&self) -> u32 {
        self.spp
    }

    pub(crate) fn add_pass(&mut self, spp: u32) {
        self.spp += spp;
    }

    /// The mean radiance of every pixel (zero before any sample).
    pub fn mean(&self) -> Vec<Rgb> {
        let n = self.spp.max(1);
        self.sum.iter().map(|s| mean_of(s, n)).collect()
    }

    /// The variance of each pixel's mean (sample variance / spp), per channel.
    pub fn variance_of_mean(&self) -> Vec<Rgb> {
        self.sum
            .iter()
            .zip(&self.sum_sq)
            .map(|(s, q)| variance_of_mean(s, q, self.spp))
            .collect()
    }
}

/// The mean of `n` samples whose exact sum is `s`.
pub fn mean_of(s: &FixedSum, n: u32) -> Rgb {
    let n = n.max(1) as f64;
    Rgb::new(
        (from_fixed(s[0]) / n) as f32,
        (from_fixed(s[1]) / n) as f32,
        (from_fixed(s[2]) / n) as f32,
    )
}

/// The variance of the mean of `n` samples (sample variance / n) from their sum `s` and
/// sum of squares `q`; zero below two samples.
pub fn variance_of_mean(s: &FixedSum, q: &[f64; 3], n: u32) -> Rgb {
    if n < 2 {
        return Rgb::ZERO;
    }
    let n = n as f64;
    let v = |c: usize| {
        let mean = from_fixed(s[c]) / n;
        (((q[c] / n - mean * mean) * n / (n - 1.0)).max(0.0) / n) as f32
    };
    Rgb::new(v(0), v(1), v(2))
}

/// Metadata stored with an image: `(key, value)` pairs, written as `ember.<key>`.
pub type Metadata = Vec<(String, String)>;

/// The temporary file next to `path` that [`write_image`] writes before renaming it.
fn temporary_path(path: &Path) -> PathBuf {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    dir.join(format!(".{name}.tmp-{}", std::process::id()))
}

/// Checks, before any work, that [`write_image`] will be able to write `path`: its
/// folder exists and a file can be created there (the temporary file is created and
/// removed again).
pub fn check_writable(path: &Path) -> Result<(), ImageError> {
    let tmp = temporary_path(path);
    let dir = tmp.parent().unwrap_or(Path::new("."));
    let fail = |why: String| ImageError::Io {
        path: path.to_path_buf(),
        message: why,
    };
    if !dir.is_dir() {
        return Err(fail(format!(
            "the output folder {} does not exist",
            dir.display()
        )));
    }
    std::fs::File::create(&tmp)
        .map_err(|e| fail(format!("cannot create a file in {}: {e}", dir.display())))?;
    let _ = std::fs::remove_file(&tmp);
    Ok(())
}

/// Writes `film` to `path` by extension; `variance` adds the variance-of-the-mean layer to
/// EXR files. `exposure` (stops) applies to PNG only.
pub fn write_image(
    film: &Film,
    path: &Path,
    metadata: &Metadata,
    exposure: f32,
    variance: bool,
) -> Result<(), ImageError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("exr") => write_atomically(path, |tmp| {
            let mut list = rgb_channels("", &film.mean());
            if variance {
                list.extend(rgb_channels("variance.", &film.variance_of_mean()));
            }
            write_exr_channels(tmp, film.resolution(), list, metadata).map_err(|e| e.to_string())
        }),
        Some("png") => write_atomically(path, |tmp| {
            write_png(film, tmp, exposure).map_err(|e| e.to_string())
        }),
        _ => Err(ImageError::UnknownFormat(path.to_path_buf())),
    }
}

/// Runs `write` on a temporary file next to `path`, then renames it to `path`: a failed
/// or interrupted write leaves any old `path` as it was and no temporary file behind.
pub(crate) fn write_atomically(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), String>,
) -> Result<(), ImageError> {
    let io = |message: String| ImageError::Io {
        path: path.to_path_buf(),
        message,
    };
    let tmp = temporary_path(path);
    match write(&tmp).and_then(|()| std::fs::rename(&tmp, path).map_err(|e| e.to_string())) {
        Ok(()) => Ok(()),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(io(e))
        }
    }
}

/// An EXR channel of one sample per pixel.
pub(crate) type Channel = exr::prelude::AnyChannel<exr::prelude::FlatSamples>;

/// The channels `{prefix}R`, `{prefix}G`, `{prefix}B` of `v` (f32).
pub(crate) fn rgb_channels(prefix: &str, v: &[Rgb]) -> Vec<Channel> {
    use exr::prelude::*;
    ["R", "G", "B"]
        .iter()
        .enumerate()
        .map(|(c, name)| {
            AnyChannel::new(
                format!("{prefix}{name}").as_str(),
                FlatSamples::F32(v.iter().map(|p| p[c]).collect()),
            )
        })
        .collect()
}

/// Writes one EXR layer of `channels` (any order) with `metadata` as `ember.<key>` text
/// attributes, losslessly compressed.
pub(crate) fn write_exr_channels(
    tmp: &Path,
    (w, h): (u32, u32),
    channels: Vec<Channel>,
    metadata: &Metadata,
) -> Result<(), exr::error::Error> {
    use exr::prelude::*;
    let list: SmallVec<[AnyChannel<FlatSamples>; 4]> = channels.into_iter().collect();
    let mut attrs = LayerAttributes::named("");
    attrs.layer_name = None;
    for (k, v) in metadata {
        attrs.other.insert(
            Text::from(format!("ember.{k}").as_str()),
            AttributeValue::Text(Text::from(v.as_str())),
        );
    }
    let layer = Layer::new(
        (w as usize, h as usize),
        attrs,
        Encoding::FAST_LOSSLESS,
        AnyChannels::sort(list),
    );
    Image::from_layer(layer).write().to_file(tmp)
}

/// Linear → sRGB transfer (IEC 61966-2-1).
fn srgb_encode(x: f32) -> u8 {
    let x = if x.is_finite() {
        x.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let y = if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    };
    (y * 255.0 + 0.5) as u8
}

fn write_png(film: &Film, tmp: &Path, exposure: f32) -> Result<(), image::ImageError> {
    let scale = 2f32.powf(exposure);
    let bytes: Vec<u8> = film
        .mean()
        .iter()
        .flat_map(|p| (*p * scale).to_array().map(srgb_encode))
        .collect();
    let img = image::RgbImage::from_raw(film.width, film.height, bytes)
        .expect("the buffer has exactly width·height·3 bytes");
    img.save_with_format(tmp, image::ImageFormat::Png)
}

/// Reads an EXR written by Ember (or any EXR with R, G, B channels).
pub fn read_exr(path: &Path) -> Result<RgbImage, ImageError> {
    use exr::prelude::*;
    let io = |m: String| ImageError::Io {
        path: path.to_path_buf(),
        message: m,
    };
    let image = read_first_flat_layer_from_file(path).map_err(|e| io(e.to_string()))?;
    let layer = &image.layer_data;
    let (w, h) = (layer.size.width(), layer.size.height());
    let find = |name: &str| {
        layer
            .channel_data
            .list
            .iter()
            .find(|c| c.name.to_string() == name)
            .map(|c| c.sample_data.values_as_f32().collect::<Vec<f32>>())
    };
    let rgb = |prefix: &str| -> Option<Vec<Rgb>> {
        let (r, g, b) = (
            find(&format!("{prefix}R"))?,
            find(&format!("{prefix}G"))?,
            find(&format!("{prefix}B"))?,
        );
        Some((0..w * h).map(|i| Rgb::new(r[i], g[i], b[i])).collect())
    };
    let pixels = rgb("").ok_or_else(|| io("no R, G, B channels".into()))?;
    let mut metadata: Vec<(String, String)> = layer
        .attributes
        .other
        .iter()
        .filter_map(|(k, v)| match v {
            AttributeValue::Text(t) => Some((k.to_string(), t.to_string())),
            _ => None,
        })
        .collect();
    metadata.sort();
    Ok(RgbImage {
        width: w as u32,
        height: h as u32,
        pixels,
        variance: rgb("variance."),
        metadata,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The u64 rounding of [`to_fixed`] against `f64::round`: f32 bit patterns across the
    /// whole range of sample values (both sides of the fast path's limit), and the ties
    /// k + ½ in fixed-point units, which the fast path must round away from zero.
    #[test]
    fn fixed_point_rounding_is_f64_round() {
        let reference = |v: f32| (v as f64 * (1u64 << FIXED_FRACTION_BITS) as f64).round() as u128;
        let max = MAX_SAMPLE_VALUE.to_bits();
        let patterns = (0..max).step_by(4099).chain(max - 64..max);
        let ties =
            (0..2000u32).map(|k| (2 * k + 1) as f32 / (1u64 << (FIXED_FRACTION_BITS + 1)) as f32);
        let limit = (FAST_ROUND_LIMIT / (1u64 << FIXED_FRACTION_BITS) as f64) as f32;
        let edges = [
            limit,
            f32::from_bits(limit.to_bits() - 1),
            f32::from_bits(limit.to_bits() + 1),
        ];
        for v in patterns.map(f32::from_bits).chain(ties).chain(edges) {
            assert_eq!(to_fixed(v), reference(v), "{v:e}");
        }
    }

    #[test]
    fn exr_round_trip_with_metadata_and_variance() {
        let dir = tempfile::tempdir().unwrap();
        let mut film = Film::new(3, 2);
        for (i, (s, q)) in film.sum.iter_mut().zip(film.sum_sq.iter_mut()).enumerate() {
            let x = i as f32;
            *s = [to_fixed(x * 2.0), to_fixed(1.0), to_fixed(0.5)];
            let x = i as f64;
            *q = [x * x * 2.5, 1.0, 0.25];
        }
        film.add_pass(2);
        let path = dir.path().join("a.exr");
        let md = vec![("spp".to_string(), "2".to_string())];
        write_image(&film, &path, &md, 0.0, true).unwrap();
        let img = read_exr(&path).unwrap();
        assert_eq!((img.width, img.height), (3, 2));
        assert_eq!(img.pixels, film.mean());
        assert_eq!(img.variance.unwrap(), film.variance_of_mean());
        assert!(img.metadata.contains(&("ember.spp".into(), "2".into())));
        // Nothing but the image is left in the directory.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn failed_write_leaves_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("b.png");
        std::fs::write(&path, b"old").unwrap();
        assert!(write_image(
            &Film::new(2, 2),
            &dir.path().join("c.tiff"),
            &vec![],
            0.0,
            false
        )
        .is_err());
        // A directory in place of the target makes the rename fail after encoding.
        let target = dir.path().join("d.png");
        std::fs::create_dir(&target).unwrap();
        std::fs::write(target.join("x"), b"").unwrap();
        assert!(write_image(&Film::new(2, 2), &target, &vec![], 0.0, false).is_err());
        assert_eq!(std::fs::read(&path).unwrap(), b"old");
        let leftovers: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
            .collect();
        assert!(leftovers.is_empty());
    }
}
