//! `ember render --memory-limit`: the scene is refused exactly when its estimate exceeds the
//! limit, the boundary checked to the byte.

use crate::common;
use common::ember;

#[test]
fn memory_limit_refuses_one_byte_below_the_estimate_and_renders_at_it() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("sphere.toml");
    std::fs::write(
        &scene,
        r#"
        version = 1
        [render]
        resolution = [32, 24]
        spp = 1
        [camera]
        look_from = [0, 0, 5]
        look_at = [0, 0, 0]
        [environment]
        radiance = [1, 1, 1]
        [[shapes]]
        type = "sphere"
        center = [0, 0, 0]
        radius = 1
        subdivisions = 4
        "#,
    )
    .unwrap();
    // The number the command compares with the limit, from the same loader.
    let estimate = renderer::scene::load_scene(&scene)
        .unwrap()
        .memory_estimate();
    let run = |limit: u64, out: &str| {
        let out = dir.path().join(out);
        let o = ember()
            .arg("render")
            .arg(&scene)
            .args(["-q", "--memory-limit", &limit.to_string(), "-o"])
            .arg(&out)
            .output()
            .unwrap();
        (o, out.exists())
    };
    let (o, written) = run(estimate - 1, "below.exr");
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(
        e.contains("needs an estimated") && e.contains("5120 triangles"),
        "{e}"
    );
    assert!(!written, "a refused scene wrote an image");
    for (limit, name) in [(estimate, "at.exr"), (estimate + 1, "above.exr")] {
        let (o, written) = run(limit, name);
        assert!(
            o.status.success() && written,
            "limit {limit} (estimate {estimate}): {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}
