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

use crate::bsdf::{Bsdf, Diffuse, ScatteringModel};
pub use crate::texture::TextureLookup;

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
    /// The BSDF where `at` reads the textures ([`crate::interaction::Interaction::lookup`]
    /// at a hit).
    #[inline]
    pub fn bsdf(&self, at: TextureLookup) -> Bsdf {
        match self {
            Material::Diffuse(m) => m.bsdf(at),
            Material::Mirror(m) => m.bsdf(at),
            Material::Conductor(m) => m.bsdf(at),
            Material::Glossy(m) => m.bsdf(at),
            Material::Dielectric(m) => m.bsdf(at),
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

/// A [`ScatteringModel`] that a material makes at a hit: the [`Bsdf`] enum from any
/// material, or one kind alone from the materials of that kind (engines use the latter only
/// for scenes whose materials are all of it, [`crate::integrator::SceneFeatures`]).
pub trait MaterialModel: ScatteringModel {
    /// Whether the model is Lambertian reflection alone (kernels then compile no other
    /// lobe).
    const LAMBERTIAN_ONLY: bool = false;
    /// The model of material `m` where `at` reads the textures.
    fn from_material(m: &Material, at: TextureLookup) -> Self;
}

impl MaterialModel for Bsdf {
    #[inline]
    fn from_material(m: &Material, at: TextureLookup) -> Bsdf {
        m.bsdf(at)
    }
}

impl MaterialModel for Diffuse {
    const LAMBERTIAN_ONLY: bool = true;
    /// Lambertian materials only; any other kind reads as black, which an engine never
    /// asks for (it picks this model only when every material is diffuse).
    #[inline]
    fn from_material(m: &Material, at: TextureLookup) -> Diffuse {
        match m {
            Material::Diffuse(d) => d.diffuse(at),
            _ => {
                debug_assert!(false, "the diffuse model built from a {m:?}");
                Diffuse {
                    reflectance: crate::math::Rgb::ZERO,
                }
            }
        }
    }
}
