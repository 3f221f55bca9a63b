//! Differential tests of the backends: Embree, the Rust BVH and brute force must agree on
//! the closest primitive (ties allowed: a different primitive at the same distance) and on
//! `t`, and occlusion must agree with closest hit, on random rays at random times.

use crate::common;

use glam::{Quat, Vec3};
use renderer::accel::brute::BruteForce;
use renderer::accel::bvh::BvhAccel;
use renderer::accel::embree::{Device, EmbreeAccel};
use renderer::accel::{Accel, BuildOptions, Prototype, RayBatch, SceneGeometry};
use renderer::geometry::{Hit, Ray, TriangleMesh};
use renderer::motion::{Instance, Trs};
use renderer::sampler::{PixelSampler, SamplerKind};
use std::path::Path;

/// Tolerance on t between backends, in ulps of the coordinates involved: Embree and our
/// watertight test compute t by different formulas, each within a few ulps of the exact
/// hit point, so |Δt|·|d| is bounded by a few ulps of max(|o|, |p_hit|) (instances add
/// the rounding of their interpolated transforms).
const ULPS: f32 = 32.0;

/// Rigidly moving instances: Embree and we interpolate the transform (slerp) and invert it
/// with different float formulas; they agree to ~1e-5 relative.
const ULPS_MOVING_INSTANCE: f32 = 512.0;

fn t_tolerance(ray: &Ray, t: f32, moving_instance: bool) -> f32 {
    let scale = ray.o.abs().max_element().max(ray.at(t).abs().max_element());
    let ulps = if moving_instance {
        ULPS_MOVING_INSTANCE
    } else {
        ULPS
    };
    ulps * f32::EPSILON * scale / ray.d.length()
}

struct Rng(PixelSampler);
impl Rng {
    fn new(seed: u64) -> Rng {
        Rng(PixelSampler::new(
            SamplerKind::Independent,
            seed,
            (0, 0),
            0,
            1,
        ))
    }
    fn f(&mut self) -> f32 {
        self.0.next_1d()
    }
    fn v(&mut self) -> Vec3 {
        Vec3::new(self.f(), self.f(), self.f())
    }
}

fn soup(n: usize, scale: f32, offset: Vec3, size: f32, seed: u64) -> TriangleMesh {
    let mut r = Rng::new(seed);
    let mut v = Vec::new();
    for _ in 0..n {
        let c = (r.v() * 2.0 - 1.0) * scale + offset;
        for _ in 0..3 {
            v.push(c + (r.v() - 0.5) * size);
        }
    }
    TriangleMesh {
        indices: (0..n as u32)
            .map(|i| [3 * i, 3 * i + 1, 3 * i + 2])
            .collect(),
        keys: vec![v],
        time_range: (0.0, 1.0),
        alpha: None,
    }
}

/// Rays from around the scene towards random points in it, at random times in [-0.2, 1.2]
/// (outside the shutter: clamped), half with a finite t_max.
fn rays(n: usize, center: Vec3, radius: f32, seed: u64) -> Vec<(Ray, f32)> {
    let mut r = Rng::new(seed);
    (0..n)
        .map(|_| {
            let o = center + (r.v() * 2.0 - 1.0) * radius * 1.5;
            let target = center + (r.v() * 2.0 - 1.0) * radius;
            let d = target - o;
            let t_max = if r.f() < 0.5 {
                f32::INFINITY
            } else {
                r.f() * 2.0
            };
            (Ray::new(o, d, r.f() * 1.4 - 0.2), t_max)
        })
        .collect()
}

/// |cos| between the ray and the hit triangle's world-space plane normal: rounding errors of t and the barycentrics grow as 1/|cos| at grazing angles.
fn grazing_cos(g: &SceneGeometry, ray: &Ray, h: &Hit) -> f32 {
    let mut tri = g.meshes[h.mesh as usize].triangle_at(h.prim, ray.clamped_time());
    if let Some(i) = h.instance {
        let m = g.instances[i as usize]
            .transform_at(ray.clamped_time())
            .matrix();
        tri = tri.map(|p| m.transform_point3(p));
    }
    let [p0, p1, p2] = tri;
    let n = (p1 - p0).cross(p2 - p0).normalize_or_zero();
    n.dot(ray.d.normalize()).abs().max(1e-3)
}

