//! Perfect mirror.
//!
//! ```toml
//! [materials.mirror]
//! type = "mirror"
//! reflectance = 0.9   # default 1
//! ```

use super::Param;
use crate::bsdf::Bsdf;
use crate::math::Rgb;
use crate::texture::TextureLookup;

/// Perfect specular reflection with a reflectance.
#[derive(Clone, Debug)]
pub struct MirrorMaterial {
    /// Reflectance in [0, 1].
    pub reflectance: Param<Rgb>,
}

impl MirrorMaterial {
    /// The scene-file keys this material takes.
    pub const KEYS: &'static [&'static str] = &["reflectance"];

    /// The BSDF where `at` reads the textures.
    #[inline]
    pub fn bsdf(&self, at: TextureLookup) -> Bsdf {
        Bsdf::Mirror(self.reflectance.eval(at))
    }

    pub(super) fn constant_bsdf(&self) -> Option<Bsdf> {
        Some(Bsdf::Mirror(self.reflectance.constant()?))
    }
}
