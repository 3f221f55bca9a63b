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
//!
//! MIP-mapping ([`Texture::with_mips`], [`Texture::lookup_footprint`]): a pyramid of
//! box-filtered levels, each half the size of the one above (rounded down, at least 1;
//! odd sizes are area-weighted, so every level keeps the image's mean). Levels are
//! averaged in linear float (sRGB colour channels decoded first) and stored at the base
//! level's precision, 8-bit re-encoded to sRGB where the base is sRGB. A lookup is given
//! the footprint of the ray cone in texture coordinates; the level is
//! `log2(footprint · sqrt(width · height))` (Akenine-Möller et al., "Texture Level of
//! Detail Strategies for Real-Time Ray Tracing", Ray Tracing Gems, 2019, ch. 20, eq. 34),
//! interpolated between the two nearest levels (trilinear). Level 0 and below is exactly
//! the bilinear lookup.

mod cache;
mod param;

pub use cache::{TextureCache, TextureError};
pub use param::{Channel, Param, Texel, TextureLookup, TextureParam};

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

/// How material textures are filtered (`[render] texture_filter`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TextureFilter {
    /// Bilinear in the image itself: the pixel filter alone averages texture detail
    /// (converges to the exact pixel integral; noisier at low sample counts, and slower
    /// where lookups into large images miss the caches).
    Bilinear,
    /// Trilinear MIP-mapping with ray cones (see the module header): smoother and faster
    /// where a pixel covers many texels, slightly blurred (biased) there. The default: it
    /// measured lower error at equal time on textured Sponza (README, Textures).
    #[default]
    Mip,
}

crate::names::named_enum!(TextureFilter, "texture filter", {
    Bilinear => "bilinear",
    Mip => "mip",
});

/// The footprint in texture coordinates of a ray cone of width `width` (world units) at
/// a surface point whose direction makes cosine `cos` with the normal, where ∂p/∂u and
/// ∂p/∂v are `dpdu` and `dpdv`: the width over `|cos|` (the footprint's elongation) and
/// over the surface's length per unit of texture coordinate, `sqrt|∂p/∂u × ∂p/∂v|`
/// (Ray Tracing Gems ch. 20, eq. 34 without the texture's size). 0 where the derivatives
/// are zero or degenerate (no texture coordinates): the bilinear lookup.
#[inline]
pub fn footprint(width: f32, cos: f32, dpdu: glam::Vec3, dpdv: glam::Vec3) -> f32 {
    let area = dpdu.cross(dpdv).length();
    if !(width > 0.0) || !(area > 0.0) {
        return 0.0;
    }
    // At grazing angles the footprint grows without bound; the top level caps the lookup.
    width / (cos.abs().max(1e-4) * area.sqrt())
}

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

/// One level of a texture: its size and texels.
#[derive(Clone, Debug)]
struct Level {
    width: u32,
    height: u32,
    texels: Texels,
}

