//! The pure-Rust backend: `obvhs`' compressed wide BVH8 (CWBVH, PLOC build) for static
//! triangles and our motion BVH ([`super::mbvh`]) for moving or time-limited ones, both
//! with our watertight triangle test.
//!
//! Same semantics as the Embree backend: the same meshes and numbering, both faces hit,
//! `t` in `(0, t_max)` in units of `|d|`, ray time clamped to [0, 1]. Motion follows
//! Embree's model: equally spaced time steps with linear vertex interpolation (bounded by
//! linear bounds over each motion-BVH node's time interval), time ranges outside which a
//! mesh does not exist, and instances with a TRS transform per time
//! step (scale and translation lerped, rotation slerped). Instances are a second level:
//! each prototype has one BVH in object space, shared by its instances; a top-level BVH
//! over the instances' bounds finds them, and the ray is transformed into the prototype's
//! space at its time.
//!
//! Why obvhs: it is the fastest well-kept pure-Rust BVH we measured (README, "Rust BVH").

use super::mbvh::{MotionBuildOptions, MotionBvh};
use super::{Accel, SceneGeometry};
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
    let mut dir = ray.d / len;
    // obvhs' node test misses boxes for a direction component of exactly zero (its
    // reciprocal is clamped to ±1/ε and the slab arithmetic loses the hit); a component
    // of ±1e-20 is the same ray to within rounding and traverses correctly.
    for i in 0..3 {
        if dir[i] == 0.0 {
            dir[i] = 1e-20f32.copysign(dir[i]);
        }
    }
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

/// A primitive's box padded by a few ulps on every side: an axis-aligned triangle has a
/// flat box, which the slab test can miss by one rounding.
fn padded(b: Aabb) -> Aabb {
    let pad = |v: Vec3| v.abs() * (4.0 * f32::EPSILON) + Vec3::splat(f32::MIN_POSITIVE);
    Aabb {
        min: b.min - pad(b.min),
        max: b.max + pad(b.max),
    }
}

/// Bounds of a triangle over the time interval `[t0, t1]`: the triangle at both ends and
/// at every key strictly inside (exact for linear motion between keys).
fn swept_bounds(mesh: &TriangleMesh, prim: u32, (t0, t1): (f32, f32)) -> Aabb {
    let mut b = Aabb::EMPTY;
    for p in mesh
        .triangle_at(prim, t0)
        .into_iter()
        .chain(mesh.triangle_at(prim, t1))
    {
        b = b.grow(p);
    }
    let n = mesh.keys.len();
    if n > 1 {
        let (r0, r1) = mesh.time_range;
        let idx = mesh.indices[prim as usize];
        for (k, key) in mesh.keys.iter().enumerate() {
            let tk = r0 + (r1 - r0) * k as f32 / (n - 1) as f32;
            if tk > t0 && tk < t1 {
                for &i in &idx {
                    b = b.grow(key[i as usize]);
                }
            }
        }
    }
    b
}

