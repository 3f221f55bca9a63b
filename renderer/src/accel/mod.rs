//! The acceleration-structure interface: closest hit and occlusion over the scene's
//! triangles, at a ray's time.
//!
//! Every backend answers the same question on the same [`SceneGeometry`]: the same meshes,
//! the same mesh and triangle numbering, both faces hit (no culling), hits in the open
//! interval `(0, t_max)`. The renderer is generic over [`Accel`], so the per-ray call is
//! monomorphised; `--accel` picks the backend once ([`backend`]).

pub mod backend;
pub mod brute;
pub mod bvh;
pub mod embree;
pub mod mbvh;

use crate::geometry::{Aabb, Hit, Ray, TriangleMesh};
use crate::motion::Instance;
use glam::Vec3;

/// A closest-hit and any-hit query engine over a built scene; safe to share between threads.
pub trait Accel: Send + Sync {
    /// The closest hit with `t` in `(0, t_max)`, or `None`. Invalid rays (see
    /// [`Ray::is_valid`]) miss; `ray.time` is clamped to [0, 1].
    fn intersect(&self, ray: &Ray, t_max: f32) -> Option<Hit>;
    /// Whether anything is hit with `t` in `(0, t_max)`. Agrees with
    /// `intersect(ray, t_max).is_some()`.
    fn occluded(&self, ray: &Ray, t_max: f32) -> bool;

    /// Closest hits of a batch: `out[i]` answers `rays[i]` exactly as
    /// [`Accel::intersect`] would (`out` is as long as `rays`). Backends may trace the
    /// batch in SIMD packets; the default asks one ray at a time.
    fn intersect_batch(&self, rays: &[(Ray, f32)], out: &mut [Option<Hit>]) {
        for (o, (r, t)) in out.iter_mut().zip(rays) {
            *o = self.intersect(r, *t);
        }
    }

    /// Occlusion of a batch: `out[i]` answers `rays[i]` exactly as [`Accel::occluded`]
    /// would.
    fn occluded_batch(&self, rays: &[(Ray, f32)], out: &mut [bool]) {
        for (o, (r, t)) in out.iter_mut().zip(rays) {
            *o = self.occluded(r, *t);
        }
    }
}

/// Everything an accelerator builds from.
#[derive(Clone, Debug, Default)]
pub struct SceneGeometry {
    /// All meshes. A mesh no instance names is in world space; an instanced one is in
    /// object space and is reached only through its instances.
    pub meshes: Vec<TriangleMesh>,
    /// Rigid placements of meshes.
    pub instances: Vec<Instance>,
}

impl SceneGeometry {
    /// Per mesh: whether an instance refers to it (and so it is not in the top level).
    pub fn instanced_mask(&self) -> Vec<bool> {
        let mut mask = vec![false; self.meshes.len()];
        for inst in &self.instances {
            if let Some(m) = mask.get_mut(inst.mesh as usize) {
                *m = true;
            }
        }
        mask
    }

    /// World-space bounds over the whole shutter (conservative).
    pub fn bounds(&self) -> Aabb {
        let instanced = self.instanced_mask();
        let mut b = Aabb::EMPTY;
        for (mesh, _) in self.meshes.iter().zip(&instanced).filter(|(_, &i)| !i) {
            b = b.union(mesh.bounds());
        }
        for inst in &self.instances {
            b = b.union(self.instance_bounds(inst));
        }
        b
    }

    /// World-space bounds of an instance over the whole shutter (conservative: the motion
    /// is sampled densely, since rotations sweep arcs between keys, and padded by the
    /// chord error of that sampling).
    pub fn instance_bounds(&self, inst: &Instance) -> Aabb {
        let mb = match self.meshes.get(inst.mesh as usize) {
            Some(m) => m.bounds(),
            None => return Aabb::EMPTY,
        };
        if mb.is_empty() {
            return Aabb::EMPTY;
        }
        let steps = if inst.keys.len() > 1 { 256 } else { 1 };
        let mut b = Aabb::EMPTY;
        for s in 0..=steps {
            let m = inst.transform_at(s as f32 / steps as f32).matrix();
            for c in 0..8 {
                let corner = Vec3::new(
                    if c & 1 == 0 { mb.min.x } else { mb.max.x },
                    if c & 2 == 0 { mb.min.y } else { mb.max.y },
                    if c & 4 == 0 { mb.min.z } else { mb.max.z },
                );
                b = b.grow(m.transform_point3(corner));
            }
        }
        if steps > 1 {
            // Between samples a point on a circle of radius r leaves the chord by at most
            // r·(1 - cos(Δθ/2)); Δθ ≤ π/steps per key interval for turns up to a half turn
            // per key. Pad by a generous 1e-3 of the extent.
            let pad = b.diagonal().length() * 1e-3;
            b = Aabb {
                min: b.min - Vec3::splat(pad),
                max: b.max + Vec3::splat(pad),
            };
        }
        b
    }

    /// The world-space corners of triangle `prim` of `mesh` at `time`, placed by
    /// `instance` (an index into [`SceneGeometry::instances`]) when the mesh is instanced.
    pub fn world_triangle(
        &self,
        mesh: u32,
        instance: Option<u32>,
        prim: u32,
        time: f32,
    ) -> [Vec3; 3] {
        let tri = self.meshes[mesh as usize].triangle_at(prim, time);
        match instance {
            Some(i) => {
                let m = self.instances[i as usize].transform_at(time).matrix();
                tri.map(|p| m.transform_point3(p))
            }
            None => tri,
        }
    }

    /// Total triangles over all meshes.
    pub fn triangle_count(&self) -> usize {
        self.meshes.iter().map(|m| m.indices.len()).sum()
    }
}

/// How much effort the builder spends: a choice of the caller (scene-dependent).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BuildQuality {
    /// Fast build, slower traversal.
    Low,
    /// Embree's default.
    #[default]
    Medium,
    /// Spatial splits: slowest build; faster traversal for coherent packets, not
    /// necessarily for single incoherent rays (measure with `ember bench`).
    High,
}

crate::names::named_enum!(BuildQuality, "build quality", {
    Low => "low",
    Medium => "medium",
    High => "high",
});

/// Rays per packet in batched queries ([`Accel::intersect_batch`]), for backends that
/// trace packets (Embree; the Rust BVH answers batches ray by ray).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PacketWidth {
    /// The widest packet the CPU runs natively (Embree's `NATIVE_RAY16` / `NATIVE_RAY8`
    /// device properties: 16 with AVX-512, 8 with AVX2), else single rays.
    #[default]
    Auto,
    /// 16-ray packets (`rtcIntersect16`), emulated by Embree where not native.
    Sixteen,
    /// 8-ray packets (`rtcIntersect8`).
    Eight,
    /// One ray at a time.
    Single,
}

crate::names::named_enum!(PacketWidth, "packet width", {
    Auto => "auto",
    Sixteen => "16",
    Eight => "8",
    Single => "1",
});

/// Options for building an accelerator.
#[derive(Clone, Copy, Debug, Default)]
pub struct BuildOptions {
    /// Builder quality.
    pub quality: BuildQuality,
    /// Favour traversal robustness over speed (Embree's `RTC_SCENE_FLAG_ROBUST`).
    pub robust: bool,
    /// Favour a compact structure (Embree's `RTC_SCENE_FLAG_COMPACT`).
    pub compact: bool,
    /// Packet width of batched queries.
    pub packets: PacketWidth,
}
