//! Emissive triangles: area lights sampled uniformly by area.

use super::sampler::area_power;
use super::{Emitter, LightPoint, LightSample};
use crate::accel::SceneGeometry;
use crate::interaction::Interaction;
use crate::math::luminance;
use crate::math::{sample_uniform_triangle, Rgb};
use crate::spawn::{gamma, SurfacePoint};
use glam::{Vec2, Vec3};

/// A world-space triangle as light sampling uses it.
#[derive(Clone, Copy, Debug)]
pub struct TriangleShape {
    /// Corners.
    pub corners: [Vec3; 3],
    /// Unit normal by winding (zero for a degenerate triangle).
    pub n: Vec3,
    /// Area.
    pub area: f32,
}

impl TriangleShape {
    /// The shape of the triangle with these corners.
    pub fn new(corners: [Vec3; 3]) -> TriangleShape {
        let [p0, p1, p2] = corners;
        let cross = (p1 - p0).cross(p2 - p0);
        TriangleShape {
            corners,
            n: cross.normalize_or_zero(),
            area: 0.5 * cross.length(),
        }
    }

    /// A point uniform by area seen from `receiver`, from the numbers `u`, with the
    /// choice probability `pmf`: the point (error bound, the shape's normal), the unit
    /// direction to it and its solid-angle density. None where nothing can be lit
    /// (degenerate shape, the receiver on it, its back face when only the front emits).
    /// Plain float arithmetic without calls: the lane kernels run it across lanes.
    #[inline(always)]
    pub fn sample_from(
        &self,
        receiver: Vec3,
        u: Vec2,
        pmf: f32,
        two_sided: bool,
    ) -> Option<(SurfacePoint, Vec3, f32)> {
        let TriangleShape { corners, n, area } = *self;
        let [p0, p1, p2] = corners;
        let b = sample_uniform_triangle(u);
        let p = b.x * p0 + b.y * p1 + b.z * p2;
        let p_error = gamma(6) * ((b.x * p0).abs() + (b.y * p1).abs() + (b.z * p2).abs());
        let to = p - receiver;
        let dist2 = to.length_squared();
        let wi = to / dist2.sqrt();
        let cos_l = n.dot(-wi);
        let pdf = pmf * dist2 / (cos_l.abs() * area);
        // Every value first, then one test (`&`, `|`: no early return), so that across
        // lanes no load waits behind a branch (README, "The lane kernel").
        let lit =
            !(area <= 0.0) & (n != Vec3::ZERO) & !(dist2 <= 0.0) & (two_sided | (cos_l > 0.0));
        lit.then_some((SurfacePoint { p, p_error, n }, wi, pdf))
    }
}

/// Solid-angle density at `from` of a point `p` (normal `n`) sampled uniformly on an
/// emitter of area `area` chosen with probability `pmf`; 0 for a degenerate emitter or a
/// grazing direction.
#[inline(always)]
pub fn solid_angle_pdf(pmf: f32, area: f32, from: Vec3, p: Vec3, n: Vec3) -> f32 {
    let to = p - from;
    let dist2 = to.length_squared();
    let cos_l = n.dot(to / dist2.sqrt()).abs();
    if area <= 0.0 || cos_l <= 0.0 {
        return 0.0;
    }
    pmf * dist2 / (cos_l * area)
}

/// One emissive triangle of a mesh.
#[derive(Clone, Copy, Debug)]
pub struct TriangleLight {
    /// Mesh index.
    pub mesh: u32,
    /// Triangle index within the mesh.
    pub prim: u32,
    /// The instance placing the mesh, if it moves rigidly.
    pub instance: Option<u32>,
    /// Emitted radiance.
    pub radiance: Rgb,
    /// Whether both faces emit (else only the front, by winding).
    pub two_sided: bool,
    /// The world-space shape when the triangle never moves: precomputed, because light
    /// sampling runs at every path vertex. None for moving emitters (computed at the
    /// receiver's time).
    pub fixed: Option<TriangleShape>,
    /// The shape at mid-shutter, for the power estimate.
    mid_area: f32,
}

impl TriangleLight {
    /// Triangle `prim` of emitter `e`.
    pub fn new(geometry: &SceneGeometry, e: &Emitter, prim: u32) -> TriangleLight {
        let mesh = &geometry.meshes[e.mesh as usize];
        let shape = TriangleShape::new(geometry.world_triangle(e.mesh, e.instance, prim, 0.5));
        let moves = mesh.is_deforming() || e.instance.is_some();
        TriangleLight {
            mesh: e.mesh,
            prim,
            instance: e.instance,
            radiance: e.radiance,
            two_sided: e.two_sided,
            fixed: (!moves).then_some(shape),
            mid_area: shape.area,
        }
    }

    /// Power weight: π·A·L per emitting face, at mid-shutter.
    pub fn power(&self) -> f32 {
        let sides = if self.two_sided { 2.0 } else { 1.0 };
        area_power(self.mid_area, luminance(self.radiance)) * sides
    }

    /// The shape at `time` (the fixed one for a triangle that never moves).
    #[inline]
    pub fn shape(&self, geometry: &SceneGeometry, time: f32) -> TriangleShape {
        match self.fixed {
            Some(shape) => shape,
            None => TriangleShape::new(geometry.world_triangle(
                self.mesh,
                self.instance,
                self.prim,
                time,
            )),
        }
    }

    /// A point on the triangle seen from `it`, uniform by area; `pmf` is the probability
    /// the light was chosen.
    #[inline(always)]
    pub fn sample(
        &self,
        geometry: &SceneGeometry,
        it: &Interaction,
        pmf: f32,
        u: Vec2,
    ) -> Option<LightSample> {
        // An emitter that exists only during part of the shutter does not light the scene
        // at other times (its shadow rays would find nothing in the way).
        if !geometry.meshes[self.mesh as usize].exists_at(it.time) {
            return None;
        }
        let (point, wi, pdf) =
            self.shape(geometry, it.time)
                .sample_from(it.sp.p, u, pmf, self.two_sided)?;
        Some(LightSample {
            le: self.radiance,
            wi,
            pdf,
            point: LightPoint::Surface(point),
        })
    }

    /// Solid-angle density with which [`TriangleLight::sample`] from `from` produces the
    /// point `it` on this triangle, with the choice probability `pmf`.
    pub fn pdf(
        &self,
        geometry: &SceneGeometry,
        from: &SurfacePoint,
        it: &Interaction,
        pmf: f32,
    ) -> f32 {
        let area = self.shape(geometry, it.time).area;
        solid_angle_pdf(pmf, area, from.p, it.sp.p, it.sp.n)
    }
}
