//! Keeps ray offsetting in one place: outside `spawn.rs` (and the camera, which makes
//! primary rays), no renderer module builds a ray with `Ray::new` or offsets points with
//! a literal epsilon. Tests and the accelerators (which transform rays into object space)
//! are exempt.

use std::path::Path;

#[test]
fn secondary_rays_are_only_made_by_the_spawn_module() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    // Files that shade and so make secondary rays (every file of a folder).
    let shading = [
        "integrator",
        "light",
        "render.rs",
        "interaction.rs",
        "scene/mod.rs",
        "bsdf/mod.rs",
        "film.rs",
    ];
    let mut files = Vec::new();
    for f in shading {
        let p = src.join(f);
        if p.is_dir() {
            for e in std::fs::read_dir(&p).unwrap() {
                files.push(e.unwrap().path());
            }
        } else {
            files.push(p);
        }
    }
    assert!(files.len() >= shading.len());
    let epsilons = ["1e-3", "1e-4", "1e-5", "0.001", "0.0001", "EPSILON"];
    for path in files {
        let f = path.display();
        let text = std::fs::read_to_string(&path).unwrap();
        // Only the code before the unit tests.
        let code = text.split("#[cfg(test)]").next().unwrap_or_default();
        assert!(
            !code.contains("Ray::new"),
            "{f} makes a ray itself: use spawn.rs"
        );
        for e in epsilons {
            assert!(
                !code.contains(e),
                "{f} contains the epsilon `{e}`: offsets belong in spawn.rs"
            );
        }
    }
    let spawn = std::fs::read_to_string(src.join("spawn.rs")).unwrap();
    assert!(spawn.contains("pub fn spawn_ray") && spawn.contains("pub fn spawn_ray_to"));
}
