//! Lights: what a path vertex can sample directly (next-event estimation) and what
//! BSDF-sampled rays find (emission at a hit, the environment on escape).
//!
//! # Conventions
//! - Every light pdf here is a **solid-angle density at the receiving point, including
//!   the probability of choosing the light**, so it compares directly with BSDF pdfs in
//!   MIS.
//! - Directions are world-space unit vectors; `wi` points from the receiver to the light.
//! - Times are the scene's normalised shutter time (see [`crate::motion`]): a sample is
//!   taken at the receiving [`Interaction`]'s time.
//!
//! A light is one of the closed set [`Light`] (one file per kind); which light to sample is
//! decided by a [`LightSampler`]: power-proportional ([`PowerLightSampler`]) or by each
//! light's estimated contribution at the receiver ([`SpatialLightSampler`]), as
//! [`LightChoice`] asks.

mod environment;
mod envmap;
mod sampler;
mod triangle;

pub use environment::Environment;
pub use envmap::{
    read_latlong, EnvMapError, EnvMapSource, EnvSampling, EnvironmentMap, LatLongImage,
};
pub use sampler::{
    ChoiceSampler, LightChoice, LightSampler, PowerLightSampler, SpatialLightSampler,
    SPATIAL_MAX_LIGHTS,
};
pub use triangle::{solid_angle_pdf, TriangleLight, TriangleShape};

use crate::accel::SceneGeometry;
use crate::interaction::Interaction;
use crate::math::Rgb;
use crate::spawn::SurfacePoint;
use glam::{Vec2, Vec3};

/// One light.
#[derive(Clone, Debug)]
pub enum Light {
    /// An emissive triangle of a mesh (area light).
    Triangle(TriangleLight),
    /// Light from infinitely far away, in every direction not blocked by the scene.
    Environment(Environment),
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

/// An emitting mesh, as the loader hands it over.
#[derive(Clone, Copy, Debug)]
pub struct Emitter {
    /// Mesh index.
    pub mesh: u32,
    /// The instance placing the mesh, if it moves rigidly.
    pub instance: Option<u32>,
    /// Emitted radiance.
    pub radiance: Rgb,
    /// Whether both faces emit.
    pub two_sided: bool,
}

/// The scene's lights and the choice among them.
#[derive(Clone, Debug, Default)]
pub struct Lights {
    /// All lights; a mesh's triangle lights are contiguous, from the index
    /// [`Lights::build`] returns for it.
    lights: Vec<Light>,
    /// Index of the environment in `lights`, if there is one.
    environment: Option<u32>,
    /// Which light to sample.
    sampler: ChoiceSampler,
    /// The scene's bounding radius (the environment's power share reads it).
    radius: f32,
    /// Whether some light has power.
    has_power: bool,
}

impl Lights {
    /// The lights of `emitters` (every triangle of each) and of `environment`, chosen
    /// among as `choice` asks. Returns them with, per emitter, the index of its first
    /// triangle light.
    pub fn build(
        geometry: &SceneGeometry,
        emitters: &[Emitter],
        environment: Option<Environment>,
        choice: LightChoice,
    ) -> (Lights, Vec<u32>) {
        let mut lights = Vec::new();
        let mut offsets = Vec::with_capacity(emitters.len());
        for e in emitters {
            offsets.push(lights.len() as u32);
            let mesh = &geometry.meshes[e.mesh as usize];
            for prim in 0..mesh.indices.len() as u32 {
                lights.push(Light::Triangle(TriangleLight::new(geometry, e, prim)));
            }
        }
        let mut env_index = None;
        if let Some(env) = environment.filter(|e| !e.is_black()) {
            env_index = Some(lights.len() as u32);
            lights.push(Light::Environment(env));
        }
        let radius = {
            let b = geometry.bounds();
            if b.is_empty() {
                1.0
            } else {
                0.5 * b.diagonal().length().max(1e-6)
            }
        };
        let mut out = Lights {
            lights,
            environment: env_index,
            sampler: ChoiceSampler::default(),
            radius,
            has_power: false,
        };
        out.set_choice(choice);
        (out, offsets)
    }

    /// Chooses lights as `choice` asks from now on.
    pub fn set_choice(&mut self, choice: LightChoice) {
        let power = PowerLightSampler::new(&self.lights, self.radius);
        self.has_power = !power.is_empty();
        self.sampler = ChoiceSampler::new(&self.lights, power, choice);
    }

