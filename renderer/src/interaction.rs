//! The surface point a ray found, as shading sees it: reconstructed from a backend's hit
//! by [`Scene::interaction`](crate::scene::Scene::interaction), in world space at the
//! ray's time. Materials evaluate their parameters at it, lights sample from it.

use crate::geometry::Ray;
use crate::spawn::{gamma, SurfacePoint};
use crate::texture::TextureLookup;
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

/// The unit normal interpolated at barycentrics `(b1, b2)` from the corner normals `n`,
/// zero where they cancel.
#[inline(always)]
pub fn interpolated_normal(n: [Vec3; 3], b1: f32, b2: f32) -> Vec3 {
    let b0 = 1.0 - b1 - b2;
    (b0 * n[0] + b1 * n[1] + b2 * n[2]).normalize_or_zero()
}

/// The geometric and shading normals a hit is shaded with, from the winding normal `ng`
/// (zero for a sliver, which then faces `wo()`, the unit direction back along the ray:
/// a function, so that the per-path reconstruction normalises only for slivers) and the
/// interpolated normal `ns` (zero where there is none; then `ng`), kept on `ng`'s side.
/// Selects only: the lane kernel runs it across lanes.
#[inline(always)]
pub fn oriented_normals(ng: Vec3, ns: Vec3, wo: impl FnOnce() -> Vec3) -> (Vec3, Vec3) {
    let ng = if ng == Vec3::ZERO { wo() } else { ng };
    let ns = if ns == Vec3::ZERO || !ns.is_finite() {
        ng
    } else if ng.dot(ns) < 0.0 {
        -ns
    } else {
        ns
    };
    (ng, ns)
}

/// Texture coordinates at barycentrics `(b1, b2)` of the triangle `corners` (mesh
/// indices `idx`), and ∂p/∂u, ∂p/∂v: from the mesh's coordinates `uvs`, or pbrt's default
/// `(0,0), (1,0), (1,1)` at the corners (and zero derivatives) without them.
#[inline(always)]
pub fn surface_uv(
    uvs: Option<&[Vec2]>,
    idx: [u32; 3],
    corners: [Vec3; 3],
    b1: f32,
    b2: f32,
) -> (Vec2, Vec3, Vec3) {
    match uvs {
        Some(uvs) => {
            let t = [
                uvs[idx[0] as usize],
                uvs[idx[1] as usize],
                uvs[idx[2] as usize],
            ];
            let (dpdu, dpdv) = uv_derivatives(corners, t);
            let b0 = 1.0 - b1 - b2;
            (b0 * t[0] + b1 * t[1] + b2 * t[2], dpdu, dpdv)
        }
        None => (Vec2::new(b1 + b2, b2), Vec3::ZERO, Vec3::ZERO),
    }
}

/// ∂p/∂u and ∂p/∂v of a triangle with corners `p` and texture coordinates `uv` (pbrt-v4
/// §6.5.3); zero for degenerate texture coordinates.
fn uv_derivatives(p: [Vec3; 3], uv: [Vec2; 3]) -> (Vec3, Vec3) {
    let (duv02, duv12) = (uv[0] - uv[2], uv[1] - uv[2]);
    let (dp02, dp12) = (p[0] - p[2], p[1] - p[2]);
    let det = duv02.x * duv12.y - duv02.y * duv12.x;
    if !(det.abs() > 1e-12) {
        return (Vec3::ZERO, Vec3::ZERO);
    }
    let inv = 1.0 / det;
    let dpdu = (duv12.y * dp02 - duv02.y * dp12) * inv;
    let dpdv = (duv02.x * dp12 - duv12.x * dp02) * inv;
    if dpdu.is_finite() && dpdv.is_finite() {
        (dpdu, dpdv)
    } else {
        (Vec3::ZERO, Vec3::ZERO)
    }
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
    /// Where the point's material reads its textures.
    #[inline(always)]
    pub fn lookup(&self) -> TextureLookup {
        TextureLookup {
            uv: self.uv,
            footprint: self.uv_footprint,
        }
    }

    /// A ray leaving the point in direction `d`, at the point's time.
    #[inline(always)]
    pub fn spawn_ray(&self, d: Vec3) -> Ray {
        self.sp.spawn_ray(d, self.time)
    }
}
