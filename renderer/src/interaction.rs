//! The surface point a ray found, as shading sees it: reconstructed from a backend's hit
//! by [`Scene::interaction`](crate::scene::Scene::interaction), in world space at the
//! ray's time. Materials evaluate their parameters at it, lights sample from it.

use crate::geometry::Ray;
use crate::spawn::{gamma, SurfacePoint};
use glam::{Vec2, Vec3};

/// The point at barycentrics `(b1, b2)` of the triangle `corners` and its conservative
/// error bound per coordinate (pbrt-v4 §6.8.6: γ(7) times the sum of the terms' absolute
/// values). Plain float arithmetic: the lane kernels run it across lanes.
#[inline(always)]
pub fn hit_point(corners: [Vec3; 3], b1: f32, b2: f32) -> (Vec3, Vec3) {
    let [p0, p1, p2] = corners;
    let b0 = 1.0 - b1 - b2;
    let p = b0 * p0 + b1 * p1 + b2 * p2;
    let p_error = gamma(7) * ((b0 * p0).abs() + (b1 * p1).abs() + (b2 * p2).abs());
    (p, p_error)
}

/// The unit normal of the triangle `corners` by winding (`(p1 − p0) × (p2 − p0)`), zero
/// for a degenerate one.
#[inline(always)]
pub fn winding_normal(corners: [Vec3; 3]) -> Vec3 {
    let [p0, p1, p2] = corners;
    (p1 - p0).cross(p2 - p0).normalize_or_zero()
}

/// A surface point reconstructed from a hit, in world space at the ray's time.
#[derive(Clone, Copy, Debug)]
pub struct Interaction {
    /// Point, error bound and unit geometric normal (front side by winding).
    pub sp: SurfacePoint,
    /// Unit shading normal, on the same side as the geometric normal.
    pub ns: Vec3,
    /// Normalised shutter time of the ray that found the point (clamped, see
    /// [`crate::motion`]); every ray leaving the point travels at this time.
    pub time: f32,
    /// Texture coordinates: interpolated from the mesh's, or pbrt's default
    /// `(0,0), (1,0), (1,1)` at the corners when it has none.
    pub uv: Vec2,
    /// ∂p/∂u and ∂p/∂v in world space (zero when the mesh has no texture coordinates or
    /// they are degenerate on this triangle).
    pub dpdu: Vec3,
    /// See `dpdu`.
    pub dpdv: Vec3,
    /// Width of the ray cone's footprint on the surface in texture coordinates, for
    /// MIP-mapping (0: none, the bilinear lookup); set by the integrator from the path's
    /// cone ([`crate::integrator::PathState`]).
    pub uv_footprint: f32,
    /// Mesh index.
    pub mesh: u32,
    /// Triangle index.
    pub prim: u32,
}

impl Interaction {
    /// A ray leaving the point in direction `d`, at the point's time.
    #[inline(always)]
    pub fn spawn_ray(&self, d: Vec3) -> Ray {
        self.sp.spawn_ray(d, self.time)
    }
}