impl Blas {
    /// Builds over the given `(mesh, triangle)` references, bounding each over the time
    /// interval `span` (the whole shutter: the union over all time steps).
    fn build(meshes: &[TriangleMesh], prims: Vec<(u32, u32)>, span: (f32, f32)) -> Blas {
        let bounds: Vec<PrimBounds> = prims
            .iter()
            .map(|&(m, p)| PrimBounds(to_obvhs(padded(swept_bounds(&meshes[m as usize], p, span)))))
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

    fn memory_bytes(&self) -> usize {
        self.bvh.nodes.len() * std::mem::size_of::<obvhs::cwbvh::node::CwBvhNode>()
            + self.bvh.primitive_indices.len() * 4
            + self.refs.len() * 8
            + self.tris.len() * 36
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

    // Why always: since the motion BVH joined this module's callers, a plain hint no longer
    // inlined it into the traversal closures (callgrind: 5 % more instructions on the
    // static Cornell box).
    #[inline(always)]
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

/// A group of meshes as one unit of traversal (the world-space meshes, or one prototype's
/// meshes in object space): its static triangles in an obvhs BVH, its moving or
/// time-limited ones in a motion BVH.
struct Group {
    blas: Blas,
    moving: MotionBvh,
}

impl Group {
    fn build(geometry: &SceneGeometry, meshes: &[u32], opts: MotionBuildOptions) -> Group {
        type Prims = Vec<(u32, u32)>;
        let (moving_prims, static_prims): (Prims, Prims) = meshes
            .iter()
            .flat_map(|&m| {
                (0..geometry.meshes[m as usize].indices.len() as u32).map(move |p| (m, p))
            })
            .partition(|&(m, _)| timed(&geometry.meshes[m as usize]));
        let (blas, moving) = rayon::join(
            || Blas::build(&geometry.meshes, static_prims, (0.0, 1.0)),
            || MotionBvh::build(&geometry.meshes, &moving_prims, opts),
        );
        Group { blas, moving }
    }

    fn is_empty(&self) -> bool {
        self.blas.refs.is_empty() && self.moving.is_empty()
    }

    fn memory_bytes(&self) -> usize {
        self.blas.memory_bytes() + self.moving.memory_bytes()
    }

    #[inline]
    fn intersect(
        &self,
        meshes: &[TriangleMesh],
        ray: &Ray,
        time: f32,
        t_max: f32,
    ) -> Option<(f32, u32, u32, f32, f32)> {
        let mut best = self.blas.intersect(meshes, ray, time, t_max);
        if !self.moving.is_empty() {
            let limit = best.map_or(t_max, |h| h.0);
            if let Some(h) = self.moving.intersect(meshes, ray, time, limit) {
                best = Some(h);
            }
        }
        best
    }

    #[inline]
    fn occluded(&self, meshes: &[TriangleMesh], ray: &Ray, time: f32, t_max: f32) -> bool {
        self.blas.occluded(meshes, ray, time, t_max)
            || (!self.moving.is_empty() && self.moving.occluded(meshes, ray, time, t_max))
    }
}

/// The top level: an obvhs BVH over the instances' world bounds over the whole shutter,
/// each leaf an instance of a prototype's [`Group`] (shared by all its instances, so memory
/// grows with the instances, not with their triangles).
#[derive(Default)]
struct TopLevel {
    bvh: CwBvh,
    /// Per BVH primitive (in BVH order): the instance index.
    instances: Vec<u32>,
    /// Per instance: its inverse transform when it does not change over the shutter.
    fixed_inverse: Vec<Option<Affine3A>>,
}

impl TopLevel {
    fn build(geometry: &SceneGeometry, prototypes: &[Group]) -> TopLevel {
        // Instances of empty prototypes are left out.
        let placed: Vec<u32> = (0..geometry.instances.len() as u32)
            .filter(|&i| {
                let p = geometry.instances[i as usize].prototype as usize;
                !prototypes[p].is_empty()
            })
            .collect();
        let all = geometry.instance_bounds();
        let bounds: Vec<PrimBounds> = placed
            .iter()
            .map(|&i| PrimBounds(to_obvhs(padded(all[i as usize]))))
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
        TopLevel {
            instances: bvh
                .primitive_indices
                .iter()
                .map(|&k| placed[k as usize])
                .collect(),
            bvh,
            fixed_inverse: geometry
                .instances
                .iter()
                .map(|inst| (!inst.is_moving()).then(|| inst.keys[0].matrix().inverse()))
                .collect(),
        }
    }

    /// `ray` in the object space of instance `i` at `time`.
    #[inline]
    fn to_object(&self, geometry: &SceneGeometry, i: u32, ray: &Ray, time: f32) -> Ray {
        let inv = self.fixed_inverse[i as usize].unwrap_or_else(|| {
            geometry.instances[i as usize]
                .transform_at(time)
                .matrix()
                .inverse()
        });
        Ray::new(
            inv.transform_point3(ray.o),
            inv.transform_vector3(ray.d),
            time,
        )
    }
}

/// The pure-Rust accelerator.
///
/// World-space triangles are split in two: static ones in one obvhs BVH, and moving (or
/// time-limited) ones in one motion BVH ([`MotionBvh`]: linear bounds lerped at the ray's
/// time, temporal splits). Bounds over the whole shutter in one static BVH made a
/// fast-moving triangle's box cover its whole path and the BVH degrade to a near-linear
/// search (the killeroo pair traced 45× slower than Embree that way). Each prototype is
/// built the same way once, in object space, and a top level over the instances
/// ([`TopLevel`]) reaches it.
pub struct BvhAccel {
    geometry: SceneGeometry,
    world: Group,
    prototypes: Vec<Group>,
    top: TopLevel,
}

/// Whether a mesh's triangles must be fetched and bounded at the ray's time.
fn timed(m: &TriangleMesh) -> bool {
    m.is_deforming() || m.time_range != (0.0, 1.0)
}

impl BvhAccel {
    /// Builds the BVHs (in parallel with rayon).
    pub fn build(geometry: &SceneGeometry) -> BvhAccel {
        Self::build_with(geometry, MotionBuildOptions::default())
    }

    /// Builds with the given motion-BVH options (for ablations).
    pub fn build_with(geometry: &SceneGeometry, opts: MotionBuildOptions) -> BvhAccel {
        let instanced = geometry.instanced_mask();
        let world_meshes: Vec<u32> = (0..geometry.meshes.len() as u32)
            .filter(|&m| !instanced[m as usize])
            .collect();
        let (world, prototypes) = rayon::join(
            || Group::build(geometry, &world_meshes, opts),
            || {
                use rayon::prelude::*;
                geometry
                    .prototypes
                    .par_iter()
                    .map(|p| Group::build(geometry, &p.meshes, opts))
                    .collect::<Vec<_>>()
            },
        );
        let top = TopLevel::build(geometry, &prototypes);
        BvhAccel {
            geometry: geometry.clone(),
            world,
            prototypes,
            top,
        }
    }

    /// Bytes used by the BVH nodes, primitive data and instance records (not the meshes).
    pub fn memory_bytes(&self) -> usize {
        self.world.memory_bytes()
            + self
                .prototypes
                .iter()
                .map(Group::memory_bytes)
                .sum::<usize>()
            + self.top.bvh.nodes.len() * std::mem::size_of::<obvhs::cwbvh::node::CwBvhNode>()
            + self.top.bvh.primitive_indices.len() * 8
            + self.top.fixed_inverse.len() * std::mem::size_of::<Option<Affine3A>>()
    }

    /// The motion BVH of the world's moving triangles.
    pub fn motion_bvh(&self) -> &MotionBvh {
        &self.world.moving
    }
}

impl Accel for BvhAccel {
    fn intersect(&self, ray: &Ray, t_max: f32) -> Option<Hit> {
        if !ray.is_valid() || !(t_max > 0.0) {
            return None;
        }
        let time = ray.clamped_time();
        let meshes = &self.geometry.meshes;
        let to_hit = |(t, m, p, b1, b2): (f32, u32, u32, f32, f32), instance| Hit {
            t,
            mesh: m,
            prim: p,
            b1,
            b2,
            instance,
        };
        let mut best = self
            .world
            .intersect(meshes, ray, time, t_max)
            .map(|h| to_hit(h, None));
        if self.top.instances.is_empty() {
            return best;
        }
        let limit = best.map_or(t_max, |h| h.t);
        let (traverse, len) = traversal_ray(ray, limit);
        let mut top_hit = obvhs::ray::RayHit::none();
        self.top.bvh.ray_traverse(traverse, &mut top_hit, |_, k| {
            let i = self.top.instances[k];
            let limit = best.map_or(t_max, |h| h.t);
            let local = self.top.to_object(&self.geometry, i, ray, time);
            let p = self.geometry.instances[i as usize].prototype as usize;
            match self.prototypes[p].intersect(meshes, &local, time, limit) {
                Some(h) => {
                    best = Some(to_hit(h, Some(i)));
                    h.0 * len + ORIGIN_SHIFT
                }
                None => f32::INFINITY,
            }
        });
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
        if self.top.instances.is_empty() {
            return false;
        }
        let (traverse, _) = traversal_ray(ray, t_max);
        !self.top.bvh.ray_traverse_miss(traverse, |_, k| {
            let i = self.top.instances[k];
            let local = self.top.to_object(&self.geometry, i, ray, time);
            let p = self.geometry.instances[i as usize].prototype as usize;
            if self.prototypes[p].occluded(meshes, &local, time, t_max) {
                0.0
            } else {
                f32::INFINITY
            }
        })
    }
}
