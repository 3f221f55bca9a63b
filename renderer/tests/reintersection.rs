//! Robust spawning: a ray spawned from a point on a triangle never hits that triangle
//! again, for random triangles (sizes 1e-3…1e2, any orientation, up to 1e5 from the
//! origin) and random directions on both sides; on every backend.

use glam::Vec3;
use renderer::accel::bvh::BvhAccel;
use renderer::accel::embree::{Device, EmbreeAccel};
use renderer::accel::{Accel, BuildOptions, SceneGeometry};
use renderer::geometry::{Hit, Ray, TriangleMesh};
use renderer::math::sample_uniform_sphere;
use renderer::sampler::{PixelSampler, SamplerKind};
use renderer::spawn::{gamma, SurfacePoint};

fn check<A: Accel>(name: &str, build: impl Fn(&SceneGeometry) -> A) {
    let mut r = PixelSampler::new(SamplerKind::Independent, 99, (0, 0), 0, 1);
    let mut self_hits = 0;
    let trials = 200;
    let dirs = 500;
    for trial in 0..trials {
        let scale = 10f32.powf(r.next_1d() * 5.0 - 3.0);
        let center = (Vec3::new(r.next_1d(), r.next_1d(), r.next_1d()) * 2.0 - 1.0)
            * 1e5
            * r.next_1d().powi(2);
        let mut tri: Vec<Vec3> = (0..3)
            .map(|_| center + sample_uniform_sphere(r.next_2d()) * scale * (0.1 + r.next_1d()))
            .collect();
        // Every fourth triangle lies in an axis plane through 0 (exactly representable:
        // its hit points have zero error across the plane, so nothing to offset by).
        if trial % 4 == 0 {
            let axis = (trial / 4) % 3;
            for v in &mut tri {
                v[axis] = 0.0;
            }
        }
        let g = SceneGeometry {
            meshes: vec![TriangleMesh {
                indices: vec![[0, 1, 2]],
                keys: vec![tri.clone()],
                time_range: (0.0, 1.0),
                alpha: None,
            }],
            ..Default::default()
        };
        let accel = build(&g);
        let n = (tri[1] - tri[0]).cross(tri[2] - tri[0]).normalize();
        for _ in 0..dirs {
            // A point from random barycentrics, with the error bound the scene computes.
            let (u, v) = (r.next_1d(), r.next_1d());
            let (b1, b2) = if u + v > 1.0 {
                (1.0 - u, 1.0 - v)
            } else {
                (u, v)
            };
            let b0 = 1.0 - b1 - b2;
            let p = b0 * tri[0] + b1 * tri[1] + b2 * tri[2];
            let p_error =
                gamma(7) * ((b0 * tri[0]).abs() + (b1 * tri[1]).abs() + (b2 * tri[2]).abs());
            let sp = SurfacePoint { p, p_error, n };
            // The backend does see the triangle: a ray from off the surface towards p hits
            // (for triangles resolved by f32 at their distance from the origin).
            let shortest = (0..3)
                .map(|k| (tri[k] - tri[(k + 1) % 3]).length())
                .fold(f32::INFINITY, f32::min);
            let area = 0.5 * (tri[1] - tri[0]).cross(tri[2] - tri[0]).length();
            let resolved = shortest > 1e-4 * p.abs().max_element()
                && area > 0.01 * shortest * shortest
                && b0.min(b1).min(b2) > 0.01;
            let above = p + n * scale;
            assert!(
                !resolved
                    || accel
                        .intersect(&Ray::new(above, p - above, 0.5), 2.0)
                        .is_some(),
                "{name}: trial {trial}: triangle not found"
            );
            let d = sample_uniform_sphere(r.next_2d());
            let ray: Ray = sp.spawn_ray(d, 0.5);
            let hit: Option<Hit> = accel.intersect(&ray, f32::INFINITY);
            if hit.is_some() {
                self_hits += 1;
                assert!(self_hits <= 0, "{name}: trial {trial}: spawned ray hit its own triangle: {ray:?} {hit:?} (scale {scale}, |p| {})", p.length());
            }
        }
    }
}

#[test]
fn spawned_rays_never_hit_their_own_triangle_embree() {
    let device = Device::new("").unwrap();
    check("embree", |g| {
        EmbreeAccel::build(&device, g, &BuildOptions::default()).unwrap()
    });
}

#[test]
fn spawned_rays_never_hit_their_own_triangle_bvh() {
    check("bvh", BvhAccel::build);
}