fn same_hit(g: &SceneGeometry, ray: &Ray, a: &Option<Hit>, b: &Option<Hit>) -> Result<(), String> {
    match (a, b) {
        (None, None) => Ok(()),
        (Some(x), Some(y)) => {
            let cos = grazing_cos(g, ray, x);
            let tol = t_tolerance(
                ray,
                x.t.max(y.t),
                x.instance.is_some() || y.instance.is_some(),
            ) / cos;
            if (x.t - y.t).abs() > tol {
                return Err(format!("t differs: {x:?} vs {y:?}"));
            }
            // Same primitive, or a tie (a different one at the same distance).
            if (x.mesh, x.prim, x.instance) == (y.mesh, y.prim, y.instance) {
                let bar = (x.b1 - y.b1).abs().max((x.b2 - y.b2).abs());
                if bar > 1e-4 / cos {
                    return Err(format!("barycentrics differ: {x:?} vs {y:?}"));
                }
            }
            Ok(())
        }
        _ => Err(format!("hit vs miss: {a:?} vs {b:?}")),
    }
}

/// Runs all comparisons; returns (rays, hits, grazing disagreements).
/// How close to an edge (in barycentrics) a hit must be for two watertight tests to
/// disagree on it: 1e-3, or the rounding of the coordinates relative to the triangle's
/// smallest altitude where that is larger. Far from the origin (1e5 with 0.3-wide
/// triangles) one ulp of a coordinate is 4 % of the triangle, and Embree's AVX2 kernels
/// (non-robust mode) resolve barycentrics only to a few such ulps.
fn edge_tolerance(g: &SceneGeometry, ray: &Ray, h: &Hit) -> f32 {
    let [a, b, c] = g.world_triangle(h.mesh, h.instance, h.prim, ray.clamped_time());
    let magnitude = [a, b, c, ray.o]
        .iter()
        .map(|p| p.abs().max_element())
        .fold(0.0f32, f32::max);
    let double_area = (b - a).cross(c - a).length();
    let longest = (b - a).length().max((c - b).length()).max((a - c).length());
    let altitude = double_area / longest.max(f32::MIN_POSITIVE);
    (4.0 * f32::EPSILON * magnitude / altitude.max(f32::MIN_POSITIVE)).max(1e-3)
}

fn compare(g: &SceneGeometry, rays: &[(Ray, f32)], brute_every: usize) -> (usize, usize) {
    let embree =
        EmbreeAccel::build(&Device::new("").unwrap(), g, &BuildOptions::default()).unwrap();
    let bvh = BvhAccel::build(g);
    let brute = BruteForce::new(g);
    let mut hits = 0;
    // Rays that graze an edge may legitimately hit in one watertight test and miss in the
    // other (different, each watertight, edge rules); count them, and bound them.
    let mut edge_cases = 0;
    for (i, (ray, t_max)) in rays.iter().enumerate() {
        let (e, b) = (embree.intersect(ray, *t_max), bvh.intersect(ray, *t_max));
        assert_eq!(
            embree.occluded(ray, *t_max),
            e.is_some(),
            "embree occlusion {ray:?}"
        );
        assert_eq!(
            bvh.occluded(ray, *t_max),
            b.is_some(),
            "bvh occlusion {ray:?}"
        );
        hits += e.is_some() as usize;
        if let Err(msg) = same_hit(g, ray, &e, &b) {
            // Two watertight tests may disagree only for rays through an edge (each is
            // watertight, with its own edge rule): the hit that the other misses must lie
            // on an edge of its triangle.
            let on_edge = |h: &Option<Hit>| {
                h.is_some_and(|h| {
                    h.b1.min(h.b2).min(1.0 - h.b1 - h.b2) < edge_tolerance(g, ray, &h)
                })
            };
            let nearer = match (&e, &b) {
                (Some(x), Some(y)) => {
                    if x.t < y.t {
                        &e
                    } else {
                        &b
                    }
                }
                (Some(_), None) => &e,
                _ => &b,
            };
            assert!(
                on_edge(nearer),
                "embree vs bvh, ray {i}: {msg}; brute force: {:?}",
                brute.intersect(ray, *t_max)
            );
            edge_cases += 1;
            assert!(
                edge_cases <= rays.len() / 100 + 2,
                "too many edge disagreements ({edge_cases}): {msg}"
            );
        }
        if i % brute_every == 0 {
            let r = brute.intersect(ray, *t_max);
            // The BVH and brute force use the same triangle test: they must agree exactly
            // on t (the primitive may differ only on ties).
            match (&b, &r) {
                (Some(x), Some(y)) => assert_eq!(x.t, y.t, "bvh vs brute, ray {i}: {x:?} {y:?}"),
                (x, y) => assert_eq!(
                    x.is_some(),
                    y.is_some(),
                    "bvh vs brute, ray {i}: {x:?} {y:?}"
                ),
            }
        }
    }
    assert!(
        hits > rays.len() / 10 && hits < rays.len() * 9 / 10,
        "{hits} hits of {}",
        rays.len()
    );
    (hits, edge_cases)
}

