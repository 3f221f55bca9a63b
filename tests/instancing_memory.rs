//! Instancing at scale: 10 000 instances of one prototype render in memory that grows with
//! the instances, not with their triangles — the peak (Linux `VmHWM`, as `ember render`
//! reports it) stays within 1.5× that of one instance plus a per-instance record — and
//! Embree and the Rust BVH give the same image.
//!
//! The prototype is a generated icosphere of 81 920 triangles (bunny-sized, so the test
//! needs no file), and the Stanford bunny (69 451 triangles) when `../shared` has it.

use crate::common;
use common::ember;
use std::path::{Path, PathBuf};

/// Instances of the large scene.
const INSTANCES: usize = 10_000;

/// The allowance per instance record: an upper bound on what one more instance costs
/// across the process — the scene's record (prototype index and one TRS key, 72 bytes
/// plus the allocator's overhead), Embree's instance geometry (its memory monitor counts
/// about 130 bytes; the geometry object itself is allocated outside it) or the Rust BVH's
/// top-level node share and inverse transform (about 120 bytes), and the parsed line.
/// Measured: 190–650 bytes per instance (README, "Instancing").
const RECORD_BYTES: u64 = 1024;

fn write_scene(dir: &Path, name: &str, shape: &str, n: usize) -> PathBuf {
    let side = (n as f64).sqrt().ceil() as usize;
    let mut csv = String::from("# tx, ty, tz, ax, ay, az, degrees, sx, sy, sz\n");
    for i in 0..n {
        let (x, z) = ((i % side) as f32 * 0.3, (i / side) as f32 * 0.3);
        csv.push_str(&format!(
            "{x}, 0, {}, 0, 1, 0, {}, 1, 1, 1\n",
            -z,
            (i * 37) % 360
        ));
    }
    std::fs::write(dir.join(format!("{name}.csv")), csv).unwrap();
    let c = (side as f32 - 1.0) * 0.15;
    let scene = dir.join(format!("{name}.toml"));
    std::fs::write(
        &scene,
        format!(
            r#"
            version = 1
            [render]
            resolution = [24, 16]
            spp = 2
            max_depth = 3
            [camera]
            look_from = [{c}, {}, {}]
            look_at = [{c}, 0, {}]
            [environment]
            radiance = [1, 1, 1]
            [prototypes.p]
            shapes = [{shape}]
            [[shapes]]
            type = "instance"
            prototype = "p"
            transforms_file = "{name}.csv"
            "#,
            2.0 * c + 1.0,
            c + 1.0,
            -c
        ),
    )
    .unwrap();
    scene
}

/// Renders `scene` on `accel`; returns the peak memory it reports, in bytes.
fn render(scene: &Path, accel: &str, out: &Path) -> u64 {
    let o = ember()
        .arg("render")
        .arg(scene)
        .args(["--accel", accel, "-o"])
        .arg(out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{}: {err}", scene.display());
    let line = err
        .lines()
        .find_map(|l| l.strip_prefix("peak memory: "))
        .unwrap_or_else(|| panic!("no peak memory in: {err}"));
    let mib: f64 = line.split(' ').next().unwrap().parse().unwrap();
    (mib * (1 << 20) as f64) as u64
}

fn check(shape: &str) {
    let dir = tempfile::tempdir().unwrap();
    let one = write_scene(dir.path(), "one", shape, 1);
    let many = write_scene(dir.path(), "many", shape, INSTANCES);
    let mut images = Vec::new();
    for accel in ["embree", "bvh"] {
        let p1 = render(&one, accel, &dir.path().join("one.exr"));
        let out = dir.path().join(format!("many-{accel}.exr"));
        let pn = render(&many, accel, &out);
        let budget = p1 + p1 / 2 + INSTANCES as u64 * RECORD_BYTES;
        eprintln!(
            "{shape} on {accel}: peak {:.1} MiB for one instance, {:.1} MiB for {INSTANCES} ({:.2}×; budget {:.1} MiB)",
            p1 as f64 / 1048576.0,
            pn as f64 / 1048576.0,
            pn as f64 / p1 as f64,
            budget as f64 / 1048576.0
        );
        assert!(
            pn <= budget,
            "{accel}: {pn} bytes for {INSTANCES} instances, one instance {p1}: over the budget {budget}"
        );
        images.push(renderer::film::read_exr(&out).unwrap());
    }
    let lum: Vec<f32> = images[0].pixels.iter().map(|p| p.element_sum()).collect();
    let (lo, hi) = lum
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    assert!(hi - lo > 0.1, "a flat image: the instances are not visible");
    // The same image on both backends (hit points differ in their last bits, so a pixel
    // whose path turned at an edge may differ).
    let (e, b) = (&images[0].pixels, &images[1].pixels);
    let near = e
        .iter()
        .zip(b)
        .filter(|(x, y)| (**x - **y).abs().max_element() <= 1e-4 * x.max_element().max(1e-3))
        .count() as f64
        / e.len() as f64;
    assert!(near > 0.95, "only {:.1}% of pixels agree", 100.0 * near);
}

#[test]
fn ten_thousand_instances_of_a_sphere_grow_memory_by_their_records() {
    check(r#"{ type = "sphere", center = [0, 0, 0], radius = 0.1, subdivisions = 6 }"#);
}

#[test]
fn ten_thousand_bunnies_when_shared_has_them() {
    let bunny = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/scenes/bunny/bunny.obj");
    if !bunny.exists() {
        eprintln!("skipped: {} not found", bunny.display());
        return;
    }
    check(&format!(
        r#"{{ type = "mesh", file = "{}", transform = {{ scale = 1.5 }} }}"#,
        bunny.display()
    ));
}
