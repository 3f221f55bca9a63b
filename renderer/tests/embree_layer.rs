//! The safe Embree layer: hits against hand computations, occlusion against closest hit,
//! motion blur (time steps and instances), bad input, and concurrent queries.

use glam::{Quat, Vec3};
use renderer::accel::embree::{Device, EmbreeAccel};
use renderer::accel::{Accel, BuildOptions, PacketWidth, Prototype, RayBatch, SceneGeometry};
use renderer::geometry::{Ray, TriangleMesh};
use renderer::motion::{Instance, Trs};
use renderer::sampler::{PixelSampler, SamplerKind};

fn mesh(keys: Vec<Vec<Vec3>>, indices: Vec<[u32; 3]>) -> TriangleMesh {
    TriangleMesh {
        indices,
        keys,
        time_range: (0.0, 1.0),
        alpha: None,
    }
}

fn build(g: &SceneGeometry) -> EmbreeAccel {
    EmbreeAccel::build(&Device::new("").unwrap(), g, &BuildOptions::default()).unwrap()
}

fn unit_triangle() -> Vec<Vec3> {
    vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
    ]
}

#[test]
fn single_triangle_hit_matches_hand_computation() {
    let g = SceneGeometry {
        meshes: vec![mesh(vec![unit_triangle()], vec![[0, 1, 2]])],
        ..Default::default()
    };
    let a = build(&g);
    // From (0.25, 0.5, 2) straight down: t = 2 (|d| = 1), b1 = x = 0.25, b2 = y = 0.5.
    let ray = Ray::new(Vec3::new(0.25, 0.5, 2.0), Vec3::new(0.0, 0.0, -1.0), 0.0);
    let hit = a.intersect(&ray, f32::INFINITY).expect("hit");
    assert_eq!((hit.mesh, hit.prim, hit.instance), (0, 0, None));
    assert!((hit.t - 2.0).abs() < 1e-6);
    assert!((hit.b1 - 0.25).abs() < 1e-6 && (hit.b2 - 0.5).abs() < 1e-6);
    // t is in units of |d|.
    let ray2 = Ray::new(ray.o, ray.d * 4.0, 0.0);
    assert!((a.intersect(&ray2, f32::INFINITY).unwrap().t - 0.5).abs() < 1e-6);
    // Back faces are hit too (no culling).
    let up = Ray::new(Vec3::new(0.25, 0.5, -2.0), Vec3::Z, 0.0);
    assert!(a.intersect(&up, f32::INFINITY).is_some());
    // Misses: beside the triangle, beyond t_max, pointing away.
    assert!(a
        .intersect(
            &Ray::new(Vec3::new(0.8, 0.8, 2.0), -Vec3::Z, 0.0),
            f32::INFINITY
        )
        .is_none());
    assert!(a.intersect(&ray, 1.9).is_none());
    assert!(!a.occluded(&ray, 1.9));
    assert!(a.occluded(&ray, 2.1));
    assert!(a
        .intersect(&Ray::new(ray.o, Vec3::Z, 0.0), f32::INFINITY)
        .is_none());
}

fn soup(n: usize, seed: u64) -> SceneGeometry {
    let mut s = PixelSampler::new(SamplerKind::Independent, seed, (0, 0), 0, 1);
    let mut v = Vec::new();
    for _ in 0..n {
        let c = Vec3::new(s.next_1d(), s.next_1d(), s.next_1d()) * 10.0 - 5.0;
        for _ in 0..3 {
            v.push(c + Vec3::new(s.next_1d(), s.next_1d(), s.next_1d()) - 0.5);
        }
    }
    let indices = (0..n as u32)
        .map(|i| [3 * i, 3 * i + 1, 3 * i + 2])
        .collect();
    SceneGeometry {
        meshes: vec![mesh(vec![v], indices)],
        ..Default::default()
    }
}

fn random_rays(n: usize, seed: u64) -> Vec<(Ray, f32)> {
    let mut s = PixelSampler::new(SamplerKind::Independent, seed, (1, 1), 0, 1);
    (0..n)
        .map(|_| {
            let o = Vec3::new(s.next_1d(), s.next_1d(), s.next_1d()) * 14.0 - 7.0;
            let d = renderer::math::sample_uniform_sphere(s.next_2d());
            let t_max = if s.next_1d() < 0.5 {
                f32::INFINITY
            } else {
                s.next_1d() * 10.0
            };
            (Ray::new(o, d, s.next_1d()), t_max)
        })
        .collect()
}