#[test]
fn random_triangle_soups() {
    let g = SceneGeometry {
        meshes: vec![
            soup(3000, 1.0, Vec3::ZERO, 0.3, 1),
            soup(500, 1.0, Vec3::ZERO, 0.05, 2),
        ],
        ..Default::default()
    };
    compare(&g, &rays(100_000, Vec3::ZERO, 1.0, 3), 50);
}

/// Alpha cut-outs: a constant half coverage on one soup, a checkerboard coverage texture
/// (bilinear, so fractional near cell edges) on another, an instanced and a moving copy:
/// Embree's filter callbacks, the BVH's traversal test and brute force keep and drop the
/// same hits (the decision is a hash of the world ray, the mesh and the triangle, so it is
/// the same whichever backend, instance space or packet asks).
#[test]
fn alpha_cut_outs_agree_between_backends() {
    use renderer::alpha::AlphaMask;
    use renderer::texture::{Channel, Param, Texture, TextureParam, Wrap};
    use std::sync::Arc;
    let checker: Vec<u8> = (0..64)
        .map(|i| if (i % 8 + i / 8) % 2 == 0 { 255 } else { 0 })
        .collect();
    let tex = Param::Texture(TextureParam {
        texture: Arc::new(Texture::from_u8(8, 8, 1, checker)),
        channel: Channel::R,
        scale: 1.0,
        wrap: Wrap::Repeat,
        srgb: false,
        max: 1.0,
    });
    let with_alpha = |mut m: TriangleMesh, id: u32, alpha: Param<f32>| {
        // Per-vertex uvs spread over several checker periods.
        let uvs: Vec<glam::Vec2> = m.keys[0]
            .iter()
            .map(|p| glam::Vec2::new(p.x * 3.0, p.z * 3.0))
            .collect();
        m.alpha = Some(Arc::new(AlphaMask::new(id, &m.indices, Some(&uvs), alpha)));
        m
    };
    let mut moving = with_alpha(soup(600, 1.0, Vec3::ZERO, 0.2, 33), 3, Param::Constant(0.3));
    let step: Vec<Vec3> = moving.keys[0]
        .iter()
        .map(|p| *p + Vec3::new(0.1, 0.0, 0.0))
        .collect();
    moving.keys.push(step);
    let g = SceneGeometry {
        meshes: vec![
            with_alpha(
                soup(1500, 1.0, Vec3::ZERO, 0.3, 30),
                0,
                Param::Constant(0.5),
            ),
            with_alpha(soup(1500, 1.0, Vec3::ZERO, 0.3, 31), 1, tex.clone()),
            // Small, sparse triangles: the Rust BVH can disagree with brute force by an
            // ulp of t on near-ties between intersecting triangles inside an instance
            // (with or without alpha: a traversal matter, reported, not this test's).
            with_alpha(soup(200, 0.5, Vec3::ZERO, 0.1, 32), 2, tex),
            moving,
        ],
        prototypes: vec![Prototype { meshes: vec![2] }],
        instances: vec![Instance {
            prototype: 0,
            keys: vec![Trs {
                translation: Vec3::new(0.2, 0.1, 0.0),
                ..Trs::IDENTITY
            }],
        }],
    };
    let rays = rays(40_000, Vec3::ZERO, 1.0, 34);
    compare(&g, &rays, 20);
    // The cut-outs do cut: without them, more rays hit.
    let mut opaque = g.clone();
    opaque.meshes.iter_mut().for_each(|m| m.alpha = None);
    let count = |g: &SceneGeometry| {
        let e = EmbreeAccel::build(&Device::new("").unwrap(), g, &BuildOptions::default()).unwrap();
        rays.iter().filter(|(r, t)| e.occluded(r, *t)).count()
    };
    let (cut, solid) = (count(&g), count(&opaque));
    assert!(
        cut < solid * 95 / 100,
        "{cut} occluded with alpha, {solid} without"
    );
    // Packets (the wavefront engine's queries) agree with single rays.
    let embree =
        EmbreeAccel::build(&Device::new("").unwrap(), &g, &BuildOptions::default()).unwrap();
    let mut hits = vec![None; rays.len()];
    let mut occ = vec![false; rays.len()];
    let batch: RayBatch = rays.iter().copied().collect();
    embree.intersect_batch(&batch, &mut hits);
    embree.occluded_batch(&batch, &mut occ);
    for (i, (r, t)) in rays.iter().enumerate() {
        let single = embree.intersect(r, *t);
        assert_eq!(
            hits[i].map(|h| (h.mesh, h.prim)),
            single.map(|h| (h.mesh, h.prim)),
            "ray {i}"
        );
        assert_eq!(occ[i], embree.occluded(r, *t), "ray {i}");
    }
}

