//! BSDFs: Lambertian diffuse, perfect mirror, rough conductor (GGX), smooth dielectric.
//!
//! # Conventions (all BSDFs)
//! - Directions are in the local shading frame (`z` = shading normal), unit length, and
//!   point *away* from the surface; `wo` points toward the viewer (the previous path
//!   vertex), `wi` toward the light (the next vertex).
//! - [`Bsdf::eval`] returns `f(wo, wi)` **without** the `|cos θi|` factor.
//! - [`Bsdf::pdf`] is the solid-angle density of [`Bsdf::sample`] at `wi`; it is 0 for
//!   delta (specular) lobes, which MIS must skip.
//! - [`Bsdf::sample`] returns `None` when it produces no sample. Its `f` and `pdf` satisfy,
//!   for non-delta samples, `f == eval(wo, wi)` and `pdf == pdf(wo, wi)`; for delta samples
//!   `pdf` is the discrete probability of the chosen lobe and `f` already holds the lobe's
//!   weight divided by `|cos θi|`, so `f·|cos θi|/pdf` is the throughput update in all cases.
//! - Reflective BSDFs are two-sided: a `wo` below the shading surface is treated by
//!   mirroring both directions. The dielectric uses the side of `wo` to know whether the ray
//!   is inside (`wo.z < 0`) or outside; its `eta` is the inside index over the outside one.
//! - Transport is of radiance (camera paths): refraction scales by `1/η²`.

mod conductor;
mod dielectric;
mod diffuse;
pub mod fresnel;
mod glossy;

pub use conductor::{roughness_from_phong_exponent, RoughConductor};
pub use dielectric::SmoothDielectric;
pub use diffuse::Diffuse;
pub use glossy::Glossy;

use crate::math::Rgb;
use glam::{Vec2, Vec3};

/// A sampled direction with its BSDF value and density; see the module conventions.
#[derive(Clone, Copy, Debug)]
pub struct BsdfSample {
    /// `f(wo, wi)` (for delta lobes: the lobe weight over `|cos θi|`).
    pub f: Rgb,
    /// The sampled direction, local frame.
    pub wi: Vec3,
    /// Solid-angle density (delta lobes: discrete lobe probability).
    pub pdf: f32,
    /// Whether the sample came from a delta lobe.
    pub specular: bool,
    /// Whether `wi` is on the other side of the surface than `wo`.
    pub transmission: bool,
}

impl BsdfSample {
    /// The throughput factor `f·|cos θi|/pdf`.
    pub fn weight(&self) -> Rgb {
        self.f * (self.wi.z.abs() / self.pdf)
    }
}

/// A surface's scattering function; a small `Copy` enum built per hit.
#[derive(Clone, Copy, Debug)]
pub enum Bsdf {
    /// Lambertian reflection.
    Diffuse(Diffuse),
    /// Perfect specular reflection with a constant reflectance.
    Mirror(Rgb),
    /// GGX microfacet reflection with Schlick's Fresnel.
    Conductor(RoughConductor),
    /// Lambertian base plus GGX specular.
    Glossy(Glossy),
    /// Smooth glass: Fresnel-weighted specular reflection and refraction.
    Dielectric(SmoothDielectric),
}

/// `wo`/`wi` moved to the upper hemisphere for two-sided reflective BSDFs.
fn upper(wo: Vec3, wi: Vec3) -> (Vec3, Vec3) {
    if wo.z < 0.0 {
        (Vec3::new(wo.x, wo.y, -wo.z), Vec3::new(wi.x, wi.y, -wi.z))
    } else {
        (wo, wi)
    }
}

fn flip_z(v: Vec3, flip: bool) -> Vec3 {
    if flip {
        Vec3::new(v.x, v.y, -v.z)
    } else {
        v
    }
}

/// The perfect mirror's sample for `wo_up` (in the mirrored frame, `wo_up.z ≥ 0`) with
/// reflectance `r`: the delta lobe's `f / pdf · cos` is `r`.
#[inline(always)]
pub fn mirror_sample(r: Rgb, wo_up: Vec3) -> BsdfSample {
    let wi = Vec3::new(-wo_up.x, -wo_up.y, wo_up.z);
    BsdfSample {
        f: r / wi.z,
        wi,
        pdf: 1.0,
        specular: true,
        transmission: false,
    }
}

impl Bsdf {
    /// `f(wo, wi)` without the cosine.
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> Rgb {
        match self {
            Bsdf::Diffuse(d) => ScatteringModel::eval(d, wo, wi),
            Bsdf::Conductor(c) => {
                let (wo, wi) = upper(wo, wi);
                c.eval(wo, wi)
            }
            Bsdf::Glossy(g) => {
                let (wo, wi) = upper(wo, wi);
                g.eval(wo, wi)
            }
            Bsdf::Mirror(_) | Bsdf::Dielectric(_) => Rgb::ZERO,
        }
    }