#[test]
fn occlusion_agrees_with_closest_hit() {
    let a = build(&soup(3000, 3));
    let mut hits = 0;
    for (ray, t_max) in random_rays(10_000, 4) {
        let hit = a.intersect(&ray, t_max);
        assert_eq!(a.occluded(&ray, t_max), hit.is_some(), "{ray:?} {t_max}");
        hits += hit.is_some() as u32;
    }
    // The test means something only if both outcomes occur often.
    assert!(hits > 1000 && hits < 9000, "{hits} hits");
}

#[test]
fn moving_triangle_follows_its_time_steps() {
    let t0 = unit_triangle();
    let t1: Vec<Vec3> = t0.iter().map(|p| *p + Vec3::new(2.0, 0.0, 0.0)).collect();
    let a = build(&SceneGeometry {
        meshes: vec![mesh(vec![t0, t1], vec![[0, 1, 2]])],
        ..Default::default()
    });
    let ray = Ray::new(Vec3::new(0.25, 0.25, 1.0), -Vec3::Z, 0.0);
    assert!(a.intersect(&ray, f32::INFINITY).is_some());
    assert!(a
        .intersect(&Ray { time: 1.0, ..ray }, f32::INFINITY)
        .is_none());
    // At t = 0.5 the triangle is shifted by 1: x = 1.25 hits at b1 = 0.25.
    let mid = Ray::new(Vec3::new(1.25, 0.25, 1.0), -Vec3::Z, 0.5);
    let h = a.intersect(&mid, f32::INFINITY).expect("hit at t = 0.5");
    assert!(
        (h.b1 - 0.25).abs() < 1e-5 && (h.b2 - 0.25).abs() < 1e-5,
        "{h:?}"
    );
    // Times outside [0, 1] are clamped.
    assert!(a
        .intersect(&Ray { time: -3.0, ..ray }, f32::INFINITY)
        .is_some());
    assert!(a
        .intersect(&Ray { time: 7.0, ..ray }, f32::INFINITY)
        .is_none());
    assert!(a
        .intersect(
            &Ray {
                time: 7.0,
                o: Vec3::new(2.25, 0.25, 1.0),
                ..ray
            },
            f32::INFINITY
        )
        .is_some());
}

#[test]
fn rotating_instance_rotates_as_a_rotation() {
    // A bar along +x from 1 to 2, spinning a half turn about z over the shutter.
    let bar = vec![
        Vec3::new(1.0, -0.05, 0.0),
        Vec3::new(2.0, -0.05, 0.0),
        Vec3::new(2.0, 0.05, 0.0),
        Vec3::new(1.0, 0.05, 0.0),
    ];
    let keys = (0..3)
        .map(|k| Trs {
            rotation: Quat::from_rotation_z(std::f32::consts::FRAC_PI_2 * k as f32),
            ..Trs::IDENTITY
        })
        .collect();
    let g = SceneGeometry {
        meshes: vec![mesh(vec![bar], vec![[0, 1, 2], [0, 2, 3]])],
        prototypes: vec![Prototype { meshes: vec![0] }],
        instances: vec![Instance { prototype: 0, keys }],
    };
    let a = build(&g);
    for i in 0..=16 {
        let time = i as f32 / 16.0;
        let angle = std::f32::consts::PI * time;
        // The bar's midpoint at radius 1.5 is where a rotation (not a blended matrix,
        // which would shrink it to radius ~1.06 at 45°) puts it.
        let p = Vec3::new(angle.cos(), angle.sin(), 0.0) * 1.5;
        let hit = a.intersect(&Ray::new(p + Vec3::Z, -Vec3::Z, time), f32::INFINITY);
        let h = hit.unwrap_or_else(|| panic!("no hit at time {time}"));
        assert_eq!((h.mesh, h.instance), (0, Some(0)));
        // Just outside the rotated bar's end: a miss.
        let q = Vec3::new(angle.cos(), angle.sin(), 0.0) * 2.05;
        assert!(
            a.intersect(&Ray::new(q + Vec3::Z, -Vec3::Z, time), f32::INFINITY)
                .is_none(),
            "time {time}"
        );
    }
}