    /// Why a spatial light choice would not serve these lights (None: it would;
    /// [`sampler::spatial_refusal`]).
    pub fn spatial_refusal(&self) -> Option<&'static str> {
        sampler::spatial_refusal(&self.lights)
    }

    /// The sampler choosing the light at each vertex.
    pub fn sampler(&self) -> &ChoiceSampler {
        &self.sampler
    }

    /// Whether there is anything to sample.
    pub fn is_empty(&self) -> bool {
        !self.has_power
    }

    /// Number of emissive triangles.
    pub fn triangle_count(&self) -> usize {
        self.lights.len() - usize::from(self.environment.is_some())
    }

    /// The environment, if the scene has one.
    pub fn environment(&self) -> Option<&Environment> {
        match self.environment.map(|i| &self.lights[i as usize]) {
            Some(Light::Environment(e)) => Some(e),
            _ => None,
        }
    }

    /// Sets how the environment is sampled ([`Environment::set_sampling`]; no effect
    /// without one); light selection is unchanged.
    pub fn set_environment_sampling(&mut self, sampling: EnvSampling) {
        if let Some(Light::Environment(e)) = self.environment.map(|i| &mut self.lights[i as usize])
        {
            e.set_sampling(sampling);
        }
    }

    /// Samples a light as seen from `it` (at its time) with the two numbers `u`: `u.x`
    /// chooses the light ([`Lights::choose`]) and, remapped, is with `u.y` the point on
    /// it, so that the points on a light of several triangles keep the pair's 2D
    /// stratification. `lit_normal` is `it`'s unit geometric normal on the side light may
    /// arrive from (the side of `wo`: every lobe lit by light sampling reflects), which
    /// the environment's sampling follows ([`Environment::sample`]).
    #[inline(always)]
    pub fn sample(
        &self,
        geometry: &SceneGeometry,
        it: &Interaction,
        lit_normal: Vec3,
        u: Vec2,
    ) -> Option<LightSample> {
        let (i, pmf, ux) = self.choose(&it.sp, u.x)?;
        let u = Vec2::new(ux, u.y);
        let s = match &self.lights[i as usize] {
            Light::Triangle(t) => t.sample(geometry, it, pmf, u)?,
            Light::Environment(e) => e.sample(pmf, u, lit_normal),
        };
        (s.pdf > 0.0 && s.pdf.is_finite()).then_some(s)
    }

    /// The light [`Lights::sample`] picks for `receiver` with the number `u`, the
    /// probability of that choice, and `u` remapped to [0, 1) given the choice (the
    /// point's first number); None when no light has power.
    #[inline(always)]
    pub fn choose(&self, receiver: &SurfacePoint, u: f32) -> Option<(u32, f32, f32)> {
        self.sampler.sample(receiver, u)
    }

    /// The probability that [`Lights::choose`] picks `light` for `receiver`.
    #[inline(always)]
    pub fn choice_pmf(&self, receiver: &SurfacePoint, light: u32) -> f32 {
        self.sampler.pmf(receiver, light)
    }

    /// Light `i`, if there is one.
    pub fn get(&self, i: u32) -> Option<&Light> {
        self.lights.get(i as usize)
    }

    /// Solid-angle density with which [`Lights::sample`] from `from` would have produced
    /// the point `it` on triangle light `light` (reached from `from` by BSDF sampling).
    pub fn pdf_triangle(
        &self,
        geometry: &SceneGeometry,
        from: &SurfacePoint,
        light: u32,
        it: &Interaction,
    ) -> f32 {
        match self.lights.get(light as usize) {
            Some(Light::Triangle(t)) => t.pdf(geometry, from, it, self.choice_pmf(from, light)),
            _ => 0.0,
        }
    }

    /// Radiance of the environment arriving along `-dir` (a ray escaping in direction
    /// `dir`); zero without an environment.
    pub fn environment_radiance(&self, dir: Vec3) -> Rgb {
        self.environment().map_or(Rgb::ZERO, |e| e.radiance(dir))
    }

