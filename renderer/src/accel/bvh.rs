//! The pure-Rust backend: `obvhs`' compressed wide BVH8 (CWBVH, PLOC build) with our
//! watertight triangle test in the traversal closure.
//!
//! Same semantics as the Embree backend: the same meshes and numbering, both faces hit,
//! `t` in `(0, t_max)` in units of `|d|`, ray time clamped to [0, 1]. Motion follows
//! Embree's model: equally spaced time steps with linear vertex interpolation (per
//! primitive bounds are the union over the steps, conservative for linear motion), time
//! ranges outside which a mesh does not exist, and instances with a TRS transform per time
//! step (scale and translation lerped, rotation slerped). Instances are a second level:
//! each instanced mesh has its own BVH in object space, and the ray is transformed into it
//! at its time.
//!
//! Why obvhs: it is the fastest well-kept pure-Rust BVH we measured (README, "Rust BVH").

use super::{Accel, Instance, SceneGeometry};
use crate::geometry::{Aabb, Hit, Ray, TriangleMesh};
use crate::triangle::WatertightRay;
use glam::{Affine3A, Vec3, Vec3A};
use obvhs::cwbvh::CwBvh;
use obvhs::{Boundable, BvhBuildParams};
use std::time::Duration;

/// Marks a primitive reference whose triangle must be fetched at the ray's time.
const TIMED: u32 = 1 << 31;

/// obvhs 0.4's node test clamps the entry distance to 1e-4 (`cwbvh::node::EPSILON`), so
/// nodes entirely closer than that to the ray origin are skipped, which would lose every
/// nearby hit (contact shadows, scenes at small scales). We traverse with the origin
/// moved back by this distance along the unit direction, so every node in front of the
/// real origin is beyond the clamp; triangle tests still use the real ray.
const ORIGIN_SHIFT: f32 = 2e-4;

/// The traversal ray for `ray` (unit direction, shifted origin) and the factor from
/// `ray`'s `t` to traversal distance: `t' = t·len + ORIGIN_SHIFT`.
fn traversal_ray(ray: &Ray, t_max: f32) -> (obvhs::ray::Ray, f32) {
    let len = ray.d.length();
    let dir = ray.d / len;
    let o = ray.o - dir * ORIGIN_SHIFT;
    (
        obvhs::ray::Ray::new(
            Vec3A::from(o),
            Vec3A::from(dir),
            0.0,
            t_max * len + ORIGIN_SHIFT,
        ),
        len,
    )
}

/// One BVH over a set of triangles (of one or several meshes).
struct Blas {
    bvh: CwBvh,
    /// Per BVH primitive (in BVH order): mesh (with `TIMED` set for moving or
    /// time-limited meshes) and triangle index.
    refs: Vec<(u32, u32)>,
    /// Per BVH primitive: the triangle, for static ones (copied in BVH order for locality).
    tris: Vec<[Vec3; 3]>,
}

struct PrimBounds(obvhs::aabb::Aabb);

impl Boundable for PrimBounds {
    fn aabb(&self) -> obvhs::aabb::Aabb {
        self.0
    }
}

fn to_obvhs(b: Aabb) -> obvhs::aabb::Aabb {
    obvhs::aabb::Aabb::new(Vec3A::from(b.min), Vec3A::from(b.max))
}

