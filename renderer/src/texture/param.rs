//! [`Param`]: a material parameter that is a constant or a texture lookup.

use super::{Texture, Wrap};
use crate::math::Rgb;
use glam::{Vec2, Vec4};
use std::sync::Arc;

/// Which channel of a texture a scalar parameter reads.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Channel {
    /// Red (or grey).
    #[default]
    R,
    /// Green.
    G,
    /// Blue.
    B,
    /// Alpha (1 where the image has none).
    A,
}

crate::names::named_enum!(Channel, "channel", {
    R => "r",
    G => "g",
    B => "b",
    A => "a",
});

/// A texture as a parameter: the image, the channel a scalar reads, a scale, the wrap mode,
/// and the largest value allowed (reflectances and roughness stay in [0, 1] however the
/// image and scale are).
#[derive(Clone, Debug)]
pub struct TextureParam {
    /// The image (shared through the [`super::TextureCache`]).
    pub texture: Arc<Texture>,
    /// The channel a scalar parameter reads (colour parameters read r, g, b).
    pub channel: Channel,
    /// Multiplies the looked-up value.
    pub scale: f32,
    /// Outside `[0, 1]²`.
    pub wrap: Wrap,
    /// Whether the colour channels are sRGB-encoded (colour maps) or linear (data).
    pub srgb: bool,
    /// Values are clamped to `[0, max]` (NaN reads as 0).
    pub max: f32,
}

impl TextureParam {
    /// The filtered RGBA value at `uv` for a footprint of `footprint` in texture
    /// coordinates (0: the bilinear lookup), scaled and clamped.
    #[inline]
    fn rgba(&self, uv: Vec2, footprint: f32) -> Vec4 {
        (self
            .texture
            .lookup_footprint(uv, footprint, self.wrap, self.srgb)
            * self.scale)
            .max(Vec4::ZERO)
            .min(Vec4::splat(self.max))
    }
}

/// A value a texture can produce: a colour (r, g, b) or a scalar (one channel).
pub trait Texel: Copy {
    /// The value from a filtered, scaled RGBA lookup.
    fn from_rgba(v: Vec4, channel: Channel) -> Self;
}

impl Texel for Rgb {
    #[inline]
    fn from_rgba(v: Vec4, _: Channel) -> Self {
        v.truncate()
    }
}

impl Texel for f32 {
    #[inline]
    fn from_rgba(v: Vec4, channel: Channel) -> Self {
        v[channel as usize]
    }
}

/// A material parameter: a value that may vary over the surface.
#[derive(Clone, Debug)]
pub enum Param<T> {
    /// The same value everywhere.
    Constant(T),
    /// Looked up in an image at the surface point's texture coordinates.
    Texture(TextureParam),
}

/// Where a material reads its textures: texture coordinates and the width of the ray
/// cone's footprint in them (0: none, the bilinear lookup).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TextureLookup {
    /// Texture coordinates.
    pub uv: Vec2,
    /// Footprint width in texture coordinates, for MIP-mapping.
    pub footprint: f32,
}

impl<T: Texel> Param<T> {
    /// The value at `at`, filtered over its footprint.
    #[inline]
    pub fn eval(&self, at: TextureLookup) -> T {
        self.at_footprint(at.uv, at.footprint)
    }

    /// The value at texture coordinates `uv`, bilinearly filtered.
    #[inline]
    pub fn at(&self, uv: Vec2) -> T {
        self.at_footprint(uv, 0.0)
    }

    /// The value at texture coordinates `uv` for a ray cone's footprint of `footprint`
    /// in texture coordinates (MIP-mapped where the texture has levels; 0: bilinear).
    #[inline]
    pub fn at_footprint(&self, uv: Vec2, footprint: f32) -> T {
        match self {
            Param::Constant(v) => *v,
            Param::Texture(t) => T::from_rgba(t.rgba(uv, footprint), t.channel),
        }
    }

    /// The value, if it is the same everywhere.
    pub fn constant(&self) -> Option<T> {
        match self {
            Param::Constant(v) => Some(*v),
            Param::Texture(_) => None,
        }
    }

    /// The texture, if the parameter is one.
    pub fn texture(&self) -> Option<&TextureParam> {
        match self {
            Param::Constant(_) => None,
            Param::Texture(t) => Some(t),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalars_read_their_channel_scaled_and_clamped() {
        let tex = Arc::new(Texture::from_f32(1, 1, 4, vec![0.2, 0.4, 0.6, 0.8], true));
        let p = |channel, scale, max| {
            Param::<f32>::Texture(TextureParam {
                texture: tex.clone(),
                channel,
                scale,
                wrap: Wrap::Repeat,
                srgb: false,
                max,
            })
        };
        let uv = Vec2::splat(0.5);
        assert!((p(Channel::G, 1.0, 1.0).at(uv) - 0.4).abs() < 1e-6);
        assert!((p(Channel::A, 2.0, 1.0).at(uv) - 1.0).abs() < 1e-6);
        assert!((p(Channel::A, 2.0, f32::INFINITY).at(uv) - 1.6).abs() < 1e-6);
        let c = Param::<Rgb>::Texture(TextureParam {
            texture: tex.clone(),
            channel: Channel::R,
            scale: 0.5,
            wrap: Wrap::Clamp,
            srgb: true,
            max: 1.0,
        });
        assert!((c.at(uv) - Rgb::new(0.1, 0.2, 0.3)).abs().max_element() < 1e-6);
        assert!(c.constant().is_none());
        assert_eq!(Param::Constant(0.3f32).at(uv), 0.3);
    }
}