#[test]
fn huge_and_tiny_coordinates() {
    // Triangles stay a few ulps of their coordinates wide (smaller ones are not
    // representable: their vertices collapse).
    for (scale, offset) in [
        (1e-4f32, Vec3::ZERO),
        (1e5, Vec3::ZERO),
        (1.0, Vec3::splat(1e5)),
        (0.5, Vec3::new(-3e4, 1e4, 5e3)),
    ] {
        let g = SceneGeometry {
            meshes: vec![soup(1000, scale, offset, 0.3 * scale, 4)],
            ..Default::default()
        };
        compare(&g, &rays(20_000, offset, scale, 5), 20);
    }
}

/// Rays along the axes (direction components exactly 0) and through axis-aligned
/// triangles: obvhs mishandles zero components unless the backend nudges them.
#[test]
fn axis_aligned_rays_and_triangles() {
    let mut r = Rng::new(21);
    let mut m = soup(800, 1.0, Vec3::ZERO, 0.3, 22);
    // Flatten every other triangle onto an axis plane.
    for t in (0..m.indices.len()).step_by(2) {
        let axis = t % 3;
        let c = m.keys[0][m.indices[t][0] as usize][axis];
        for &i in &m.indices[t] {
            m.keys[0][i as usize][axis] = c;
        }
    }
    let g = SceneGeometry {
        meshes: vec![m],
        ..Default::default()
    };
    let axes = [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z];
    let rays: Vec<(Ray, f32)> = (0..30_000)
        .map(|i| {
            let d = axes[i % 6] * (0.5 + r.f());
            let o = (r.v() * 2.0 - 1.0) - d.normalize() * 1.5;
            (Ray::new(o, d, 0.5), f32::INFINITY)
        })
        .collect();
    compare(&g, &rays, 10);
}

#[test]
fn degenerate_triangles_are_never_hit() {
    let mut m = soup(1000, 1.0, Vec3::ZERO, 0.3, 6);
    // Collapse every tenth triangle to a line or a point.
    for t in (0..m.indices.len()).step_by(10) {
        let [a, b, _] = m.indices[t];
        let k = &mut m.keys[0];
        let pa = k[a as usize];
        k[b as usize] = pa;
    }
    let g = SceneGeometry {
        meshes: vec![m],
        ..Default::default()
    };
    let bvh = BvhAccel::build(&g);
    for (ray, t_max) in rays(20_000, Vec3::ZERO, 1.0, 7) {
        if let Some(h) = bvh.intersect(&ray, t_max) {
            assert!(h.prim % 10 != 0, "degenerate triangle {} hit", h.prim);
        }
    }
    compare(&g, &rays(20_000, Vec3::ZERO, 1.0, 8), 20);
}