impl Blas {
    /// Builds over the given `(mesh, triangle)` references.
    fn build(meshes: &[TriangleMesh], prims: Vec<(u32, u32)>) -> Blas {
        let bounds: Vec<PrimBounds> = prims
            .iter()
            .map(|&(m, p)| {
                let mesh = &meshes[m as usize];
                let idx = mesh.indices[p as usize];
                let b = mesh
                    .keys
                    .iter()
                    .flat_map(|k| idx.iter().map(move |&i| k[i as usize]))
                    .fold(Aabb::EMPTY, Aabb::grow);
                PrimBounds(to_obvhs(b))
            })
            .collect();
        let bvh = if bounds.is_empty() {
            CwBvh::default()
        } else {
            obvhs::cwbvh::builder::build_cwbvh(
                &bounds,
                BvhBuildParams::medium_build(),
                &mut Duration::default(),
            )
        };
        let mut refs = Vec::with_capacity(prims.len());
        let mut tris = Vec::with_capacity(prims.len());
        for &i in &bvh.primitive_indices {
            let (m, p) = prims[i as usize];
            let mesh = &meshes[m as usize];
            let timed = mesh.is_deforming() || mesh.time_range != (0.0, 1.0);
            refs.push((if timed { m | TIMED } else { m }, p));
            tris.push(if timed {
                [Vec3::ZERO; 3]
            } else {
                mesh.triangle_at(p, 0.0)
            });
        }
        Blas { bvh, refs, tris }
    }

    /// Closest hit of `ray` (world or object space) with `t < t_max`.
    fn intersect(
        &self,
        meshes: &[TriangleMesh],
        ray: &Ray,
        time: f32,
        t_max: f32,
    ) -> Option<(f32, u32, u32, f32, f32)> {
        if self.refs.is_empty() {
            return None;
        }
        let wt = WatertightRay::new(ray.o, ray.d);
        let (traverse, len) = traversal_ray(ray, t_max);
        let mut best: Option<(f32, u32, u32, f32, f32)> = None;
        let mut hit = obvhs::ray::RayHit::none();
        self.bvh.ray_traverse(traverse, &mut hit, |_, i| {
            let limit = best.map_or(t_max, |b| b.0);
            match self.test(meshes, &wt, i, time, limit) {
                Some((t, m, p, b1, b2)) => {
                    best = Some((t, m, p, b1, b2));
                    t * len + ORIGIN_SHIFT
                }
                None => f32::INFINITY,
            }
        });
        best
    }

    fn occluded(&self, meshes: &[TriangleMesh], ray: &Ray, time: f32, t_max: f32) -> bool {
        if self.refs.is_empty() {
            return false;
        }
        let wt = WatertightRay::new(ray.o, ray.d);
        let (traverse, _) = traversal_ray(ray, t_max);
        !self.bvh.ray_traverse_miss(traverse, |_, i| {
            match self.test(meshes, &wt, i, time, t_max) {
                // Any hit ends the traversal: report it inside the traversal range.
                Some(_) => 0.0,
                None => f32::INFINITY,
            }
        })
    }

    #[inline]
    fn test(
        &self,
        meshes: &[TriangleMesh],
        wt: &WatertightRay,
        i: usize,
        time: f32,
        t_max: f32,
    ) -> Option<(f32, u32, u32, f32, f32)> {
        let (m, p) = self.refs[i];
        let h = if m & TIMED == 0 {
            wt.intersect(&self.tris[i], t_max)?
        } else {
            let mesh = &meshes[(m & !TIMED) as usize];
            if !mesh.exists_at(time) {
                return None;
            }
            wt.intersect(&mesh.triangle_at(p, time), t_max)?
        };
        Some((h.t, m & !TIMED, p, h.b1, h.b2))
    }
}

/// An instance: its mesh's object-space BVH and its world bounds over the shutter.
struct InstanceAccel {
    blas: Blas,
    bounds: obvhs::aabb::Aabb,
    instance: Instance,
    /// The inverse transform, when it does not change over the shutter.
    fixed_inverse: Option<Affine3A>,
}

/// The pure-Rust accelerator.
pub struct BvhAccel {
    geometry: SceneGeometry,
    world: Blas,
    instances: Vec<InstanceAccel>,
}

