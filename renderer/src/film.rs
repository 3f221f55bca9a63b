//! The film: per-pixel sums and sums of squares of radiance samples (box filter: each
//! sample counts for the pixel it was taken in), and image output.
//!
//! Output is chosen by extension: `.exr` is linear float RGB with the metadata of the render
//! (and optionally a per-pixel variance-of-the-mean layer); `.png` is 8-bit sRGB after
//! exposure. Files are written atomically: to a temporary file in the same directory, then
//! renamed, so a failed or interrupted write never replaces a good image with a bad one.

use crate::math::Rgb;
use std::path::{Path, PathBuf};

/// Per-pixel accumulation of one image. Two films are equal when their sums, sums of
/// squares and sample counts are identical bit for bit.
#[derive(Clone, Debug, PartialEq)]
pub struct Film {
    width: u32,
    height: u32,
    /// Σ L per pixel (f64, so that long renders keep their precision).
    pub(crate) sum: Vec<[f64; 3]>,
    /// Σ L² per pixel.
    pub(crate) sum_sq: Vec<[f64; 3]>,
    /// Samples taken in every pixel.
    spp: u32,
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
        let n = width as usize * height as usize;
        Film {
            width,
            height,
            sum: vec![[0.0; 3]; n],
            sum_sq: vec![[0.0; 3]; n],
            spp: 0,
        }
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
        let n = self.spp.max(1) as f64;
        self.sum
            .iter()
            .map(|s| Rgb::new((s[0] / n) as f32, (s[1] / n) as f32, (s[2] / n) as f32))
            .collect()
    }

    /// The variance of each pixel's mean (sample variance / spp), per channel.
    pub fn variance_of_mean(&self) -> Vec<Rgb> {
        let n = self.spp as f64;
        if n < 2.0 {
            return vec![Rgb::ZERO; self.sum.len()];
        }
        self.sum
            .iter()
            .zip(&self.sum_sq)
            .map(|(s, q)| {
                let v = |c: usize| {
                    let mean = s[c] / n;
                    (((q[c] / n - mean * mean) * n / (n - 1.0)).max(0.0) / n) as f32
                };
                Rgb::new(v(0), v(1), v(2))
            })
            .collect()
    }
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
    let io = |e: &dyn std::fmt::Display| ImageError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let tmp = temporary_path(path);
    let result = match ext.as_deref() {
        Some("exr") => write_exr(film, &tmp, metadata, variance).map_err(|e| io(&e)),
        Some("png") => write_png(film, &tmp, exposure).map_err(|e| io(&e)),
        _ => return Err(ImageError::UnknownFormat(path.to_path_buf())),
    };
    match result.and_then(|()| std::fs::rename(&tmp, path).map_err(|e| io(&e))) {
        Ok(()) => Ok(()),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

fn write_exr(
    film: &Film,
    tmp: &Path,
    metadata: &Metadata,
    variance: bool,
) -> Result<(), exr::error::Error> {
    use exr::prelude::*;
    let (w, h) = (film.width as usize, film.height as usize);
    let mean = film.mean();
    let plane = |v: &[Rgb], c: usize| FlatSamples::F32(v.iter().map(|p| p[c]).collect());
    let mut list: SmallVec<[AnyChannel<FlatSamples>; 4]> = SmallVec::new();
    for (c, name) in ["R", "G", "B"].iter().enumerate() {
        list.push(AnyChannel::new(*name, plane(&mean, c)));
    }
    if variance {
        let var = film.variance_of_mean();
        for (c, name) in ["variance.R", "variance.G", "variance.B"]
            .iter()
            .enumerate()
        {
            list.push(AnyChannel::new(*name, plane(&var, c)));
        }
    }
    let mut attrs = LayerAttributes::named("");
    attrs.layer_name = None;
    for (k, v) in metadata {
        attrs.other.insert(
            Text::from(format!("ember.{k}").as_str()),
            AttributeValue::Text(Text::from(v.as_str())),
        );
    }
    let layer = Layer::new(
        (w, h),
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

    #[test]
    fn exr_round_trip_with_metadata_and_variance() {
        let dir = tempfile::tempdir().unwrap();
        let mut film = Film::new(3, 2);
        for (i, (s, q)) in film.sum.iter_mut().zip(film.sum_sq.iter_mut()).enumerate() {
            let x = i as f64;
            *s = [x * 2.0, 1.0, 0.5];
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
