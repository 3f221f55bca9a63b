//! Rough conductor: GGX / Trowbridge–Reitz microfacets with visible-normal sampling
//! (Heitz 2018, "Sampling the GGX Distribution of Visible Normals") and Schlick's Fresnel.
//!
//! ```toml
//! [materials.metal]
//! type = "conductor"
//! f0 = [0.95, 0.64, 0.54]   # normal-incidence reflectance (Schlick)
//! roughness = 0.2           # GGX alpha; 0 makes it a perfect mirror
//! ```

use super::fresnel::schlick;
use super::BsdfSample;
use crate::math::{reflect, sample_disk_concentric, Rgb};
use glam::{Vec2, Vec3};
use std::f32::consts::PI;

/// The GGX alpha that matches a Phong (MTL `Ns`) exponent: `α = sqrt(2 / (Ns + 2))`, the
/// Blinn–Phong ↔ Beckmann correspondence of Walter et al. 2007, used for GGX as well.
pub fn roughness_from_phong_exponent(ns: f32) -> f32 {
    (2.0 / (ns.max(0.0) + 2.0)).sqrt()
}

/// Isotropic GGX reflection, `alpha` ∈ (0, 1].
#[derive(Clone, Copy, Debug)]
pub struct RoughConductor {
    /// Normal-incidence reflectance (Schlick's `F0`).
    pub f0: Rgb,
    /// GGX roughness `α` (> 0: use [`super::Bsdf::Mirror`] for 0).
    pub alpha: f32,
}

impl RoughConductor {
    /// Microfacet normal distribution `D(wm)`.
    #[inline(always)]
    fn d(&self, wm: Vec3) -> f32 {
        let cos2 = wm.z * wm.z;
        if cos2 <= 0.0 {
            return 0.0;
        }
        let a2 = self.alpha * self.alpha;
        let tan2 = (1.0 - cos2).max(0.0) / cos2;
        let e = 1.0 + tan2 / a2;
        1.0 / (PI * a2 * cos2 * cos2 * e * e)
    }

    /// Smith's `Λ(w)`.
    #[inline(always)]
    fn lambda(&self, w: Vec3) -> f32 {
        let cos2 = w.z * w.z;
        if cos2 <= 0.0 {
            return f32::INFINITY;
        }
        let tan2 = (1.0 - cos2).max(0.0) / cos2;
        ((1.0 + self.alpha * self.alpha * tan2).sqrt() - 1.0) / 2.0
    }

    #[inline(always)]
    fn g1(&self, w: Vec3) -> f32 {
        1.0 / (1.0 + self.lambda(w))
    }

    /// Height-correlated masking-shadowing `G(wo, wi)`.
    #[inline(always)]
    fn g(&self, wo: Vec3, wi: Vec3) -> f32 {
        1.0 / (1.0 + self.lambda(wo) + self.lambda(wi))
    }

    /// `f = D·G·F / (4 cos θo cos θi)` for both directions above the surface.
    #[inline(always)]
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> Rgb {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return Rgb::ZERO;
        }
        let wm = wo + wi;
        if wm == Vec3::ZERO {
            return Rgb::ZERO;
        }
        let wm = wm.normalize();
        let f = schlick(self.f0, wo.dot(wm).abs());
        f * (self.d(wm) * self.g(wo, wi) / (4.0 * wo.z * wi.z))
    }

    /// Density of visible-normal sampling: `D_wo(wm) / (4 |wo·wm|)`.
    #[inline(always)]
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return 0.0;
        }
        let wm = wo + wi;
        if wm == Vec3::ZERO {
            return 0.0;
        }
        let wm = wm.normalize();
        // D_wo(wm) = G1(wo) / cos θo · D(wm) · |wo·wm|, so the |wo·wm| cancels.
        self.g1(wo) * self.d(wm) / (4.0 * wo.z)
    }

    /// Samples a visible microfacet normal and reflects `wo` about it.
    #[inline(always)]
    pub fn sample(&self, wo: Vec3, u: Vec2) -> Option<BsdfSample> {
        let (sample, valid) = self.sample_always(wo, u);
        valid.then_some(sample)
    }

    /// [`RoughConductor::sample`] as a sample and whether it is one, the sample's values
    /// computed whether or not (without early returns): the lane kernel's form, since
    /// an `Option` that is None in some lanes and selected between leaves LLVM a value
    /// carried from lane to lane, and it then does not vectorise the loop
    /// ([`crate::integrator::LaneScene`]).
    #[inline(always)]
    pub fn sample_always(&self, wo: Vec3, u: Vec2) -> (BsdfSample, bool) {
        // Stretch to the unit-roughness configuration.
        let wh = Vec3::new(self.alpha * wo.x, self.alpha * wo.y, wo.z).normalize();
        let t1 = if wh.z < 0.99999 {
            Vec3::Z.cross(wh).normalize()
        } else {
            Vec3::X
        };
        let t2 = wh.cross(t1);
        // Uniform disk point, warped towards the visible half.
        let mut p = sample_disk_concentric(u);
        let h = (1.0 - p.x * p.x).max(0.0).sqrt();
        let s = 0.5 * (1.0 + wh.z);
        p.y = (1.0 - s) * h + s * p.y;
        let pz = (1.0 - p.length_squared()).max(0.0).sqrt();
        let nh = t1 * p.x + t2 * p.y + wh * pz;
        // Unstretch.
        let wm = Vec3::new(self.alpha * nh.x, self.alpha * nh.y, nh.z.max(1e-6)).normalize();
        let wi = reflect(wo, wm);
        let pdf = self.pdf(wo, wi);
        let sample = BsdfSample {
            f: self.eval(wo, wi),
            wi,
            pdf,
            specular: false,
            transmission: false,
        };
        (sample, !(wo.z <= 0.0) & !(wi.z <= 0.0) & (pdf > 0.0))
    }
}