#[test]
fn bad_input_gives_errors_or_misses() {
    let device = Device::new("").unwrap();
    // Out-of-range index: refused before Embree sees it.
    let bad = SceneGeometry {
        meshes: vec![mesh(vec![unit_triangle()], vec![[0, 1, 7]])],
        ..Default::default()
    };
    let e = EmbreeAccel::build(&device, &bad, &BuildOptions::default())
        .err()
        .expect("error");
    assert!(e.to_string().contains("out of range"), "{e}");
    // Keys of different lengths.
    let bad = SceneGeometry {
        meshes: vec![mesh(
            vec![unit_triangle(), vec![Vec3::ZERO]],
            vec![[0, 1, 2]],
        )],
        ..Default::default()
    };
    assert!(EmbreeAccel::build(&device, &bad, &BuildOptions::default()).is_err());
    // NaN vertices: Embree skips the triangle.
    let nan = vec![Vec3::new(f32::NAN, 0.0, 0.0), Vec3::X, Vec3::Y];
    let a = build(&SceneGeometry {
        meshes: vec![mesh(vec![nan], vec![[0, 1, 2]])],
        ..Default::default()
    });
    assert!(a
        .intersect(
            &Ray::new(Vec3::new(0.2, 0.2, 1.0), -Vec3::Z, 0.0),
            f32::INFINITY
        )
        .is_none());
    // Zero triangles, and an empty scene.
    let a = build(&SceneGeometry {
        meshes: vec![mesh(vec![vec![]], vec![])],
        ..Default::default()
    });
    assert!(a
        .intersect(&Ray::new(Vec3::ZERO, Vec3::Z, 0.0), f32::INFINITY)
        .is_none());
    let a = build(&SceneGeometry::default());
    assert!(!a.occluded(&Ray::new(Vec3::ZERO, Vec3::Z, 0.0), f32::INFINITY));
    // NaN / infinite / zero rays miss.
    let a = build(&soup(10, 1));
    for ray in [
        Ray::new(Vec3::NAN, Vec3::Z, 0.0),
        Ray::new(Vec3::ZERO, Vec3::new(f32::INFINITY, 0.0, 0.0), 0.0),
        Ray::new(Vec3::ZERO, Vec3::ZERO, 0.0),
        Ray::new(Vec3::ZERO, Vec3::Z, f32::NAN),
    ] {
        if ray.is_valid() {
            // A NaN time is traced as time 0.
            assert_eq!(
                a.intersect(&ray, f32::INFINITY),
                a.intersect(&Ray { time: 0.0, ..ray }, f32::INFINITY)
            );
        } else {
            assert!(a.intersect(&ray, f32::INFINITY).is_none() && !a.occluded(&ray, f32::INFINITY));
        }
        assert!(a.intersect(&ray, f32::NAN).is_none() && !a.occluded(&ray, -1.0));
    }
}

#[test]
fn many_threads_see_what_one_thread_sees() {
    use rayon::prelude::*;
    let a = build(&soup(2000, 8));
    let rays = random_rays(20_000, 9);
    let serial: Vec<_> = rays.iter().map(|(r, t)| a.intersect(r, *t)).collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(4)
        .build()
        .unwrap();
    let parallel: Vec<_> =
        pool.install(|| rays.par_iter().map(|(r, t)| a.intersect(r, *t)).collect());
    assert_eq!(serial, parallel);
}

#[test]
fn geometry_exists_only_in_its_time_range() {
    // Static and moving meshes alike (Embree itself honours a time range only for
    // geometry with time steps; the layer gives a static one two equal steps).
    for steps in [1usize, 2, 3] {
        let mut m = mesh(vec![unit_triangle(); steps], vec![[0, 1, 2]]);
        m.time_range = (0.25, 0.5);
        let a = build(&SceneGeometry {
            meshes: vec![m],
            ..Default::default()
        });
        for (t, expect) in [
            (0.0f32, false),
            (0.24, false),
            (0.26, true),
            (0.4, true),
            (0.51, false),
            (1.0, false),
        ] {
            let hit = a
                .intersect(
                    &Ray::new(Vec3::new(0.2, 0.2, 1.0), -Vec3::Z, t),
                    f32::INFINITY,
                )
                .is_some();
            assert_eq!(hit, expect, "{steps} steps, time {t}");
        }
    }
}

/// Errors Embree itself reports (through the error callback) come back as `Err` with
/// Embree's code and message, not as an abort.
#[test]
fn embree_errors_surface_as_errors() {
    let mut m = mesh(vec![unit_triangle(), unit_triangle()], vec![[0, 1, 2]]);
    m.time_range = (0.7, 0.3);
    let r = EmbreeAccel::build(
        &Device::new("").unwrap(),
        &SceneGeometry {
            meshes: vec![m],
            ..Default::default()
        },
        &BuildOptions::default(),
    );
    let e = r.err().expect("an inverted time range is an Embree error");
    assert!(e.code.starts_with("RTC_ERROR"), "{e}");
    assert!(!e.message.is_empty(), "{e}");
}

#[test]
fn packet_queries_answer_as_single_queries() {
    for packets in [
        PacketWidth::Sixteen,
        PacketWidth::Eight,
        PacketWidth::Single,
    ] {
        packet_queries_of_width_answer_as_single_queries(packets);
    }
}

