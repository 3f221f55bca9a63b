//! The brute-force reference: every triangle of every world mesh and of every instance's
//! prototype, tested with the same watertight test and the same alpha cut-outs as the BVH
//! backend. O(n) per ray; for
//! differential tests only.

use super::{Accel, SceneGeometry};
use crate::geometry::{Hit, Ray};
use crate::triangle::WatertightRay;

/// Tests every triangle.
pub struct BruteForce {
    geometry: SceneGeometry,
}

impl BruteForce {
    /// Wraps the geometry.
    pub fn new(geometry: &SceneGeometry) -> BruteForce {
        BruteForce {
            geometry: geometry.clone(),
        }
    }

    fn closest(&self, ray: &Ray, t_max: f32) -> Option<Hit> {
        if !ray.is_valid() || !(t_max > 0.0) {
            return None;
        }
        let time = ray.clamped_time();
        let seed = crate::alpha::ray_seed(ray.o, ray.d, ray.clamped_time());
        let g = &self.geometry;
        let instanced = g.instanced_mask();
        let mut best: Option<Hit> = None;
        let mut test = |mesh: u32, local: &Ray, instance: Option<u32>| {
            let m = &g.meshes[mesh as usize];
            if !m.exists_at(time) {
                return;
            }
            let wt = WatertightRay::new(local.o, local.d);
            for p in 0..m.indices.len() as u32 {
                let limit = best.map_or(t_max, |h| h.t);
                if let Some(h) = wt.intersect(&m.triangle_at(p, time), limit) {
                    if m.alpha
                        .as_ref()
                        .is_some_and(|a| !a.keeps(p, h.b1, h.b2, seed))
                    {
                        continue;
                    }
                    best = Some(Hit {
                        t: h.t,
                        mesh,
                        prim: p,
                        b1: h.b1,
                        b2: h.b2,
                        instance,
                    });
                }
            }
        };
        for (m, _) in instanced.iter().enumerate().filter(|(_, &i)| !i) {
            test(m as u32, ray, None);
        }
        for (i, inst) in g.instances.iter().enumerate() {
            let inv = inst.transform_at(time).matrix().inverse();
            let local = Ray::new(
                inv.transform_point3(ray.o),
                inv.transform_vector3(ray.d),
                time,
            );
            for &m in &g.prototypes[inst.prototype as usize].meshes {
                test(m, &local, Some(i as u32));
            }
        }
        best
    }
}

impl Accel for BruteForce {
    fn intersect(&self, ray: &Ray, t_max: f32) -> Option<Hit> {
        self.closest(ray, t_max)
    }

    fn occluded(&self, ray: &Ray, t_max: f32) -> bool {
        self.closest(ray, t_max).is_some()
    }
}
