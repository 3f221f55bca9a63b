//! `Scene::memory_estimate`, the number `ember render` refuses a scene by: it grows with
//! the triangles and with the time steps, and it covers what Embree really allocates for the
//! scene (its memory monitor's count) plus the film.

use renderer::accel::embree::{Device, EmbreeAccel};
use renderer::accel::BuildOptions;
use renderer::scene::{load_scene_str, Scene};
use std::path::Path;

/// A grid of `n` × `n` quads (2n² triangles) over [-1, 1]², at height `z(x, y)`, as OBJ text.
fn grid_obj(n: usize, z: impl Fn(f64, f64) -> f64) -> String {
    let mut s = String::new();
    for j in 0..=n {
        for i in 0..=n {
            let (x, y) = (
                -1.0 + 2.0 * i as f64 / n as f64,
                -1.0 + 2.0 * j as f64 / n as f64,
            );
            s.push_str(&format!("v {x} {y} {}\n", z(x, y)));
        }
    }
    let v = |i: usize, j: usize| j * (n + 1) + i + 1;
    for j in 0..n {
        for i in 0..n {
            s.push_str(&format!(
                "f {} {} {}\nf {} {} {}\n",
                v(i, j),
                v(i + 1, j),
                v(i + 1, j + 1),
                v(i, j),
                v(i + 1, j + 1),
                v(i, j + 1)
            ));
        }
    }
    s
}

/// A scene of one grid mesh of `2n²` triangles through `keys` key shapes (each key lifted
/// and tilted a little more, so that every vertex moves, and not by one translation: the
/// mesh deforms), at `res` × `res` pixels.
fn grid_scene(dir: &Path, n: usize, keys: usize, res: u32) -> Scene {
    let mut names = Vec::new();
    for k in 0..keys {
        let name = format!("grid{n}-{k}.obj");
        let lift = 0.1 * k as f64;
        std::fs::write(
            dir.join(&name),
            grid_obj(n, |x, y| {
                lift * (1.0 + 0.5 * x) + 0.05 * (3.0 * x).sin() * (2.0 * y).cos()
            }),
        )
        .unwrap();
        names.push(format!("\"{name}\""));
    }
    let text = format!(
        r#"
        version = 1
        [render]
        resolution = [{res}, {res}]
        [camera]
        look_from = [0, 0, 5]
        look_at = [0, 0, 0]
        [[shapes]]
        type = "mesh"
        {}
        "#,
        if keys == 1 {
            format!("file = {}", names[0])
        } else {
            format!("keys = [{}]", names.join(", "))
        }
    );
    load_scene_str(&text, &dir.join("scene.toml")).unwrap_or_else(|e| panic!("{e}"))
}

/// The film's bytes: a sum and a sum of squares of three f64 per pixel.
fn film_bytes(s: &Scene) -> u64 {
    s.settings.width as u64 * s.settings.height as u64 * 2 * std::mem::size_of::<[f64; 3]>() as u64
}

/// Bytes of the mesh's positions per key, as Embree's vertex buffers hold them.
fn key_bytes(s: &Scene) -> u64 {
    s.geometry
        .meshes
        .iter()
        .map(|m| m.keys.first().map_or(0, Vec::len) as u64 * 12)
        .sum()
}

#[test]
fn estimate_grows_with_triangles_and_time_steps() {
    let dir = tempfile::tempdir().unwrap();
    let estimate = |n: usize, keys: usize| {
        let s = grid_scene(dir.path(), n, keys, 16);
        assert_eq!(s.geometry.triangle_count(), 2 * n * n);
        (s.memory_estimate(), key_bytes(&s))
    };
    // More triangles, same keys: at least their extra vertices and indices (12 bytes per
    // triangle) more.
    for keys in [1, 3] {
        let (small, _) = estimate(20, keys);
        let (large, _) = estimate(40, keys);
        let extra_triangles = (2 * 40 * 40 - 2 * 20 * 20) as u64;
        assert!(
            large >= small + extra_triangles * 12,
            "{keys} key(s): {small} bytes for 800 triangles, {large} for 3200"
        );
    }
    // More time steps, same triangles: at least one more copy of the positions per step.
    let mut last = 0;
    for keys in 1..=4 {
        let (bytes, per_key) = estimate(30, keys);
        assert!(
            bytes >= last + per_key,
            "{keys} keys: {bytes} bytes, {last} with one key fewer (a key is {per_key} bytes)"
        );
        last = bytes;
    }
}

/// Embree's allocation for `s` after the build (its memory monitor's count, the number
/// `ember render` reports as the accelerator), and the most it held during the build.
fn embree_bytes(s: &Scene) -> (u64, u64) {
    let device = Device::new("").expect("Embree device");
    let before = device.allocated_bytes();
    let accel =
        EmbreeAccel::build(&device, &s.geometry, &BuildOptions::default()).expect("Embree build");
    let held = device.allocated_bytes() - before;
    drop(accel);
    (held, device.peak_allocated_bytes() - before)
}

#[test]
fn estimate_covers_embree_and_the_film_on_a_20000_triangle_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let sphere = load_scene_str(
        r#"
        version = 1
        [render]
        resolution = [256, 256]
        [camera]
        look_from = [0, 0, 5]
        look_at = [0, 0, 0]
        [[shapes]]
        type = "sphere"
        center = [0, 0, 0]
        radius = 1
        subdivisions = 5
        "#,
        &dir.path().join("sphere.toml"),
    )
    .unwrap();
    // 100 × 100 quads, 20 000 triangles: static, and deforming through 2 and 4 keys; and an
    // icosphere of 20 480 triangles.
    let scenes = [1, 2, 4].map(|keys| {
        (
            format!("grid, {keys} key(s)"),
            grid_scene(dir.path(), 100, keys, 256),
        )
    });
    for (what, s) in scenes
        .iter()
        .chain([("icosphere".to_string(), sphere)].iter())
    {
        assert!(
            (20_000..=20_480).contains(&s.geometry.triangle_count()),
            "{what}"
        );
        let (held, peak) = embree_bytes(s);
        let film = film_bytes(s);
        let estimate = s.memory_estimate();
        assert!(held > 0, "{what}: the memory monitor counted nothing");
        assert!(
            estimate >= held + film,
            "{what}: estimate {estimate} bytes < Embree's {held} + the film's {film} \
             (Embree's peak during the build: {peak})"
        );
    }
}