impl BvhAccel {
    /// Builds the BVHs (in parallel with rayon).
    pub fn build(geometry: &SceneGeometry) -> BvhAccel {
        let instanced = geometry.instanced_mask();
        let prims: Vec<(u32, u32)> = geometry
            .meshes
            .iter()
            .enumerate()
            .filter(|(m, _)| !instanced[*m])
            .flat_map(|(m, mesh)| (0..mesh.indices.len() as u32).map(move |p| (m as u32, p)))
            .collect();
        let world = Blas::build(&geometry.meshes, prims);
        let instances = geometry
            .instances
            .iter()
            .map(|inst| {
                let mesh = &geometry.meshes[inst.mesh as usize];
                let prims = (0..mesh.indices.len() as u32)
                    .map(|p| (inst.mesh, p))
                    .collect();
                let fixed = inst.keys.windows(2).all(|w| w[0] == w[1]);
                InstanceAccel {
                    blas: Blas::build(&geometry.meshes, prims),
                    bounds: to_obvhs(geometry.instance_bounds(inst)),
                    fixed_inverse: fixed.then(|| inst.keys[0].matrix().inverse()),
                    instance: inst.clone(),
                }
            })
            .collect();
        BvhAccel {
            geometry: geometry.clone(),
            world,
            instances,
        }
    }

    /// Bytes used by the BVH nodes and primitive data (not the meshes).
    pub fn memory_bytes(&self) -> usize {
        let blas = |b: &Blas| {
            b.bvh.nodes.len() * std::mem::size_of::<obvhs::cwbvh::node::CwBvhNode>()
                + b.bvh.primitive_indices.len() * 4
                + b.refs.len() * 8
                + b.tris.len() * 36
        };
        blas(&self.world) + self.instances.iter().map(|i| blas(&i.blas)).sum::<usize>()
    }

    fn to_object(inst: &InstanceAccel, ray: &Ray, time: f32) -> Ray {
        let inv = inst
            .fixed_inverse
            .unwrap_or_else(|| inst.instance.transform_at(time).matrix().inverse());
        Ray::new(
            inv.transform_point3(ray.o),
            inv.transform_vector3(ray.d),
            time,
        )
    }

    fn hits_box(b: &obvhs::aabb::Aabb, ray: &Ray, t_max: f32) -> bool {
        let inv = Vec3A::ONE / Vec3A::from(ray.d);
        let o = Vec3A::from(ray.o);
        let t0 = (b.min - o) * inv;
        let t1 = (b.max - o) * inv;
        let near = t0.min(t1).max_element().max(0.0);
        let far = t0.max(t1).min_element().min(t_max);
        // NaN (0·inf on a slab boundary) counts as a hit: conservative.
        !(near > far)
    }
}

impl Accel for BvhAccel {
    fn intersect(&self, ray: &Ray, t_max: f32) -> Option<Hit> {
        if !ray.is_valid() || !(t_max > 0.0) {
            return None;
        }
        let time = ray.clamped_time();
        let meshes = &self.geometry.meshes;
        let mut best = self
            .world
            .intersect(meshes, ray, time, t_max)
            .map(|(t, m, p, b1, b2)| Hit {
                t,
                mesh: m,
                prim: p,
                b1,
                b2,
                instance: None,
            });
        for (i, inst) in self.instances.iter().enumerate() {
            let limit = best.map_or(t_max, |h| h.t);
            if !Self::hits_box(&inst.bounds, ray, limit) {
                continue;
            }
            let local = Self::to_object(inst, ray, time);
            if let Some((t, m, p, b1, b2)) = inst.blas.intersect(meshes, &local, time, limit) {
                best = Some(Hit {
                    t,
                    mesh: m,
                    prim: p,
                    b1,
                    b2,
                    instance: Some(i as u32),
                });
            }
        }
        best
    }

    fn occluded(&self, ray: &Ray, t_max: f32) -> bool {
        if !ray.is_valid() || !(t_max > 0.0) {
            return false;
        }
        let time = ray.clamped_time();
        let meshes = &self.geometry.meshes;
        if self.world.occluded(meshes, ray, time, t_max) {
            return true;
        }
        self.instances.iter().any(|inst| {
            Self::hits_box(&inst.bounds, ray, t_max)
                && inst
                    .blas
                    .occluded(meshes, &Self::to_object(inst, ray, time), time, t_max)
        })
    }
}