/// Linear to sRGB (IEC 61966-2-1), for one value in [0, 1].
fn linear_to_srgb(c: f32) -> f32 {
    if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// Box-filters `src` (`w` × `h` texels of `n` interleaved linear channels) to `nw` × `nh`
/// (each at most the source size): every target texel is the area-weighted mean of the
/// source texels its rectangle covers, so the image's mean is kept exactly (up to
/// rounding) whatever the sizes; with even sizes it is the 2×2 mean.
fn box_downsample(
    src: &[f32],
    (w, h): (usize, usize),
    n: usize,
    (nw, nh): (usize, usize),
) -> Vec<f32> {
    // Separable: rows first, then columns, with the same 1D weights.
    fn weights(from: usize, to: usize) -> Vec<Vec<(usize, f32)>> {
        let r = from as f64 / to as f64;
        (0..to)
            .map(|i| {
                let (a, b) = (i as f64 * r, (i + 1) as f64 * r);
                (a.floor() as usize..(b.ceil() as usize).min(from))
                    .map(|j| {
                        let overlap = (b.min(j as f64 + 1.0) - a.max(j as f64)) / r;
                        (j, overlap as f32)
                    })
                    .filter(|&(_, wt)| wt > 0.0)
                    .collect()
            })
            .collect()
    }
    let (wx, wy) = (weights(w, nw), weights(h, nh));
    let mut rows = vec![0.0f32; nw * h * n];
    for y in 0..h {
        for (x, ws) in wx.iter().enumerate() {
            for c in 0..n {
                rows[(y * nw + x) * n + c] = ws
                    .iter()
                    .map(|&(j, wt)| wt * src[(y * w + j) * n + c])
                    .sum();
            }
        }
    }
    let mut out = vec![0.0f32; nw * nh * n];
    for (y, ws) in wy.iter().enumerate() {
        for x in 0..nw {
            for c in 0..n {
                out[(y * nw + x) * n + c] = ws
                    .iter()
                    .map(|&(j, wt)| wt * rows[(j * nw + x) * n + c])
                    .sum();
            }
        }
    }
    out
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
    /// 1 (grey), 2 (grey, alpha), 3 (rgb) or 4 (rgba).
    channels: u8,
    /// Level 0 (the image) and, once [`Texture::with_mips`] built them, the smaller ones.
    levels: Vec<Level>,
    /// Whether the values are linear whatever a lookup asks (HDR and EXR images).
    linear: bool,
    /// The encoding the MIP levels were averaged for (`None`: no levels built).
    mip_srgb: Option<bool>,
    /// The file it was decoded from (canonical), when it came from one through the
    /// [`TextureCache`] (for `ember export`).
    path: Option<PathBuf>,
}

impl Texture {
    /// An 8-bit texture from interleaved texels (`channels` per texel, rows top-down).
    /// Panics if the sizes disagree (callers build from decoded images).
    pub fn from_u8(width: u32, height: u32, channels: u8, data: Vec<u8>) -> Texture {
        let texels = Texels::U8(data.into_boxed_slice());
        Texture::from_level(width, height, channels, texels, false)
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
        let texels = Texels::F32(data.into_boxed_slice());
        Texture::from_level(width, height, channels, texels, linear)
    }

    /// A texture of one level (no pyramid yet). Decoders make the texels, so their
    /// count agreeing with the size is an invariant, not a property of user input.
    fn from_level(width: u32, height: u32, channels: u8, texels: Texels, linear: bool) -> Texture {
        assert!((1..=4).contains(&channels) && width > 0 && height > 0);
        let len = match &texels {
            Texels::U8(t) => t.len(),
            Texels::F32(t) => t.len(),
        };
        assert_eq!(len, width as usize * height as usize * channels as usize);
        Texture {
            channels,
            levels: vec![Level {
                width,
                height,
                texels,
            }],
            linear,
            mip_srgb: None,
            path: None,
        }
    }

    /// `(width, height)` in texels (of level 0).
    pub fn size(&self) -> (u32, u32) {
        (self.levels[0].width, self.levels[0].height)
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

    /// Levels held: 1 without MIP-mapping, else down to 1×1.
    pub fn levels(&self) -> usize {
        self.levels.len()
    }

    /// `(width, height)` of level `l`.
    pub fn level_size(&self, l: usize) -> (u32, u32) {
        (self.levels[l].width, self.levels[l].height)
    }

    /// Bytes the texels occupy, every level included.
    pub fn bytes(&self) -> u64 {
        self.levels
            .iter()
            .map(|l| match &l.texels {
                Texels::U8(t) => t.len() as u64,
                Texels::F32(t) => 4 * t.len() as u64,
            })
            .sum()
    }

    /// This texture with its MIP pyramid, averaged for the encoding `srgb` (the one its
    /// lookups will ask: colour channels are decoded from sRGB before averaging and
    /// re-encoded after, alpha and data channels are averaged as they are). Each level
    /// is half the size of the one above, rounded down, down to 1×1.
    pub fn with_mips(mut self, srgb: bool) -> Texture {
        self.levels.truncate(1);
        let n = self.channels as usize;
        let decode = srgb && !self.linear;
        // Channels that hold colour (alpha is never sRGB-encoded).
        let colour = |c: usize| decode && !(c == n - 1 && (n == 2 || n == 4));
        let (w0, h0) = self.size();
        let len = w0 as usize * h0 as usize * n;
        let mut cur: Vec<f32> = (0..len)
            .map(|i| {
                let v = match &self.levels[0].texels {
                    Texels::U8(t) => t[i] as f32 / 255.0,
                    Texels::F32(t) => t[i],
                };
                if colour(i % n) {
                    srgb_to_linear(v)
                } else {
                    v
                }
            })
            .collect();
        let (mut w, mut h) = (w0 as usize, h0 as usize);
        while w > 1 || h > 1 {
            let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
            cur = box_downsample(&cur, (w, h), n, (nw, nh));
            (w, h) = (nw, nh);
            let encode = |i: usize, v: f32| {
                if colour(i % n) {
                    linear_to_srgb(v.clamp(0.0, 1.0))
                } else {
                    v
                }
            };
            let texels = match &self.levels[0].texels {
                Texels::U8(_) => Texels::U8(
                    cur.iter()
                        .enumerate()
                        .map(|(i, &v)| (encode(i, v).clamp(0.0, 1.0) * 255.0).round() as u8)
                        .collect(),
                ),
                Texels::F32(_) => {
                    Texels::F32(cur.iter().enumerate().map(|(i, &v)| encode(i, v)).collect())
                }
            };
            self.levels.push(Level {
                width: w as u32,
                height: h as u32,
                texels,
            });
        }
        self.mip_srgb = Some(srgb);
        self
    }

    /// The encoding the MIP levels were built for (`None`: the texture has no levels).
    pub fn mip_srgb(&self) -> Option<bool> {
        self.mip_srgb
    }

    /// Channel `c` of texel `i` (an index into the interleaved array) of `texels`,
    /// linear; `srgb`: decode it from sRGB.
    #[inline]
    fn channel(&self, texels: &Texels, i: usize, c: usize, srgb: bool) -> f32 {
        match texels {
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

    /// Texel `(x, y)` (row `y` from the top) of level 0 as linear RGBA; `srgb`: the
    /// colour channels are sRGB-encoded (alpha never is).
    #[inline]
    pub fn fetch(&self, x: usize, y: usize, srgb: bool) -> Vec4 {
        self.fetch_level(0, x, y, srgb)
    }

    /// Texel `(x, y)` of level `l`, as [`Texture::fetch`].
    #[inline]
    pub fn fetch_level(&self, l: usize, x: usize, y: usize, srgb: bool) -> Vec4 {
        let level = &self.levels[l];
        let t = &level.texels;
        let n = self.channels as usize;
        let i = (y * level.width as usize + x) * n;
        match n {
            1 => {
                let g = self.channel(t, i, 0, srgb);
                Vec4::new(g, g, g, 1.0)
            }
            2 => {
                let g = self.channel(t, i, 0, srgb);
                Vec4::new(g, g, g, self.channel(t, i, 1, false))
            }
            3 => Vec4::new(
                self.channel(t, i, 0, srgb),
                self.channel(t, i, 1, srgb),
                self.channel(t, i, 2, srgb),
                1.0,
            ),
            _ => Vec4::new(
                self.channel(t, i, 0, srgb),
                self.channel(t, i, 1, srgb),
                self.channel(t, i, 2, srgb),
                self.channel(t, i, 3, false),
            ),
        }
    }

    /// The bilinearly filtered value at `uv` (non-finite coordinates read texel (0, 0));
    /// `srgb` as for [`Texture::fetch`].
    #[inline]
    pub fn lookup(&self, uv: Vec2, wrap: Wrap, srgb: bool) -> Vec4 {
        self.bilinear(0, uv, wrap, srgb)
    }

    /// The bilinear lookup in level `l`.
    #[inline]
    fn bilinear(&self, l: usize, uv: Vec2, wrap: Wrap, srgb: bool) -> Vec4 {
        let (width, height) = self.level_size(l);
        let uv = if uv.is_finite() { uv } else { Vec2::ZERO };
        let x = uv.x * width as f32 - 0.5;
        let y = (1.0 - uv.y) * height as f32 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let (xa, xb) = (wrap.index(x0, width), wrap.index(x0 + 1, width));
        let (ya, yb) = (wrap.index(y0, height), wrap.index(y0 + 1, height));
        let f = |x, y| self.fetch_level(l, x, y, srgb);
        let top = f(xa, ya).lerp(f(xb, ya), fx);
        let bottom = f(xa, yb).lerp(f(xb, yb), fx);
        top.lerp(bottom, fy)
    }

    /// The MIP level (fractional, unclamped) for a footprint of `footprint` in texture
    /// coordinates (the ray cone's width on the surface over the surface's length per
    /// unit of texture coordinate).
    #[inline]
    pub fn level_of(&self, footprint: f32) -> f32 {
        let (w, h) = self.size();
        (footprint * (w as f32 * h as f32).sqrt()).log2()
    }

    /// The trilinearly filtered value at `uv` for a footprint of `footprint` in texture
    /// coordinates (see the module header); exactly [`Texture::lookup`] where the level
    /// is at most 0, where the footprint is 0 or not finite, and on a texture without
    /// levels.
    #[inline]
    pub fn lookup_footprint(&self, uv: Vec2, footprint: f32, wrap: Wrap, srgb: bool) -> Vec4 {
        let top = self.levels.len() - 1;
        let lod = self.level_of(footprint);
        // NaN (from a non-finite footprint) fails the comparison and reads level 0.
        // Levels averaged for the other encoding would be wrong: level 0 only.
        let matching = self.linear || self.mip_srgb == Some(srgb);
        if top == 0 || !matching || !(lod > 0.0) {
            return self.bilinear(0, uv, wrap, srgb);
        }
        if lod >= top as f32 {
            return self.bilinear(top, uv, wrap, srgb);
        }
        let l = lod.floor();
        let t = lod - l;
        let l = l as usize;
        self.bilinear(l, uv, wrap, srgb)
            .lerp(self.bilinear(l + 1, uv, wrap, srgb), t)
    }

    /// Channel `c` (0–3 as in [`Texture::fetch`]) of the filtered linear value and its
    /// derivatives along u and v (central differences one texel apart), for bump mapping.
    pub fn gradient(&self, uv: Vec2, wrap: Wrap, c: usize) -> (f32, Vec2) {
        let (width, height) = self.size();
        let du = 1.0 / width as f32;
        let dv = 1.0 / height as f32;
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

    /// The mean of channel `c` of level `l`, read as linear.
    fn level_mean(t: &Texture, l: usize, c: usize, srgb: bool) -> f64 {
        let (w, h) = t.level_size(l);
        let mut sum = 0.0;
        for y in 0..h as usize {
            for x in 0..w as usize {
                sum += t.fetch_level(l, x, y, srgb)[c] as f64;
            }
        }
        sum / (w * h) as f64
    }

    #[test]
    fn mip_levels_are_2x2_means_down_to_1x1() {
        // 4×2 grey, linear data: level 1 is 2×1, level 2 is 1×1.
        let t = Texture::from_u8(4, 2, 1, vec![0, 20, 40, 60, 100, 120, 140, 160]).with_mips(false);
        assert_eq!(t.levels(), 3);
        assert_eq!(t.level_size(1), (2, 1));
        assert_eq!(t.level_size(2), (1, 1));
        // (0 + 20 + 100 + 120) / 4 = 60, (40 + 60 + 140 + 160) / 4 = 100; then 80.
        assert!((t.fetch_level(1, 0, 0, false).x - 60.0 / 255.0).abs() < 1e-6);
        assert!((t.fetch_level(1, 1, 0, false).x - 100.0 / 255.0).abs() < 1e-6);
        assert!((t.fetch_level(2, 0, 0, false).x - 80.0 / 255.0).abs() < 1e-6);
        // One third more memory at most: 8 + 2 + 1 bytes.
        assert_eq!(t.bytes(), 11);
    }

    #[test]
    fn odd_sized_levels_are_area_weighted_and_keep_the_mean() {
        // 3×1: one texel of level 1 averaging all three.
        let t = Texture::from_f32(3, 1, 1, vec![0.0, 0.3, 0.9], true).with_mips(false);
        assert_eq!(t.levels(), 2);
        assert!((t.fetch_level(1, 0, 0, false).x - 0.4).abs() < 1e-6);
        // 5×3, 4 channels (alpha included): 2×1, then 1×1; every level keeps the mean.
        let data: Vec<f32> = (0..5 * 3 * 4)
            .map(|i| ((i * 37) % 17) as f32 / 16.0)
            .collect();
        let t = Texture::from_f32(5, 3, 4, data, true).with_mips(false);
        assert_eq!(t.level_size(1), (2, 1));
        assert_eq!(t.levels(), 3);
        for c in 0..4 {
            let m0 = level_mean(&t, 0, c, false);
            for l in 1..3 {
                let m = level_mean(&t, l, c, false);
                assert!((m - m0).abs() < 1e-5, "level {l} channel {c}: {m} vs {m0}");
            }
        }
        // Level 1's first texel covers columns [0, 2.5) of rows 0..3: columns 0 and 1
        // fully and half of column 2.
        let v = |x: usize, y: usize| t.fetch(x, y, false).x as f64;
        let want: f64 = (0..3)
            .map(|y| (v(0, y) + v(1, y) + 0.5 * v(2, y)) / 2.5)
            .sum::<f64>()
            / 3.0;
        assert!((t.fetch_level(1, 0, 0, false).x as f64 - want).abs() < 1e-6);
    }

    #[test]
    fn srgb_levels_average_in_linear_and_alpha_stays_linear() {
        // Black and white in sRGB average to linear 0.5 (sRGB 188), not to sRGB 128;
        // alpha 0 and 255 average to 0.5 as they are.
        let t = Texture::from_u8(2, 1, 4, vec![0, 0, 0, 0, 255, 255, 255, 255]).with_mips(true);
        let v = t.fetch_level(1, 0, 0, true);
        // Within half an 8-bit step of sRGB around 188 (about 0.002 in linear).
        assert!((v.x - 0.5).abs() < 3e-3, "{v}");
        assert!((v.w - 128.0 / 255.0).abs() < 1e-6, "{v}");
        assert_eq!(t.mip_srgb(), Some(true));
        // Levels of 8-bit textures stay 8-bit.
        assert_eq!(t.bytes(), 8 + 4);
    }

    #[test]
    fn footprints_at_level_0_or_below_are_exactly_bilinear() {
        let data: Vec<u8> = (0..16 * 8 * 3).map(|i| ((i * 53) % 256) as u8).collect();
        let t = Texture::from_u8(16, 8, 3, data).with_mips(true);
        assert_eq!(t.levels(), 5);
        // sqrt(16 · 8) texels per unit of uv: a footprint of 1/sqrt(128) is level 0.
        let level0 = 1.0 / 128f32.sqrt();
        for i in 0..200 {
            let uv = Vec2::new(i as f32 * 0.0137 - 0.3, i as f32 * 0.0291 + 0.1);
            for wrap in [Wrap::Repeat, Wrap::Clamp] {
                let b = t.lookup(uv, wrap, true);
                for f in [0.0, level0 * 0.25, level0, f32::NAN, -1.0] {
                    assert_eq!(
                        t.lookup_footprint(uv, f, wrap, true),
                        b,
                        "uv {uv} footprint {f}"
                    );
                }
            }
        }
    }

    #[test]
    fn footprints_between_levels_are_trilinear() {
        let data: Vec<u8> = (0..8 * 8).map(|i| ((i * 29) % 256) as u8).collect();
        let t = Texture::from_u8(8, 8, 1, data).with_mips(false);
        let uv = Vec2::new(0.3, 0.6);
        let at = |l: usize| t.bilinear(l, uv, Wrap::Repeat, false);
        // Footprint 2/8: level 1 exactly; 3/8: log2(3) ≈ 1.585 between 1 and 2.
        assert_eq!(t.lookup_footprint(uv, 0.25, Wrap::Repeat, false), at(1));
        let f = 3f32.log2() - 1.0;
        let want = at(1).lerp(at(2), f);
        let got = t.lookup_footprint(uv, 0.375, Wrap::Repeat, false);
        assert!((got - want).abs().max_element() < 1e-6);
        // Beyond the top level: the 1×1 level.
        assert_eq!(t.lookup_footprint(uv, 100.0, Wrap::Repeat, false), at(3));
        // Levels built for the other encoding are not read.
        assert_eq!(
            t.lookup_footprint(uv, 0.25, Wrap::Repeat, true),
            t.lookup(uv, Wrap::Repeat, true)
        );
    }
}
