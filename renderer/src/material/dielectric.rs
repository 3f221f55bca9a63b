//! Smooth dielectric (glass); see [`crate::bsdf::SmoothDielectric`].
//!
//! ```toml
//! [materials.glass]
//! type = "dielectric"
//! eta = 1.5   # inside index over outside index, default 1.5
//! ```

use super::Param;
use crate::bsdf::{Bsdf, SmoothDielectric};
use crate::texture::TextureLookup;

/// Smooth glass.
#[derive(Clone, Debug)]
pub struct DielectricMaterial {
    /// Relative index of refraction (inside over outside).
    pub eta: Param<f32>,
}

impl DielectricMaterial {
    /// The scene-file keys this material takes.
    pub const KEYS: &'static [&'static str] = &["eta"];

    /// The BSDF where `at` reads the textures.
    #[inline]
    pub fn bsdf(&self, at: TextureLookup) -> Bsdf {
        Bsdf::Dielectric(SmoothDielectric {
            eta: self.eta.eval(at),
        })
    }

    pub(super) fn constant_bsdf(&self) -> Option<Bsdf> {
        Some(Bsdf::Dielectric(SmoothDielectric {
            eta: self.eta.constant()?,
        }))
    }
}