#[test]
fn moving_meshes_and_instances() {
    let mut deforming = soup(1500, 1.0, Vec3::ZERO, 0.3, 9);
    let mut r = Rng::new(10);
    let k1: Vec<Vec3> = deforming.keys[0]
        .iter()
        .map(|p| *p + (r.v() - 0.5) * 0.4)
        .collect();
    let k2: Vec<Vec3> = k1.iter().map(|p| *p + Vec3::new(0.3, 0.0, 0.0)).collect();
    deforming.keys.extend([k1, k2]);
    let mut partial = soup(300, 0.5, Vec3::ZERO, 0.3, 11);
    partial.time_range = (0.3, 0.7);
    let object = soup(400, 0.4, Vec3::ZERO, 0.2, 12);
    let spin = (0..4)
        .map(|k| Trs {
            scale: Vec3::splat(1.0 + 0.2 * k as f32),
            rotation: Quat::from_axis_angle(Vec3::new(0.3, 1.0, 0.2).normalize(), 0.9 * k as f32),
            translation: Vec3::new(0.2 * k as f32, 0.0, -0.1 * k as f32),
        })
        .collect();
    let g = SceneGeometry {
        meshes: vec![deforming, partial, object],
        prototypes: vec![Prototype { meshes: vec![2] }],
        instances: vec![Instance {
            prototype: 0,
            keys: spin,
        }],
    };
    compare(&g, &rays(100_000, Vec3::ZERO, 1.0, 13), 50);
}

/// The shared scenes, when present (never needed by the core tests).
#[test]
fn shared_scenes_when_present() {
    let shared = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/scenes");
    for (file, max_tris) in [
        ("bunny/bunny_res2.obj", usize::MAX),
        ("cornell-box/CornellBox-Sphere.obj", usize::MAX),
    ] {
        let path = shared.join(file);
        if !path.is_file() {
            eprintln!("skipping {}: not present", path.display());
            continue;
        }
        let obj = renderer::scene::obj::load(&path).unwrap();
        let meshes: Vec<TriangleMesh> = obj
            .groups
            .into_iter()
            .take(max_tris)
            .map(|g| TriangleMesh {
                indices: g.indices,
                keys: vec![g.positions],
                time_range: (0.0, 1.0),
                alpha: None,
            })
            .collect();
        let g = SceneGeometry {
            meshes,
            ..Default::default()
        };
        let b = g.bounds();
        let c = (b.min + b.max) * 0.5;
        let r = b.diagonal().length() * 0.5;
        compare(&g, &rays(100_000, c, r, 14), 500);
    }
}

/// The whole renderer on either backend: with the same seed, the images are the same up to
/// rare ties and float differences (a path that grazes an edge can go another way, and the
/// difference then propagates through that pixel's sample).
#[test]
fn renders_agree_between_backends() {
    use renderer::testing::ImageStats;
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes");
    for file in [
        "cornell-box/cornell-box-sphere.toml",
        "motion-rigid.toml",
        "killeroo-moving/killeroo-moving.toml",
        "killeroo-moving/killeroo-deforming.toml",
        "instancing.toml",
    ] {
        let mut s = renderer::scene::load_scene(&dir.join(file)).unwrap();
        s.set_resolution(32, 32);
        s.settings.spp = 16;
        s.settings.sampler = SamplerKind::Independent;
        let [fe, fb] = common::render_both(&s, common::EngineKind::Path);
        let (me, mb) = (fe.mean(), fb.mean());
        // Hit points differ in their last bits (the two triangle tests round differently),
        // so most pixels differ in their last bits too; a pixel whose path took another
        // turn at an edge differs by more.
        let n = me.len() as f64;
        let identical = me.iter().zip(&mb).filter(|(x, y)| x == y).count() as f64 / n;
        let near = common::fraction_within_1e4(&fe, &fb);
        eprintln!(
            "{file}: {:.1}% of pixels bit-identical, {:.1}% within 1e-4 relative",
            100.0 * identical,
            100.0 * near
        );
        assert!(near > 0.95, "{file}: only {:.1}% within 1e-4", 100.0 * near);
        let z = ImageStats::of(&fe).z_against(&ImageStats::of(&fb));
        assert!(z.abs() < 4.0, "{file}: z = {z}");
    }
}

/// The Rust BVH against brute force, hit for hit: for every ray the same closest hit (`t`
/// bit for bit) or the same miss, and an occlusion answer that agrees. Returns the hits
/// with their ray indices; `label` names the case in the messages.
fn assert_hit_for_hit(
    bvh: &BvhAccel,
    brute: &BruteForce,
    rays: &[(Ray, f32)],
    label: &str,
) -> Vec<(usize, Hit)> {
    let mut hits = Vec::new();
    for (i, (ray, t_max)) in rays.iter().enumerate() {
        let (b, r) = (bvh.intersect(ray, *t_max), brute.intersect(ray, *t_max));
        match (&b, &r) {
            (Some(x), Some(y)) => {
                assert_eq!(x.t, y.t, "{label}, ray {i} {ray:?}: {x:?} vs {y:?}");
                hits.push((i, *x));
            }
            _ => assert_eq!(b, r, "{label}, ray {i} {ray:?}"),
        }
        assert_eq!(
            bvh.occluded(ray, *t_max),
            r.is_some(),
            "{label}, occlusion, ray {i}"
        );
    }
    hits
}

