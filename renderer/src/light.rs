//! Lights: emissive triangles (area lights, sampled uniformly by area) and a constant
//! environment (sampled uniformly over the sphere), chosen by an alias table in proportion
//! to their power.
//!
//! All light pdfs here are **solid-angle densities at the receiving point, including the
//! probability of choosing the light**, so they compare directly with BSDF pdfs in MIS.

use crate::math::{luminance, sample_uniform_sphere, sample_uniform_triangle, AliasTable, Rgb};
use crate::scene::{Interaction, Scene};
use crate::spawn::{gamma, SurfacePoint};
use glam::{Vec2, Vec3};
use std::f32::consts::PI;

/// One emissive triangle.
#[derive(Clone, Copy, Debug)]
pub struct LightTriangle {
    /// Mesh index.
    pub mesh: u32,
    /// Triangle index within the mesh.
    pub prim: u32,
    /// The world-space shape when the triangle never moves: precomputed, because light
    /// sampling runs at every path vertex. None for moving emitters (computed at the ray's
    /// time).
    pub fixed: Option<TriangleShape>,
}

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
}

/// The scene's lights.
#[derive(Clone, Debug, Default)]
pub struct Lights {
    /// Emissive triangles; a mesh's triangles are contiguous from its `light_offset`.
    pub triangles: Vec<LightTriangle>,
    /// Constant environment radiance, if any.
    pub environment: Option<Rgb>,
    /// Selection over `triangles` then (last) the environment.
    table: AliasTable,
}

/// Where a light sample is.
#[derive(Clone, Copy, Debug)]
pub enum LightPoint {
    /// A point on an emitter, with its error bound and normal (for the shadow ray).
    Surface(SurfacePoint),
    /// Infinitely far away in the sampled direction.
    Infinite,
}

/// A sampled light direction.
#[derive(Clone, Copy, Debug)]
pub struct LightSample {
    /// Radiance arriving from the light (before visibility).
    pub le: Rgb,
    /// Unit direction from the receiver to the light.
    pub wi: Vec3,
    /// Solid-angle density (light choice included).
    pub pdf: f32,
    /// The sampled point.
    pub point: LightPoint,
}

impl Lights {
    /// Builds the selection table from `(triangle, power)` weights and the environment
    /// power.
    pub fn new(
        triangles: Vec<LightTriangle>,
        powers: &[f32],
        environment: Option<(Rgb, f32)>,
    ) -> Lights {
        let mut weights = powers.to_vec();
        if let Some((_, p)) = environment {
            weights.push(p);
        }
        Lights {
            triangles,
            environment: environment.map(|(le, _)| le),
            table: AliasTable::new(&weights),
        }
    }

    /// Whether there is anything to sample.
    pub fn is_empty(&self) -> bool {
        self.table.is_empty()
    }

    /// Probability of choosing light triangle `i`.
    pub fn pmf_triangle(&self, i: u32) -> f32 {
        self.table.pmf(i as usize)
    }

    /// Probability of choosing the environment.
    pub fn pmf_environment(&self) -> f32 {
        if self.environment.is_some() {
            self.table.pmf(self.triangles.len())
        } else {
            0.0
        }
    }
}

/// Environment power weight for light selection: π·R²·luminance, R the scene's bounding
/// radius (pbrt's estimate of the power an infinite light delivers into the scene).
pub fn environment_power(le: Rgb, radius: f32) -> f32 {
    PI * radius * radius * luminance(le)
}

impl Scene {
    /// Samples a light as seen from `it` at `time` with `uc` (choice) and `u` (point).
    pub fn sample_light(
        &self,
        it: &Interaction,
        time: f32,
        uc: f32,
        u: Vec2,
    ) -> Option<LightSample> {
        let lights = &self.lights;
        let i = lights.table.sample(uc)?;
        let pmf = lights.table.pmf(i);
        if i == lights.triangles.len() {
            let le = lights.environment?;
            let wi = sample_uniform_sphere(u);
            return Some(LightSample {
                le,
                wi,
                pdf: pmf / (4.0 * PI),
                point: LightPoint::Infinite,
            });
        }
        let lt = lights.triangles[i];
        // An emitter that exists only during part of the shutter does not light the scene
        // at other times (its shadow rays would find nothing in the way).
        if !self.geometry.meshes[lt.mesh as usize].exists_at(time) {
            return None;
        }
        let TriangleShape { corners, n, area } = self.light_shape(&lt, time);
        let [p0, p1, p2] = corners;
        let b = sample_uniform_triangle(u);
        let p = b.x * p0 + b.y * p1 + b.z * p2;
        let p_error = gamma(6) * ((b.x * p0).abs() + (b.y * p1).abs() + (b.z * p2).abs());
        if area <= 0.0 || n == Vec3::ZERO {
            return None;
        }
        let to = p - it.sp.p;
        let dist2 = to.length_squared();
        if dist2 <= 0.0 {
            return None;
        }
        let wi = to / dist2.sqrt();
        let cos_l = n.dot(-wi);
        let s = &self.shading[lt.mesh as usize];
        let le = match s.emission {
            Some(le) if s.two_sided || cos_l > 0.0 => le,
            _ => return None,
        };
        let pdf = pmf * dist2 / (cos_l.abs() * area);
        if !(pdf > 0.0 && pdf.is_finite()) {
            return None;
        }
        Some(LightSample {
            le,
            wi,
            pdf,
            point: LightPoint::Surface(SurfacePoint { p, p_error, n }),
        })
    }

