//! Glossy: Lambertian base plus a GGX specular lobe; see [`crate::bsdf::Glossy`].
//!
//! ```toml
//! [materials.plastic]
//! type = "glossy"
//! diffuse = [0.5, 0.1, 0.1]   # default 0.5
//! specular = 0.04             # default 0.04
//! roughness = 0.1             # GGX alpha, default 0.2 (at least 1e-3)
//! ```

use super::conductor::MIN_ALPHA;
use super::Param;
use crate::bsdf::{Bsdf, Diffuse, Glossy, RoughConductor};
use crate::math::Rgb;
use crate::texture::TextureLookup;

/// Diffuse plus specular, lobes added.
#[derive(Clone, Debug)]
pub struct GlossyMaterial {
    /// Diffuse albedo.
    pub diffuse: Param<Rgb>,
    /// Specular normal-incidence reflectance.
    pub specular: Param<Rgb>,
    /// GGX alpha of the specular lobe.
    pub alpha: Param<f32>,
}

impl GlossyMaterial {
    /// The scene-file keys this material takes.
    pub const KEYS: &'static [&'static str] = &["diffuse", "specular", "roughness"];

    /// The BSDF where `at` reads the textures.
    #[inline]
    pub fn bsdf(&self, at: TextureLookup) -> Bsdf {
        bsdf(
            self.diffuse.eval(at),
            self.specular.eval(at),
            self.alpha.eval(at),
        )
    }

    pub(super) fn constant_bsdf(&self) -> Option<Bsdf> {
        Some(bsdf(
            self.diffuse.constant()?,
            self.specular.constant()?,
            self.alpha.constant()?,
        ))
    }
}

fn bsdf(kd: Rgb, ks: Rgb, alpha: f32) -> Bsdf {
    Bsdf::Glossy(Glossy {
        diffuse: Diffuse { reflectance: kd },
        specular: RoughConductor {
            f0: ks,
            alpha: alpha.max(MIN_ALPHA),
        },
    })
}