/// A soup whose triangles move along random piecewise-linear paths through `keys` equally
/// spaced keys over `time_range`; each key moves every vertex of a triangle by the same
/// random step (up to `step` per axis) plus a small deformation.
fn deforming_soup(
    n: usize,
    keys: usize,
    step: f32,
    time_range: (f32, f32),
    seed: u64,
) -> TriangleMesh {
    let mut m = soup(n, 1.0, Vec3::ZERO, 0.2, seed);
    let mut r = Rng::new(seed + 1000);
    for _ in 1..keys {
        let prev = m.keys.last().unwrap().clone();
        let mut next = prev.clone();
        for t in 0..n {
            let d = (r.v() * 2.0 - 1.0) * step;
            for v in 0..3 {
                next[3 * t + v] = prev[3 * t + v] + d + (r.v() - 0.5) * 0.05;
            }
        }
        m.keys.push(next);
    }
    m.time_range = time_range;
    m
}

/// The motion BVH against brute force, hit for hit: both use the same triangle test on the
/// same interpolated triangle, so t must be bit-identical and the hit primitive the same
/// (up to ties at the same t). Deforming soups with 2, 3 and 9 keys (piecewise-linear
/// motion that bends at interior keys, which linear bounds over an interval spanning
/// them must still contain), some with time ranges inside the shutter, rays at random
/// times (including outside the ranges and the shutter).
#[test]
fn motion_bvh_matches_brute_force_hit_for_hit() {
    for (keys, step, seed) in [(2usize, 0.8f32, 31u64), (3, 0.5, 32), (9, 0.3, 33)] {
        let g = SceneGeometry {
            meshes: vec![
                deforming_soup(1500, keys, step, (0.0, 1.0), seed),
                deforming_soup(400, keys, step, (0.2, 0.65), seed + 10),
                // Time-limited but static.
                {
                    let mut s = soup(300, 1.0, Vec3::ZERO, 0.2, seed + 20);
                    s.time_range = (0.5, 0.9);
                    s
                },
            ],
            ..Default::default()
        };
        let bvh = BvhAccel::build(&g);
        let (_, _, depth, temporal) = bvh.motion_bvh().stats();
        eprintln!("{keys} keys: depth {depth}, {temporal} temporal splits");
        let brute = BruteForce::new(&g);
        let rays = rays(20_000, Vec3::ZERO, 1.0, seed + 30);
        let hits = assert_hit_for_hit(&bvh, &brute, &rays, &format!("{keys} keys"));
        // A mesh is never hit outside its time range.
        for (i, h) in &hits {
            assert!(g.meshes[h.mesh as usize].exists_at(rays[*i].0.clamped_time()));
        }
        let hits = hits.len();
        assert!(hits > rays.len() / 10, "{keys} keys: only {hits} hits");
        if keys > 2 {
            // Why: motion this large relative to the triangles makes time splits pay.
            assert!(temporal > 0, "{keys} keys: no temporal split");
        }
    }
}