#[test]
fn auto_packets_are_the_native_width() {
    let device = Device::new("").unwrap();
    let width = device.resolve_packets(PacketWidth::Auto);
    assert_ne!(width, PacketWidth::Auto);
    // On x86-64 (Debian's Embree has SSE2 to AVX-512 kernels), packets are native 16-wide
    // where the CPU has AVX-512's SKX subset, 8-wide with AVX or AVX2, and Ember traces
    // single rays below that (Embree's 4-wide SSE packets are not used).
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::is_x86_feature_detected as has;
        let expected = if has!("avx512f")
            && has!("avx512cd")
            && has!("avx512dq")
            && has!("avx512bw")
            && has!("avx512vl")
        {
            PacketWidth::Sixteen
        } else if has!("avx") {
            PacketWidth::Eight
        } else {
            PacketWidth::Single
        };
        assert_eq!(width, expected);
    }
}

fn packet_queries_of_width_answer_as_single_queries(packets: PacketWidth) {
    // A rigidly moving instance as well as world-space triangles, so that the packet path's
    // instance ids and ray times are exercised; a batch length that is not a multiple of
    // the packet width, and rays Embree must not see (NaN, zero direction, t_max <= 0).
    let mut g = soup(3000, 5);
    g.meshes.push(mesh(vec![unit_triangle()], vec![[0, 1, 2]]));
    g.instance_mesh(
        1,
        vec![
            Trs::IDENTITY,
            Trs {
                rotation: Quat::from_rotation_y(1.0),
                translation: Vec3::new(0.5, 0.0, 0.0),
                ..Trs::IDENTITY
            },
        ],
    );
    let options = BuildOptions {
        packets,
        ..BuildOptions::default()
    };
    let a = EmbreeAccel::build(&Device::new("").unwrap(), &g, &options).unwrap();
    assert_eq!(a.packet_width(), packets);
    let mut rays = random_rays(10_007, 6);
    // Rays down onto the instance's triangle, through the shutter.
    rays.extend((0..64).map(|i| {
        let r = Ray::new(Vec3::new(0.3, 0.2, 3.0), -Vec3::Z, i as f32 / 63.0);
        (r, f32::INFINITY)
    }));
    rays[3].0.o.x = f32::NAN;
    rays[20].0.d = Vec3::ZERO;
    rays[40].1 = 0.0;
    rays[41].1 = -1.0;
    let mut hits = vec![None; rays.len()];
    let mut occluded = vec![false; rays.len()];
    let batch: RayBatch = rays.iter().copied().collect();
    a.intersect_batch(&batch, &mut hits);
    a.occluded_batch(&batch, &mut occluded);
    let mut instance_hits = 0;
    for (i, (ray, t_max)) in rays.iter().enumerate() {
        let single = a.intersect(ray, *t_max);
        // The same triangle; t and barycentrics to within Embree's SIMD rounding.
        match (hits[i], single) {
            (Some(p), Some(s)) => {
                assert_eq!(
                    (p.mesh, p.prim, p.instance),
                    (s.mesh, s.prim, s.instance),
                    "ray {i}, packets of {packets}"
                );
                assert!(
                    (p.t - s.t).abs() <= 1e-5 * s.t.max(1.0),
                    "ray {i}: {} vs {}",
                    p.t,
                    s.t
                );
                assert!(
                    (p.b1 - s.b1).abs() < 1e-5 && (p.b2 - s.b2).abs() < 1e-5,
                    "ray {i}, packets of {packets}"
                );
                instance_hits += p.instance.is_some() as u32;
            }
            (p, s) => assert_eq!(p, s, "ray {i}, packets of {packets}"),
        }
        assert_eq!(
            occluded[i],
            a.occluded(ray, *t_max),
            "ray {i}, packets of {packets}"
        );
    }
    assert!(hits[3].is_none() && hits[20].is_none() && hits[40].is_none() && hits[41].is_none());
    assert!(
        instance_hits > 0,
        "no instance was hit: the test would miss instance ids"
    );
}

#[test]
fn memory_monitor_counts_what_embree_holds() {
    let device = Device::new("").unwrap();
    let before = device.allocated_bytes();
    let g = soup(20_000, 7);
    let a = EmbreeAccel::build(&device, &g, &BuildOptions::default()).unwrap();
    let held = device.allocated_bytes() - before;
    // At least Embree's copy of the vertices (16-byte padded) and indices, plus a BVH.
    let buffers = 60_000 * 12 + 20_000 * 12;
    assert!(held > buffers as u64, "{held} bytes");
    assert!(device.peak_allocated_bytes() >= device.allocated_bytes());
    drop(a);
    assert!(
        device.allocated_bytes() <= before + held / 10,
        "{} bytes still held after the scene was dropped (had {held})",
        device.allocated_bytes() - before
    );
}
