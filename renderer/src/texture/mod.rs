//! Image textures: decoded images kept at their own precision (8-bit stays 8-bit), looked up
//! with bilinear filtering at texture coordinates; the cache that decodes each file once
//! ([`TextureCache`]); and [`Param`], a material parameter that is a constant or a texture.
//!
//! Conventions: `(u, v) = (0, 0)` is the image's bottom-left corner and `(1, 1)` its
//! top-right (OBJ's convention; rows are stored top-down, as decoded). Texel centres are at
//! half-integers. 8-bit colour channels of an sRGB texture are decoded to linear through a
//! 256-entry table; alpha, data textures (roughness, alpha, normal, bump) and float images
//! (HDR, EXR, 16-bit) are linear. A lookup returns four channels: a grey image repeats its
//! value in r, g and b, and a missing alpha is 1.

mod cache;
mod param;

pub use cache::{TextureCache, TextureError};
pub use param::{Channel, Param, Texel, TextureParam};

use glam::{Vec2, Vec4};
use std::path::{Path, PathBuf};
use std::sync::LazyLock;

/// What happens outside `[0, 1]²`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Wrap {
    /// The image tiles the plane.
    #[default]
    Repeat,
    /// Coordinates are clamped to the edge texels.
    Clamp,
}

crate::names::named_enum!(Wrap, "wrap mode", {
    Repeat => "repeat",
    Clamp => "clamp",
});

impl Wrap {
    /// The texel index of `i` in a row or column of `n` texels.
    #[inline]
    fn index(self, i: i64, n: u32) -> usize {
        match self {
            Wrap::Repeat => i.rem_euclid(n as i64) as usize,
            Wrap::Clamp => i.clamp(0, n as i64 - 1) as usize,
        }
    }
}

/// Texel storage: interleaved channels, rows top-down.
#[derive(Clone, Debug)]
enum Texels {
    U8(Box<[u8]>),
    F32(Box<[f32]>),
}

/// sRGB (IEC 61966-2-1) to linear, for one value in [0, 1].
fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// [`srgb_to_linear`] of every 8-bit value.
static SRGB_TO_LINEAR: LazyLock<[f32; 256]> =
    LazyLock::new(|| std::array::from_fn(|i| srgb_to_linear(i as f32 / 255.0)));

/// A decoded image.
#[derive(Clone, Debug)]
pub struct Texture {
    width: u32,
    height: u32,
    /// 1 (grey), 2 (grey, alpha), 3 (rgb) or 4 (rgba).
    channels: u8,
    texels: Texels,
    /// Whether the values are linear whatever a lookup asks (HDR and EXR images).
    linear: bool,
    /// The file it was decoded from (canonical), when it came from one through the
    /// [`TextureCache`] (for `ember export`).
    path: Option<PathBuf>,
}

impl Texture {
    /// An 8-bit texture from interleaved texels (`channels` per texel, rows top-down).
    /// Panics if the sizes disagree (callers build from decoded images).
    pub fn from_u8(width: u32, height: u32, channels: u8, data: Vec<u8>) -> Texture {
        assert!((1..=4).contains(&channels) && width > 0 && height > 0);
        assert_eq!(
            data.len(),
            width as usize * height as usize * channels as usize
        );
        Texture {
            width,
            height,
            channels,
            texels: Texels::U8(data.into_boxed_slice()),
            linear: false,
            path: None,
        }
    }

    /// A float texture from interleaved texels; `linear`: never sRGB-decoded (HDR, EXR),
    /// else decoded when a lookup asks (16-bit images; slower than 8-bit, through `powf`).
    pub fn from_f32(
        width: u32,
        height: u32,
        channels: u8,
        data: Vec<f32>,
        linear: bool,
    ) -> Texture {
        assert!((1..=4).contains(&channels) && width > 0 && height > 0);
        assert_eq!(
            data.len(),
            width as usize * height as usize * channels as usize
        );
        Texture {
            width,
            height,
            channels,
            texels: Texels::F32(data.into_boxed_slice()),
            linear,
            path: None,
        }
    }

    /// `(width, height)` in texels.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Channels per texel (1 to 4).
    pub fn channels(&self) -> u8 {
        self.channels
    }

    /// The image file (canonical path) when the texture was decoded from one; `None` for
    /// textures built in memory.
    pub fn path(&self) -> Option<&Path> {
        self.path.as_deref()
    }

    /// Whether the texels are linear whatever a lookup asks (HDR and EXR images): an
    /// `srgb` parameter on such a texture is read as linear.
    pub fn is_linear(&self) -> bool {
        self.linear
    }

    /// Whether the image has an alpha channel.
    pub fn has_alpha(&self) -> bool {
        self.channels == 2 || self.channels == 4
    }

    /// Bytes the texels occupy.
    pub fn bytes(&self) -> u64 {
        match &self.texels {
            Texels::U8(t) => t.len() as u64,
            Texels::F32(t) => 4 * t.len() as u64,
        }
    }

    /// Channel `c` of texel `i` (an index into the interleaved array), linear; `srgb`:
    /// decode it from sRGB.
    #[inline]
    fn channel(&self, i: usize, c: usize, srgb: bool) -> f32 {
        match &self.texels {
            Texels::U8(t) => {
                let v = t[i + c];
                if srgb {
                    SRGB_TO_LINEAR[v as usize]
                } else {
                    v as f32 * (1.0 / 255.0)
                }
            }
            Texels::F32(t) if srgb && !self.linear => srgb_to_linear(t[i + c]),
            Texels::F32(t) => t[i + c],
        }
    }

