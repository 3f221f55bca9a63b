//! Materials: what a surface is made of. A [`Material`] is evaluated at an
//! [`Interaction`] into a [`Bsdf`], the scattering function at that point.
//!
//! Parameters are [`Param`]s: values that may vary over the surface, a constant or a
//! texture looked up at the interaction's texture coordinates ([`crate::texture`]).
//! Besides its scattering, a material may carry [`SurfaceMaps`]: an alpha cut-out and a
//! normal or bump map, which apply to every kind alike.
//!
//! Adding a material: one file here (its parameters, the scene keys it takes and its
//! `bsdf`), one arm of [`Material`], and its entry in the scene loader's material table
//! (`scene/load/materials.rs`: keys, defaults; new keys in `scene::desc::MaterialDesc`).

mod conductor;
mod dielectric;
mod diffuse;
mod glossy;
mod maps;
mod mirror;

pub use conductor::ConductorMaterial;
pub use dielectric::DielectricMaterial;
pub use diffuse::DiffuseMaterial;
pub use glossy::GlossyMaterial;
pub use maps::{NormalMap, SurfaceMaps, TangentConvention};
pub use mirror::MirrorMaterial;

pub use crate::texture::Param;

use crate::bsdf::Bsdf;
use crate::interaction::Interaction;
use crate::texture::Texel;

/// Material parameters are evaluated at an interaction's texture coordinates.
impl<T: Texel> Param<T> {
    /// The value at `it`.
    #[inline]
    pub fn eval(&self, it: &Interaction) -> T {
        self.at(it.uv)
    }
}

/// A surface material (a small closed set: one arm per kind).
#[derive(Clone, Debug)]
pub enum Material {
    /// Lambertian reflection.
    Diffuse(DiffuseMaterial),
    /// Perfect specular reflection.
    Mirror(MirrorMaterial),
    /// Rough metal (GGX).
    Conductor(ConductorMaterial),
    /// Lambertian base plus GGX specular.
    Glossy(GlossyMaterial),
    /// Smooth glass.
    Dielectric(DielectricMaterial),
}

impl Material {
    /// The BSDF at `it`.
    #[inline]
    pub fn bsdf(&self, it: &Interaction) -> Bsdf {
        match self {
            Material::Diffuse(m) => m.bsdf(it),
            Material::Mirror(m) => m.bsdf(it),
            Material::Conductor(m) => m.bsdf(it),
            Material::Glossy(m) => m.bsdf(it),
            Material::Dielectric(m) => m.bsdf(it),
        }
    }

    /// The BSDF when every parameter is a constant (the same everywhere), else `None`.
    pub fn constant_bsdf(&self) -> Option<Bsdf> {
        match self {
            Material::Diffuse(m) => m.constant_bsdf(),
            Material::Mirror(m) => m.constant_bsdf(),
            Material::Conductor(m) => m.constant_bsdf(),
            Material::Glossy(m) => m.constant_bsdf(),
            Material::Dielectric(m) => m.constant_bsdf(),
        }
    }
}