    /// Solid-angle density of [`Bsdf::sample`] at `wi` (0 for delta lobes).
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        match self {
            Bsdf::Diffuse(d) => ScatteringModel::pdf(d, wo, wi),
            Bsdf::Conductor(c) => {
                let (wo, wi) = upper(wo, wi);
                c.pdf(wo, wi)
            }
            Bsdf::Glossy(g) => {
                let (wo, wi) = upper(wo, wi);
                g.pdf(wo, wi)
            }
            Bsdf::Mirror(_) | Bsdf::Dielectric(_) => 0.0,
        }
    }

    /// Samples `wi` from `uc` (lobe choice) and `u` (direction).
    pub fn sample(&self, wo: Vec3, uc: f32, u: Vec2) -> Option<BsdfSample> {
        if wo.z == 0.0 {
            return None;
        }
        let flip = wo.z < 0.0;
        let wo_up = flip_z(wo, flip);
        let s = match self {
            Bsdf::Diffuse(d) => d.sample(wo_up, u),
            Bsdf::Conductor(c) => c.sample(wo_up, u),
            Bsdf::Glossy(g) => g.sample(wo_up, uc, u),
            Bsdf::Mirror(r) => Some(mirror_sample(*r, wo_up)),
            // The dielectric handles both sides itself.
            Bsdf::Dielectric(g) => return g.sample(wo, uc),
        }?;
        Some(BsdfSample {
            wi: flip_z(s.wi, flip),
            ..s
        })
    }

    /// Whether every lobe is a delta (no point in light sampling).
    pub fn is_specular(&self) -> bool {
        matches!(self, Bsdf::Mirror(_) | Bsdf::Dielectric(_))
    }

    /// Whether the BSDF may transmit (it then scatters to both sides).
    pub fn has_transmission(&self) -> bool {
        matches!(self, Bsdf::Dielectric(_))
    }
}

/// The BSDF interface the path-tracing steps are written against, so that an engine can
/// run them on the [`Bsdf`] enum (any material) or, for a scene whose materials are all of
/// one kind, on that kind alone, without the per-call switch over kinds (a specialisation
/// chosen once per render; README, "The two engines"). Conventions as in the module
/// documentation: local shading frame, directions away from the surface, `eval` without
/// the cosine, solid-angle pdfs.
pub trait ScatteringModel: Copy {
    /// `f(wo, wi)` without the cosine.
    fn eval(&self, wo: Vec3, wi: Vec3) -> Rgb;
    /// Solid-angle density of [`ScatteringModel::sample`] at `wi` (0 for delta lobes).
    fn pdf(&self, wo: Vec3, wi: Vec3) -> f32;
    /// Samples `wi` from `uc` (lobe choice) and `u` (direction).
    fn sample(&self, wo: Vec3, uc: f32, u: Vec2) -> Option<BsdfSample>;
    /// Whether every lobe is a delta (no point in light sampling).
    fn is_specular(&self) -> bool;
    /// Whether the BSDF may transmit (it then scatters to both sides).
    fn has_transmission(&self) -> bool;

    /// The geometric and shading normals to shade with, seen from `wo` (world space):
    /// a reflective (two-sided) BSDF is shaded from the side it is seen from, so both
    /// normals are flipped when `wo` is behind the geometric normal `ng`; a transmissive
    /// one keeps the winding's side, which tells inside from outside. Together with the
    /// local-frame mirroring in `eval`, this is all of two-sided shading.
    #[inline]
    fn facing(&self, ng: Vec3, ns: Vec3, wo: Vec3) -> (Vec3, Vec3) {
        if !self.has_transmission() && wo.dot(ng) < 0.0 {
            (-ng, -ns)
        } else {
            (ng, ns)
        }
    }
}

impl ScatteringModel for Bsdf {
    #[inline]
    fn eval(&self, wo: Vec3, wi: Vec3) -> Rgb {
        Bsdf::eval(self, wo, wi)
    }
    #[inline]
    fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        Bsdf::pdf(self, wo, wi)
    }
    #[inline]
    fn sample(&self, wo: Vec3, uc: f32, u: Vec2) -> Option<BsdfSample> {
        Bsdf::sample(self, wo, uc, u)
    }
    #[inline]
    fn is_specular(&self) -> bool {
        Bsdf::is_specular(self)
    }
    #[inline]
    fn has_transmission(&self) -> bool {
        Bsdf::has_transmission(self)
    }
}

/// Lambertian reflection as the only kind: the same arithmetic as [`Bsdf::Diffuse`]
/// (which calls these), two-sided by mirroring.
impl ScatteringModel for Diffuse {
    #[inline]
    fn eval(&self, wo: Vec3, wi: Vec3) -> Rgb {
        let (wo, wi) = upper(wo, wi);
        Diffuse::eval(self, wo, wi)
    }
    #[inline]
    fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        let (wo, wi) = upper(wo, wi);
        Diffuse::pdf(self, wo, wi)
    }
    #[inline]
    fn sample(&self, wo: Vec3, _uc: f32, u: Vec2) -> Option<BsdfSample> {
        if wo.z == 0.0 {
            return None;
        }
        let flip = wo.z < 0.0;
        let s = Diffuse::sample(self, flip_z(wo, flip), u)?;
        Some(BsdfSample {
            wi: flip_z(s.wi, flip),
            ..s
        })
    }
    #[inline]
    fn is_specular(&self) -> bool {
        false
    }
    #[inline]
    fn has_transmission(&self) -> bool {
        false
    }
}

#[cfg(test)]
mod tests;