    /// The shape of emitter `lt` at `time`.
    fn light_shape(&self, lt: &LightTriangle, time: f32) -> TriangleShape {
        match lt.fixed {
            Some(shape) => shape,
            None => TriangleShape::new(self.world_triangle(lt.mesh, lt.prim, time)),
        }
    }

    /// Solid-angle density with which [`Scene::sample_light`] from `from` would have
    /// produced the emitter point `it` (reached from `from` by BSDF sampling).
    pub fn light_pdf(&self, from: &SurfacePoint, it: &Interaction, time: f32) -> f32 {
        let s = &self.shading[it.mesh as usize];
        if s.emission.is_none() {
            return 0.0;
        }
        let li = s.light_offset + it.prim;
        let pmf = self.lights.pmf_triangle(li);
        let area = match self.lights.triangles.get(li as usize) {
            Some(lt) => self.light_shape(lt, time).area,
            None => return 0.0,
        };
        let to = it.sp.p - from.p;
        let dist2 = to.length_squared();
        let cos_l = it.sp.n.dot(to / dist2.sqrt()).abs();
        if area <= 0.0 || cos_l <= 0.0 {
            return 0.0;
        }
        pmf * dist2 / (cos_l * area)
    }

    /// Solid-angle density of sampling the environment in any direction.
    pub fn environment_pdf(&self) -> f32 {
        self.lights.pmf_environment() / (4.0 * PI)
    }
}

#[cfg(test)]
mod tests {
    use crate::accel::embree::{Device, EmbreeAccel};
    use crate::accel::{Accel, BuildOptions};
    use crate::geometry::Ray;
    use crate::scene::{load_scene_str, Interaction};
    use crate::spawn::SurfacePoint;
    use crate::testing::chi2::{chi2_test_sphere, Chi2Config};
    use crate::testing::CHI2_TEST_COUNT;
    use glam::{Vec2, Vec3};
    use std::path::Path;

    /// Light sampling from a point: the sampled directions follow `pdf`, where the pdf of a
    /// direction is found independently by tracing it to the emitter it hits.
    #[test]
    fn chi2_light_sampling_matches_light_pdf() {
        let scene = load_scene_str(
            r#"
            version = 1
            [camera]
            look_from = [0, 0, 5]
            look_at = [0, 0, 0]
            [environment]
            radiance = [0.2, 0.2, 0.2]
            [[shapes]]
            type = "quad"
            corners = [[-1, 2, -1], [1, 2, -1], [1, 2, 1], [-1, 2, 1]]
            emission = [5, 5, 5]
            two_sided = true
            [[shapes]]
            type = "sphere"
            center = [1.5, -0.5, 0.5]
            radius = 0.6
            subdivisions = 2
            emission = [2, 1, 1]
            "#,
            Path::new("light-test.toml"),
        )
        .unwrap();
        let device = Device::new("").unwrap();
        let accel = EmbreeAccel::build(&device, &scene.geometry, &BuildOptions::default()).unwrap();
        let origin = SurfacePoint {
            p: Vec3::new(-0.2, 0.1, 0.3),
            p_error: Vec3::ZERO,
            n: Vec3::Y,
        };
        let it = Interaction {
            sp: origin,
            ns: Vec3::Y,
            mesh: u32::MAX,
            prim: 0,
        };
        let out = chi2_test_sphere(
            "light_sampling",
            &Chi2Config {
                theta_res: 40,
                phi_res: 80,
                // The lights' silhouettes are steps of the pdf inside cells.
                integration_nodes: 121,
                ..Default::default()
            },
            CHI2_TEST_COUNT,
            |uc, u| {
                let s = scene.sample_light(&it, 0.5, uc, Vec2::from(u))?;
                // A sampled point must not be hidden by the emitter itself (the sphere's
                // far side): such samples carry no radiance and are not in the pdf below.
                Some(s.wi)
            },
            |wi| {
                let ray = Ray::new(origin.p, wi, 0.5);
                let mut pdf = scene.environment_pdf() as f64;
                // Every emitter surface along the ray contributes (both sphere crossings).
                let mut o = ray;
                while let Some(hit) = accel.intersect(&o, f32::INFINITY) {
                    let hit_it = scene.interaction(&o, &hit);
                    let s = &scene.shading[hit.mesh as usize];
                    if s.two_sided || (-wi).dot(hit_it.sp.n) > 0.0 {
                        pdf += scene.light_pdf(&origin, &hit_it, 0.5) as f64;
                    }
                    o = hit_it.sp.spawn_ray(wi, 0.5);
                }
                pdf
            },
        );
        assert!(out.passed, "{}", out.report);
    }
}