    /// Texel `(x, y)` (row `y` from the top) as linear RGBA; `srgb`: the colour channels
    /// are sRGB-encoded (alpha never is).
    #[inline]
    pub fn fetch(&self, x: usize, y: usize, srgb: bool) -> Vec4 {
        let n = self.channels as usize;
        let i = (y * self.width as usize + x) * n;
        match n {
            1 => {
                let g = self.channel(i, 0, srgb);
                Vec4::new(g, g, g, 1.0)
            }
            2 => {
                let g = self.channel(i, 0, srgb);
                Vec4::new(g, g, g, self.channel(i, 1, false))
            }
            3 => Vec4::new(
                self.channel(i, 0, srgb),
                self.channel(i, 1, srgb),
                self.channel(i, 2, srgb),
                1.0,
            ),
            _ => Vec4::new(
                self.channel(i, 0, srgb),
                self.channel(i, 1, srgb),
                self.channel(i, 2, srgb),
                self.channel(i, 3, false),
            ),
        }
    }

    /// The bilinearly filtered value at `uv` (non-finite coordinates read texel (0, 0));
    /// `srgb` as for [`Texture::fetch`].
    #[inline]
    pub fn lookup(&self, uv: Vec2, wrap: Wrap, srgb: bool) -> Vec4 {
        let uv = if uv.is_finite() { uv } else { Vec2::ZERO };
        let x = uv.x * self.width as f32 - 0.5;
        let y = (1.0 - uv.y) * self.height as f32 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let (xa, xb) = (wrap.index(x0, self.width), wrap.index(x0 + 1, self.width));
        let (ya, yb) = (wrap.index(y0, self.height), wrap.index(y0 + 1, self.height));
        let top = self.fetch(xa, ya, srgb).lerp(self.fetch(xb, ya, srgb), fx);
        let bottom = self.fetch(xa, yb, srgb).lerp(self.fetch(xb, yb, srgb), fx);
        top.lerp(bottom, fy)
    }

    /// Channel `c` (0–3 as in [`Texture::fetch`]) of the filtered linear value and its
    /// derivatives along u and v (central differences one texel apart), for bump mapping.
    pub fn gradient(&self, uv: Vec2, wrap: Wrap, c: usize) -> (f32, Vec2) {
        let du = 1.0 / self.width as f32;
        let dv = 1.0 / self.height as f32;
        let at = |d: Vec2| self.lookup(uv + d, wrap, false)[c];
        let h = at(Vec2::ZERO);
        let dhdu = (at(Vec2::new(du, 0.0)) - at(Vec2::new(-du, 0.0))) / (2.0 * du);
        let dhdv = (at(Vec2::new(0.0, dv)) - at(Vec2::new(0.0, -dv))) / (2.0 * dv);
        (h, Vec2::new(dhdu, dhdv))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_table_matches_the_standard_at_its_ends_and_middle() {
        assert_eq!(SRGB_TO_LINEAR[0], 0.0);
        assert!((SRGB_TO_LINEAR[255] - 1.0).abs() < 1e-6);
        // sRGB 188/255 is linear 0.5 to within a rounding of the 8-bit step.
        assert!((SRGB_TO_LINEAR[188] - 0.5029).abs() < 1e-3);
    }

    #[test]
    fn bilinear_interpolates_between_texel_centres_and_wraps() {
        // 2×1 grey: 0 and 255 (linear data).
        let t = Texture::from_u8(2, 1, 1, vec![0, 255]);
        // Texel centres at u = 0.25 and 0.75.
        assert!((t.lookup(Vec2::new(0.25, 0.5), Wrap::Clamp, false).x - 0.0).abs() < 1e-6);
        assert!((t.lookup(Vec2::new(0.75, 0.5), Wrap::Clamp, false).x - 1.0).abs() < 1e-6);
        assert!((t.lookup(Vec2::new(0.5, 0.5), Wrap::Clamp, false).x - 0.5).abs() < 1e-6);
        // Repeat: u = 0 is halfway between the last and the first texel.
        assert!((t.lookup(Vec2::new(0.0, 0.5), Wrap::Repeat, false).x - 0.5).abs() < 1e-6);
        // Clamp: u = 0 is the first texel.
        assert!((t.lookup(Vec2::new(0.0, 0.5), Wrap::Clamp, false).x - 0.0).abs() < 1e-6);
        assert!((t.lookup(Vec2::new(1.75, 0.5), Wrap::Repeat, false).x - 1.0).abs() < 1e-6);
    }

    #[test]
    fn v_runs_up_the_image() {
        // 1×2: top row 255, bottom row 0.
        let t = Texture::from_u8(1, 2, 1, vec![255, 0]);
        assert!((t.lookup(Vec2::new(0.5, 0.75), Wrap::Clamp, false).x - 1.0).abs() < 1e-6);
        assert!((t.lookup(Vec2::new(0.5, 0.25), Wrap::Clamp, false).x - 0.0).abs() < 1e-6);
    }

    #[test]
    fn grey_alpha_and_missing_alpha_expand_to_rgba() {
        let t = Texture::from_u8(1, 1, 2, vec![255, 51]);
        let v = t.fetch(0, 0, true);
        assert!(
            (v - Vec4::new(1.0, 1.0, 1.0, 0.2)).abs().max_element() < 1e-6,
            "{v}"
        );
        let t = Texture::from_f32(1, 1, 3, vec![0.1, 0.2, 0.3], true);
        assert_eq!(t.fetch(0, 0, true), Vec4::new(0.1, 0.2, 0.3, 1.0));
        assert_eq!(t.bytes(), 12);
    }
}
