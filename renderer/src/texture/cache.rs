//! The texture cache: each image file is decoded once per colour encoding (the encoding
//! matters only to the MIP levels, which are averaged in linear), however many materials
//! use it; its list of textures gives the memory report.

use super::Texture;
use image::{DynamicImage, ImageFormat};
use std::collections::HashMap;
use std::path::{Component, Path, PathBuf};
use std::sync::Arc;

/// Why a texture could not be read.
#[derive(Debug, thiserror::Error)]
pub enum TextureError {
    /// No file at the path (with a file of another case, if there is one).
    #[error("texture `{}` not found{}", path.display(), case_hint(case_match))]
    NotFound {
        /// The path looked for.
        path: PathBuf,
        /// A file whose path differs only in letter case, if one exists.
        case_match: Option<PathBuf>,
    },
    /// The file exists but is not a readable image.
    #[error("texture `{}` cannot be decoded: {reason}", path.display())]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// What the decoder said.
        reason: String,
    },
}

fn case_hint(m: &Option<PathBuf>) -> String {
    match m {
        Some(p) => format!(
            " (but `{}` exists: the case of the name differs; paths are case-sensitive)",
            p.display()
        ),
        None => String::new(),
    }
}

/// A path that names an existing file when letter case is ignored, component by component.
fn case_insensitive_match(path: &Path) -> Option<PathBuf> {
    let mut found = PathBuf::new();
    for c in path.components() {
        match c {
            Component::Normal(name) => {
                let exact = found.join(name);
                if exact.exists() {
                    found = exact;
                    continue;
                }
                let dir = if found.as_os_str().is_empty() {
                    Path::new(".")
                } else {
                    found.as_path()
                };
                let want = name.to_string_lossy().to_lowercase();
                let hit = std::fs::read_dir(dir)
                    .ok()?
                    .flatten()
                    .find(|e| e.file_name().to_string_lossy().to_lowercase() == want)?;
                found.push(hit.file_name());
            }
            other => found.push(other.as_os_str()),
        }
    }
    found.is_file().then_some(found)
}

/// Decodes images once each; shares them between parameters.
#[derive(Debug, Default)]
pub struct TextureCache {
    /// Whether textures get their MIP pyramid ([`Texture::with_mips`]).
    mips: bool,
    by_path: HashMap<(PathBuf, bool), Arc<Texture>>,
    textures: Vec<Arc<Texture>>,
    /// The files decoded, in decoding order (for a scene's content hash).
    paths: Vec<PathBuf>,
}

impl TextureCache {
    /// A cache whose textures get MIP pyramids (`mips`) or only their image.
    pub fn new(mips: bool) -> TextureCache {
        TextureCache {
            mips,
            ..TextureCache::default()
        }
    }

    /// The texture of the image at `path` (8-bit images stay 8-bit; 16-bit and float
    /// ones are held as f32; HDR and EXR are marked linear), for lookups whose colour
    /// channels are sRGB-encoded (`srgb`) or linear: with MIP-mapping on, its levels are
    /// averaged for that encoding.
    pub fn load(&mut self, path: &Path, srgb: bool) -> Result<Arc<Texture>, TextureError> {
        if !path.is_file() {
            return Err(TextureError::NotFound {
                path: path.to_path_buf(),
                case_match: case_insensitive_match(path),
            });
        }
        let canonical = path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
        // Without levels, or for linear images, the encoding does not change the texture.
        let key = (canonical, self.mips && srgb);
        if let Some(t) = self.by_path.get(&key) {
            return Ok(t.clone());
        }
        let mut tex = decode(path)?;
        tex.path = Some(key.0.clone());
        if self.mips {
            tex = tex.with_mips(srgb);
        }
        let tex = Arc::new(tex);
        self.by_path.insert(key, tex.clone());
        self.textures.push(tex.clone());
        if !self.paths.iter().any(|p| p == path) {
            self.paths.push(path.to_path_buf());
        }
        Ok(tex)
    }

    /// Images decoded so far.
    pub fn len(&self) -> usize {
        self.textures.len()
    }

    /// Whether nothing was decoded.
    pub fn is_empty(&self) -> bool {
        self.textures.is_empty()
    }

    /// The image files decoded, in decoding order.
    pub fn paths(&self) -> &[PathBuf] {
        &self.paths
    }

    /// Bytes of texels held.
    pub fn bytes(&self) -> u64 {
        self.textures.iter().map(|t| t.bytes()).sum()
    }
}

fn decode(path: &Path) -> Result<Texture, TextureError> {
    let unreadable = |reason: String| TextureError::Unreadable {
        path: path.to_path_buf(),
        reason,
    };
    let reader = image::ImageReader::open(path)
        .map_err(|e| unreadable(e.to_string()))?
        .with_guessed_format()
        .map_err(|e| unreadable(e.to_string()))?;
    let format = reader.format();
    let img = reader.decode().map_err(|e| unreadable(e.to_string()))?;
    let (w, h) = (img.width(), img.height());
    if w == 0 || h == 0 {
        return Err(unreadable("the image is empty".into()));
    }
    let linear_format = matches!(format, Some(ImageFormat::Hdr | ImageFormat::OpenExr));
    Ok(match img {
        // 8-bit stays 8-bit.
        DynamicImage::ImageLuma8(i) => Texture::from_u8(w, h, 1, i.into_raw()),
        DynamicImage::ImageLumaA8(i) => Texture::from_u8(w, h, 2, i.into_raw()),
        DynamicImage::ImageRgb8(i) => Texture::from_u8(w, h, 3, i.into_raw()),
        DynamicImage::ImageRgba8(i) => Texture::from_u8(w, h, 4, i.into_raw()),
        // Everything else (16-bit, float) as linear f32.
        other => {
            let alpha = other.color().has_alpha();
            let (channels, data) = if alpha {
                (4, other.into_rgba32f().into_raw())
            } else {
                (3, other.into_rgb32f().into_raw())
            };
            Texture::from_f32(w, h, channels, data, linear_format)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_is_decoded_once_and_a_case_mismatch_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("Grid.png");
        image::RgbImage::from_pixel(3, 5, image::Rgb([255, 0, 128]))
            .save(&p)
            .unwrap();
        let mut cache = TextureCache::default();
        let a = cache.load(&p, true).unwrap();
        let b = cache.load(&p, true).unwrap();
        assert!(Arc::ptr_eq(&a, &b));
        assert_eq!(cache.len(), 1);
        // 8-bit stays 8-bit: 3 bytes per texel.
        assert_eq!(cache.bytes(), 3 * 5 * 3);
        assert_eq!(a.size(), (3, 5));
        assert_eq!(a.path(), Some(p.canonicalize().unwrap().as_path()));
        let e = cache.load(&dir.path().join("grid.png"), true).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("not found") && msg.contains("Grid.png"),
            "{msg}"
        );
        let garbage = dir.path().join("bad.png");
        std::fs::write(&garbage, b"not an image").unwrap();
        let msg = cache.load(&garbage, true).unwrap_err().to_string();
        assert!(msg.contains("cannot be decoded"), "{msg}");
    }
}