    /// Solid-angle density with which [`Lights::sample`] from `from` would have chosen
    /// the environment in direction `dir` (unit), where `from.n` is the normal on the
    /// side lit (the `lit_normal` of [`Lights::sample`]; a path keeps its previous
    /// vertex so, [`crate::integrator::PathState::prev_sp`]).
    pub fn pdf_environment(&self, from: &SurfacePoint, dir: Vec3) -> f32 {
        match self.environment {
            Some(i) => self
                .environment()
                .map_or(0.0, |e| e.pdf(dir, self.choice_pmf(from, i), from.n)),
            None => 0.0,
        }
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
    /// direction is found independently by tracing it to the emitter it hits; with a
    /// constant environment, and with an environment map (a turned sky with a bright
    /// patch) competing with the area lights for the light choice.
    #[test]
    fn chi2_light_sampling_matches_light_pdf() {
        let dir = tempfile::tempdir().unwrap();
        let map = dir.path().join("sky.exr");
        exr::prelude::write_rgb_file(&map, 24, 12, |x, y| {
            let bright = if (x, y) == (5, 3) { 40.0 } else { 1.0 };
            (
                0.1 * bright,
                0.05 * (1 + x % 4) as f32 * bright,
                0.02 * (1 + y) as f32,
            )
        })
        .unwrap();
        for environment in [
            "radiance = [0.2, 0.2, 0.2]".to_string(),
            "radiance = [0.2, 0.2, 0.2]\nsampling = \"uniform\"".to_string(),
            format!(
                "map = {:?}\nrotate = 20\nscale = 0.3",
                map.display().to_string()
            ),
        ] {
            chi2_light_sampling(&environment, SPHERE_AND_QUAD, false);
        }
        // Three quads, one facing away from the receiver, and a sky: chosen spatially.
        chi2_light_sampling("radiance = [0.2, 0.2, 0.2]", THREE_QUADS, true);
    }

    /// A two-sided quad above and an emissive sphere of 320 triangles (chosen by power).
    const SPHERE_AND_QUAD: &str = r#"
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
            "#;

    /// A one-sided quad above facing down, one to the side at x = 2.5 facing away from the
    /// receiver at (-0.2, 0.1, 0.3) (lights 2 and 3, weighing nothing there: the spatial
    /// choice never picks them) and one at x = −2.5 facing it.
    const THREE_QUADS: &str = r#"
            [[shapes]]
            type = "quad"
            corners = [[-1, 2, -1], [1, 2, -1], [1, 2, 1], [-1, 2, 1]]
            emission = [5, 5, 5]
            [[shapes]]
            type = "quad"
            corners = [[2.5, -0.5, 0.5], [2.5, -0.5, -0.5], [2.5, 0.5, -0.5], [2.5, 0.5, 0.5]]
            emission = [2, 1, 1]
            [[shapes]]
            type = "quad"
            corners = [[-2.5, -0.5, 0.5], [-2.5, -0.5, -0.5], [-2.5, 0.5, -0.5], [-2.5, 0.5, 0.5]]
            emission = [1, 2, 1]
            "#;

    fn chi2_light_sampling(environment: &str, shapes: &str, spatial: bool) {
        let scene = load_scene_str(
            &format!(
                r#"
            version = 1
            [camera]
            look_from = [0, 0, 5]
            look_at = [0, 0, 0]
            [environment]
            {environment}
            {shapes}
            "#
            ),
            Path::new("light-test.toml"),
        )
        .unwrap();
        assert_eq!(scene.lights.sampler().is_spatial(), spatial);
        let device = Device::new("").unwrap();
        let accel = EmbreeAccel::build(&device, &scene.geometry, &BuildOptions::default()).unwrap();
        // A tilted normal: the constant sky is sampled about it.
        let origin = SurfacePoint {
            p: Vec3::new(-0.2, 0.1, 0.3),
            p_error: Vec3::ZERO,
            n: Vec3::new(0.3, 1.0, -0.2).normalize(),
        };
        if spatial {
            for light in [2, 3] {
                assert_eq!(scene.lights.choice_pmf(&origin, light), 0.0);
            }
        }
        let it = Interaction {
            sp: origin,
            ns: origin.n,
            time: 0.5,
            uv: glam::Vec2::ZERO,
            dpdu: Vec3::ZERO,
            dpdv: Vec3::ZERO,
            uv_footprint: 0.0,
            mesh: u32::MAX,
            prim: 0,
        };
        let env = scene.lights.environment().unwrap();
        let name = match (spatial, env.map().is_some(), env.sampling()) {
            (true, _, _) => "light_sampling_spatial",
            (false, true, _) => "light_sampling_envmap",
            (false, false, crate::light::EnvSampling::Importance) => "light_sampling",
            (false, false, crate::light::EnvSampling::Uniform) => "light_sampling_uniform_sky",
        };
        let out = chi2_test_sphere(
            name,
            &Chi2Config {
                theta_res: 40,
                phi_res: 80,
                // The lights' silhouettes are steps of the pdf inside cells.
                // (Finer for the two quads, close and large: with 121 nodes the pdf
                // integrated to 0.9995 whichever way the light was chosen, and the empty
                // absent cell alone failed the test.)
                integration_nodes: if spatial { 256 } else { 121 },
                ..Default::default()
            },
            CHI2_TEST_COUNT,
            // One pair both chooses the light and places the point on it.
            |_, u| {
                let s = scene
                    .lights
                    .sample(&scene.geometry, &it, origin.n, Vec2::from(u))?;
                // A sampled point must not be hidden by the emitter itself (the sphere's
                // far side): such samples carry no radiance and are not in the pdf below.
                Some(s.wi)
            },
            |wi| {
                let ray = Ray::new(origin.p, wi, 0.5);
                let mut pdf = scene.lights.pdf_environment(&origin, wi) as f64;
                // Every emitter surface along the ray contributes (both sphere crossings).
                let mut o = ray;
                while let Some(hit) = accel.intersect(&o, f32::INFINITY) {
                    let hit_it = scene.interaction(&o, &hit);
                    let s = &scene.shading[hit.mesh as usize];
                    if s.two_sided || (-wi).dot(hit_it.sp.n) > 0.0 {
                        pdf += scene.light_pdf(&origin, &hit_it) as f64;
                    }
                    o = hit_it.sp.spawn_ray(wi, 0.5);
                }
                pdf
            },
        );
        assert!(out.passed, "{}", out.report);
    }

    /// The pdf a light sample carries is the one MIS computes for the same point when BSDF
    /// sampling finds it: `Scene::light_pdf` at the hit reconstructed by tracing the
    /// sample's direction (triangle lights), `Lights::pdf_environment` for the
    /// environment; and its radiance is what the hit emits. For random receivers at random
    /// shutter times, on a static quad, a sphere, a rigidly moving two-sided quad (motion
    /// keys), a deforming quad whose area changes over the shutter (mesh keys), and the
    /// environment, on both backends.
    #[test]
    fn light_sample_pdf_matches_the_pdf_of_reaching_its_point() {
        use crate::accel::bvh::BvhAccel;
        use crate::light::LightPoint;
        let dir = tempfile::tempdir().unwrap();
        // Key 1 is key 0 moved, tilted and stretched (area × 2.4 at the end): a
        // parallelogram at every time, so both triangles always have the same area.
        std::fs::write(
            dir.path().join("d0.obj"),
            "v -0.4 0.2 -2\nv 0.4 0.2 -2\nv 0.4 1.0 -2\nv -0.4 1.0 -2\nf 1 2 3\nf 1 3 4\n",
        )
        .unwrap();
        std::fs::write(
            dir.path().join("d1.obj"),
            "v -0.6 0.0 -1.6\nv 0.6 0.0 -1.8\nv 0.8 1.2 -2.2\nv -0.4 1.2 -2.0\nf 1 2 3\nf 1 3 4\n",
        )
        .unwrap();
        let scene = load_scene_str(
            r#"
            version = 1
            [camera]
            look_from = [0, 0, 5]
            look_at = [0, 0, 0]
            [environment]
            radiance = [0.3, 0.2, 0.1]
            [[shapes]]
            type = "quad"
            corners = [[-1, 2, 1], [1, 2, 1], [1, 2, -1], [-1, 2, -1]]
            flip_normals = true
            emission = [5, 5, 5]
            [[shapes]]
            type = "sphere"
            center = [2, 0.5, 0]
            radius = 0.5
            subdivisions = 1
            emission = [2, 1, 1]
            [[shapes]]
            type = "quad"
            corners = [[-0.3, -0.3, 0], [0.3, -0.3, 0], [0.3, 0.3, 0], [-0.3, 0.3, 0]]
            two_sided = true
            emission = [1, 3, 1]
            motion = [
              { translate = [-2, 0.5, 0], rotate = [0, 1, 0, 0] },
              { translate = [-2, 1, 0.5], rotate = [0, 1, 0, 60] },
            ]
            [[shapes]]
            type = "mesh"
            keys = ["d0.obj", "d1.obj"]
            emission = [1, 1, 4]
            "#,
            &dir.path().join("lights.toml"),
        )
        .unwrap();
        assert_eq!(scene.lights.triangle_count(), 2 + 80 + 2 + 2);
        assert!(scene.geometry.meshes.iter().any(|m| m.is_deforming()));
        assert!(scene.geometry.instances.iter().any(|i| i.is_moving()));
        let device = Device::new("").unwrap();
        let embree =
            EmbreeAccel::build(&device, &scene.geometry, &BuildOptions::default()).unwrap();
        let bvh = BvhAccel::build(&scene.geometry);
        type Intersect<'a> = &'a dyn Fn(&Ray) -> Option<crate::geometry::Hit>;
        let accels: [(&str, Intersect); 2] = [
            ("embree", &|r| embree.intersect(r, f32::INFINITY)),
            ("bvh", &|r| bvh.intersect(r, f32::INFINITY)),
        ];
        let mut u = crate::testing::Uniform(7);
        // Samples checked per light (by its mesh; u32::MAX: the environment).
        let mut checked = std::collections::BTreeMap::<u32, usize>::new();
        let mut worst = 0.0f64;
        for _ in 0..200 {
            let n = crate::math::sample_uniform_sphere(Vec2::new(u.next(), u.next()));
            let sp = SurfacePoint {
                p: Vec3::new(
                    2.0 * u.next() - 1.0,
                    1.5 * u.next() - 0.5,
                    2.0 * u.next() - 1.0,
                ),
                p_error: Vec3::ZERO,
                n,
            };
            let it = Interaction {
                sp,
                ns: n,
                time: u.next(),
                uv: Vec2::ZERO,
                dpdu: Vec3::ZERO,
                dpdv: Vec3::ZERO,
                uv_footprint: 0.0,
                mesh: u32::MAX,
                prim: 0,
            };
            for _ in 0..16 {
                let ul = Vec2::new(u.next(), u.next());
                let Some(ls) = scene.lights.sample(&scene.geometry, &it, n, ul) else {
                    continue;
                };
                // (backend, pdf of reaching the point, its radiance, its light).
                let mut reached = Vec::new();
                match ls.point {
                    LightPoint::Infinite => reached.push((
                        "environment",
                        scene.lights.pdf_environment(&sp, ls.wi),
                        scene.lights.environment_radiance(ls.wi),
                        u32::MAX,
                    )),
                    LightPoint::Surface(p) => {
                        let dist = (p.p - sp.p).length();
                        for (name, intersect) in &accels {
                            // Past whatever lies between (another light), to the point.
                            let mut ray = Ray::new(sp.p, ls.wi, it.time);
                            let h = loop {
                                let hit = intersect(&ray).unwrap_or_else(|| {
                                    panic!("{name}: the ray to {:?} hits nothing", p.p)
                                });
                                let h = scene.interaction(&ray, &hit);
                                if (h.sp.p - p.p).length() <= 1e-4 * dist {
                                    break h;
                                }
                                ray = h.sp.spawn_ray(ls.wi, it.time);
                            };
                            let pdf = scene.light_pdf(&sp, &h);
                            reached.push((*name, pdf, scene.emitted(&h, -ls.wi), h.mesh));
                        }
                    }
                }
                for (name, expected, le, light) in reached {
                    let rel = ((ls.pdf - expected) / expected).abs() as f64;
                    worst = worst.max(rel);
                    assert!(
                        rel <= 1e-4,
                        "{name}: light {light} at time {}: sampled pdf {} vs {expected} \
                         (relative {rel:.2e})",
                        it.time,
                        ls.pdf
                    );
                    assert_eq!(ls.le, le, "{name}: light {light}");
                    *checked.entry(light).or_default() += 1;
                }
            }
        }
        eprintln!("checked {checked:?}, worst relative difference {worst:.2e}");
        // Every light was sampled (and so checked) many times.
        assert_eq!(checked.len(), 5, "{checked:?}");
        assert!(checked.values().all(|&n| n >= 50), "{checked:?}");
    }
}