/// Prototypes of several meshes (static, deforming and time-limited) shared by many
/// instances, fixed and moving, next to world-space triangles: the top level over
/// instances and the per-prototype BVHs answer as Embree and brute force, hit for hit
/// (mesh, triangle and instance).
#[test]
fn prototypes_shared_by_many_instances() {
    let mut r = Rng::new(51);
    let mut limited = soup(60, 0.3, Vec3::ZERO, 0.2, 52);
    limited.time_range = (0.2, 0.8);
    let mut g = SceneGeometry {
        meshes: vec![
            soup(200, 1.0, Vec3::ZERO, 0.3, 50),
            soup(80, 0.3, Vec3::ZERO, 0.15, 53),
            deforming_soup(50, 3, 0.1, (0.0, 1.0), 54),
            limited,
            soup(40, 0.2, Vec3::ZERO, 0.1, 55),
        ],
        prototypes: vec![
            Prototype {
                meshes: vec![1, 2, 3],
            },
            Prototype { meshes: vec![4] },
        ],
        ..Default::default()
    };
    for i in 0..300 {
        let at = |r: &mut Rng| Trs {
            scale: Vec3::splat(0.2 + 0.3 * r.f()),
            rotation: Quat::from_axis_angle((r.v() - 0.5).normalize(), 6.0 * r.f()),
            translation: (r.v() * 2.0 - 1.0) * 1.2,
        };
        let first = at(&mut r);
        let keys = if i % 3 == 0 {
            vec![first, at(&mut r)]
        } else {
            vec![first]
        };
        g.instances.push(Instance {
            prototype: (i % 2) as u32,
            keys,
        });
    }
    compare(&g, &rays(30_000, Vec3::ZERO, 1.2, 56), 20);
}

/// Deforming meshes reached through moving instances (object-space motion BVH).
#[test]
fn deforming_instanced_meshes_match_brute_force() {
    let spin = (0..3)
        .map(|k| Trs {
            scale: Vec3::ONE,
            rotation: Quat::from_rotation_y(0.7 * k as f32),
            translation: Vec3::new(0.3 * k as f32, 0.0, 0.0),
        })
        .collect();
    let g = SceneGeometry {
        meshes: vec![deforming_soup(600, 3, 0.4, (0.1, 0.9), 41)],
        prototypes: vec![Prototype { meshes: vec![0] }],
        instances: vec![Instance {
            prototype: 0,
            keys: spin,
        }],
    };
    compare(&g, &rays(30_000, Vec3::ZERO, 1.0, 42), 5);
}

/// Every construction choice of the motion BVH (temporal splits on and off, binary and
/// 4-wide nodes) against brute force, hit for hit, on one group mixing deforming (3 keys),
/// time-limited and static triangles (all in the one motion BVH when anything moves).
#[test]
fn motion_bvh_build_options_match_brute_force() {
    use renderer::accel::mbvh::MotionBuildOptions;
    let g = SceneGeometry {
        meshes: vec![
            deforming_soup(400, 3, 0.5, (0.0, 1.0), 61),
            deforming_soup(100, 2, 0.5, (0.3, 0.7), 62),
            soup(150, 1.0, Vec3::ZERO, 0.2, 63),
        ],
        ..Default::default()
    };
    let brute = BruteForce::new(&g);
    let rays = rays(4_000, Vec3::ZERO, 1.0, 64);
    for temporal_splits in [false, true] {
        for wide in [false, true] {
            let opts = MotionBuildOptions {
                temporal_splits,
                wide,
                ..MotionBuildOptions::default()
            };
            let bvh = BvhAccel::build_with(&g, opts);
            let (_, refs, _, temporal) = bvh.motion_bvh().stats();
            assert!(
                refs >= 650,
                "{opts:?}: {refs} references, static ones left out?"
            );
            assert_eq!(
                temporal > 0,
                temporal_splits,
                "{opts:?}: {temporal} temporal splits"
            );
            eprintln!("{opts:?}: {temporal} temporal splits");
            let hits = assert_hit_for_hit(&bvh, &brute, &rays, &format!("{opts:?}")).len();
            assert!(hits > rays.len() / 10, "{opts:?}: only {hits} hits");
        }
    }
}

/// Many rigid instances with keyframed transforms (1 to 4 keys, turning by up to 2.6 rad
/// per key about random axes, scaling, and crossing the scene through each other), found
/// through the top level's motion BVH (linear bounds over each node's time interval,
/// temporal splits), against brute force hit for hit at random times, with the top
/// level's linear bounds on and off (off: an obvhs BVH over whole-shutter boxes).
#[test]
fn keyframed_instances_match_brute_force_hit_for_hit() {
    use renderer::accel::mbvh::MotionBuildOptions;
    let mut r = Rng::new(71);
    let mut g = SceneGeometry {
        meshes: vec![
            soup(40, 0.15, Vec3::new(0.1, 0.0, 0.0), 0.12, 72),
            soup(100, 1.0, Vec3::ZERO, 0.1, 73),
        ],
        prototypes: vec![Prototype { meshes: vec![0] }],
        ..Default::default()
    };
    for i in 0..80 {
        let keys = 1 + i % 4;
        let axis = (r.v() - 0.5).normalize();
        // Half cross the scene left to right, half right to left, through each other.
        let side = if i % 8 < 4 { 1.0 } else { -1.0 };
        let start = Vec3::new(-1.2 * side, 0.0, 0.0) + (r.v() - 0.5) * 1.2;
        let path = Vec3::new(2.4 * side, 0.0, 0.0) + (r.v() - 0.5) * 0.6;
        let (angle, scale) = (2.6 * r.f(), 0.5 + r.f());
        g.instances.push(Instance {
            prototype: 0,
            keys: (0..keys)
                .map(|k| {
                    let w = k as f32 / (keys - 1).max(1) as f32;
                    Trs {
                        scale: Vec3::splat(scale + 0.3 * w),
                        rotation: Quat::from_axis_angle(axis, angle * k as f32),
                        translation: start + path * w,
                    }
                })
                .collect(),
        });
    }
    let brute = BruteForce::new(&g);
    let rays = rays(6_000, Vec3::ZERO, 1.3, 74);
    for top_linear_bounds in [true, false] {
        let opts = MotionBuildOptions {
            top_linear_bounds,
            ..MotionBuildOptions::default()
        };
        let bvh = BvhAccel::build_with(&g, opts);
        let top = bvh.top_motion_bvh().map(|t| t.stats());
        eprintln!("top linear bounds {top_linear_bounds}: (nodes, refs, depth, temporal) {top:?}");
        assert_eq!(top.is_some(), top_linear_bounds);
        if let Some((_, refs, _, temporal)) = top {
            assert!(refs >= 80, "{refs} instance references");
            // Why: motion this large relative to the instances makes time splits pay.
            assert!(temporal >= 3, "{temporal} temporal splits in the top level");
        }
        let label = format!("top linear bounds {top_linear_bounds}");
        let instance_hits = assert_hit_for_hit(&bvh, &brute, &rays, &label)
            .iter()
            .filter(|(_, h)| h.instance.is_some())
            .count();
        assert!(
            instance_hits > rays.len() / 10,
            "only {instance_hits} instance hits"
        );
    }
}

/// Fast movers: small triangles whose paths (9 keys) are long relative to their size, so
/// the builder splits time many times (counted from the tree, so the test cannot lose
/// them silently); binary and 4-wide trees against brute force, hit for hit.
#[test]
fn many_temporal_splits_match_brute_force_hit_for_hit() {
    use renderer::accel::mbvh::MotionBuildOptions;
    let mut movers = deforming_soup(1200, 9, 0.6, (0.0, 1.0), 81);
    // Shrink each triangle about its first vertex: size 0.04 against steps of 0.6.
    for key in &mut movers.keys {
        for t in key.chunks_mut(3) {
            let a = t[0];
            for p in t.iter_mut() {
                *p = a + (*p - a) * 0.2;
            }
        }
    }
    let g = SceneGeometry {
        meshes: vec![movers],
        ..Default::default()
    };
    let brute = BruteForce::new(&g);
    // Random rays, and as many aimed at a random triangle where it is at the ray's time
    // (the triangles are too small for random rays to hit often).
    let mut rays = rays(2_000, Vec3::ZERO, 1.5, 82);
    let mut r = Rng::new(83);
    for _ in 0..2_000 {
        let time = r.f();
        let prim = ((r.f() * 1200.0) as u32).min(1199);
        let [a, b, c] = g.meshes[0].triangle_at(prim, time);
        let o = (r.v() * 2.0 - 1.0) * 2.5;
        let d = (a + b + c) / 3.0 - o;
        rays.push((Ray::new(o, d, time), f32::INFINITY));
    }
    for wide in [false, true] {
        let opts = MotionBuildOptions {
            wide,
            ..MotionBuildOptions::default()
        };
        let bvh = BvhAccel::build_with(&g, opts);
        let (_, refs, depth, temporal) = bvh.motion_bvh().stats();
        eprintln!("wide {wide}: {refs} references, depth {depth}, {temporal} temporal splits");
        assert!(
            temporal >= 30,
            "wide {wide}: only {temporal} temporal splits"
        );
        let hits = assert_hit_for_hit(&bvh, &brute, &rays, &format!("wide {wide}")).len();
        assert!(hits > rays.len() / 3, "wide {wide}: only {hits} hits");
    }
}
