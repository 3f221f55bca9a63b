//! Instancing: prototypes are stored once and placed by instances; an instanced scene
//! renders as the same shapes placed directly, on both backends and both engines; bad
//! instancing input gives clear errors with file, line and column.

use crate::common;

use common::RenderTask;
use renderer::accel::backend::{AccelKind, Backend};
use renderer::accel::BuildOptions;
use renderer::film::Film;
use renderer::integrator::{PathEngine, WavefrontEngine};
use renderer::scene::{load_scene, load_scene_str, Scene};
use renderer::testing::ImageStats;
use std::path::Path;

fn render_on(scene: &Scene, kind: AccelKind, wavefront: bool) -> Film {
    let backend = Backend::build(kind, &scene.geometry, &BuildOptions::default(), 0).unwrap();
    let (film, stats) = if wavefront {
        backend.run(RenderTask {
            scene,
            engine: &WavefrontEngine {
                batch: 128,
                ..Default::default()
            },
        })
    } else {
        backend.run(RenderTask {
            scene,
            engine: &PathEngine,
        })
    };
    assert_eq!(stats.discarded, 0, "non-finite samples");
    film
}

#[test]
fn the_shipped_grove_stores_its_prototype_once() {
    let s = load_scene(&common::scenes_dir().join("instancing.toml")).unwrap();
    let g = &s.geometry;
    assert_eq!(g.prototypes.len(), 1);
    // Ground, light, and the prototype's crown and trunk.
    assert_eq!(g.meshes.len(), 4);
    assert_eq!(g.instances.len(), 57);
    assert_eq!(g.instances.iter().filter(|i| i.is_moving()).count(), 2);
    let proto: usize = g.prototypes[0]
        .meshes
        .iter()
        .map(|&m| g.meshes[m as usize].indices.len())
        .sum();
    assert_eq!(g.triangle_count(), 4 + proto);
    assert_eq!(g.instanced_triangle_count(), 4 + 57 * proto as u64);
    assert!(s.info.features.iter().any(|f| f == "instancing"));
}

/// Three placements of a two-shape prototype (one of them moving) against the same six
/// shapes written out with those transforms: the same image on every backend and engine,
/// up to the rounding of placing vertices by a transform at load time or the ray at trace
/// time (so most pixels agree to 1e-4 and the means agree within the statistical
/// tolerance).
#[test]
fn instances_render_as_the_shapes_placed_directly() {
    let placements = [
        "transform = { translate = [-1.2, 0, 0], rotate = [0, 1, 0, 30], scale = 0.8 }",
        "transform = { translate = [0.3, 0, -0.5], scale = [1, 1.3, 1] }",
        "motion = [{ translate = [1.2, 0, 0.4] }, { translate = [1.5, 0.2, 0.4], rotate = [0, 0, 1, 20] }]",
    ];
    // Each shape as its key = value pairs.
    let shapes: [&[&str]; 2] = [
        &[
            r#"type = "sphere""#,
            "center = [0, 0.6, 0]",
            "radius = 0.4",
            r#"material = "red""#,
        ],
        &[
            r#"type = "quad""#,
            "corners = [[-0.5, 0, 0.5], [0.5, 0, 0.5], [0.5, 1, -0.5], [-0.5, 1, -0.5]]",
            r#"material = "white""#,
        ],
    ];
    let head = r#"
        version = 1
        [render]
        resolution = [32, 24]
        spp = 16
        max_depth = 5
        [camera]
        look_from = [0, 1.5, 5]
        look_at = [0, 0.5, 0]
        fov = 40
        [environment]
        radiance = [0.5, 0.5, 0.5]
        [materials.red]
        type = "diffuse"
        reflectance = [0.8, 0.2, 0.2]
        [materials.white]
        type = "diffuse"
        reflectance = 0.7
        [[shapes]]
        type = "quad"
        corners = [[-5, 0, 5], [5, 0, 5], [5, 0, -5], [-5, 0, -5]]
        material = "white"
        [[shapes]]
        type = "quad"
        corners = [[-1, 4, -1], [1, 4, -1], [1, 4, 1], [-1, 4, 1]]
        emission = [8, 8, 8]
        "#;
    let mut instanced = format!(
        "{head}\n[prototypes.thing]\nshapes = [\n{}\n]\n",
        shapes
            .map(|s| format!("  {{ {} }},", s.join(", ")))
            .join("\n")
    );
    let mut direct = head.to_string();
    for p in placements {
        instanced.push_str(&format!(
            "[[shapes]]\ntype = \"instance\"\nprototype = \"thing\"\n{p}\n"
        ));
        for s in shapes {
            direct.push_str(&format!("[[shapes]]\n{}\n{p}\n", s.join("\n")));
        }
    }
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/test.toml");
    let si = load_scene_str(&instanced, &base).unwrap_or_else(|e| panic!("{e}\n{instanced}"));
    let sd = load_scene_str(&direct, &base).unwrap_or_else(|e| panic!("{e}\n{direct}"));
    assert_eq!(
        (si.geometry.prototypes.len(), si.geometry.instances.len()),
        (1, 3)
    );
    // Directly placed: two baked meshes per fixed placement, and the moving one's two
    // meshes each through their own instance.
    assert_eq!(sd.geometry.instances.len(), 2);
    for kind in AccelKind::ALL {
        for wavefront in [false, true] {
            let fi = render_on(&si, *kind, wavefront);
            let fd = render_on(&sd, *kind, wavefront);
            let (mi, md) = (fi.mean(), fd.mean());
            let close = |x: &glam::Vec3, y: &glam::Vec3| {
                (*x - *y).abs().max_element()
                    <= 1e-4 * x.max_element().max(y.max_element()).max(1e-3)
            };
            let near =
                mi.iter().zip(&md).filter(|(x, y)| close(x, y)).count() as f64 / mi.len() as f64;
            let what = format!("{kind:?}, wavefront {wavefront}");
            assert!(near > 0.95, "{what}: only {:.1}% within 1e-4", 100.0 * near);
            let z = ImageStats::of(&fi).z_against(&ImageStats::of(&fd));
            assert!(z.abs() < 4.0, "{what}: z = {z}");
        }
    }
}

fn load_err(toml: &str, files: &[(&str, &str)]) -> String {
    let dir = tempfile::tempdir().unwrap();
    for (name, text) in files {
        std::fs::write(dir.path().join(name), text).unwrap();
    }
    let path = dir.path().join("scene.toml");
    match load_scene_str(toml, &path) {
        Ok(_) => panic!("loaded: {toml}"),
        Err(e) => e
            .to_string()
            .replace(&dir.path().display().to_string(), "DIR"),
    }
}

const HEAD: &str = r#"version = 1
[camera]
look_from = [0, 0, 5]
look_at = [0, 0, 0]
[prototypes.ball]
shapes = [{ type = "sphere", center = [0, 0, 0], radius = 1 }]
"#;

#[test]
fn bad_instancing_input_gives_clear_errors() {
    // Unknown prototype: at its name (line 8, column 13), listing the defined ones.
    let e = load_err(
        &format!("{HEAD}[[shapes]]\ntype = \"instance\"\nprototype = \"bal\"\n"),
        &[],
    );
    assert!(
        e.contains("scene.toml:9:13: unknown prototype `bal` (defined: ball)"),
        "{e}"
    );
    // A cycle: a → b → a; refused at the first instance inside a prototype.
    let cycle = r#"version = 1
[camera]
look_from = [0, 0, 5]
look_at = [0, 0, 0]
[prototypes.a]
shapes = [{ type = "instance", prototype = "b" }]
[prototypes.b]
shapes = [{ type = "instance", prototype = "a" }]
[[shapes]]
type = "instance"
prototype = "a"
"#;
    let e = load_err(cycle, &[]);
    assert!(
        e.contains("scene.toml:6:20: prototype `a` contains an instance of `b`")
            && e.contains("nested instancing is not supported"),
        "{e}"
    );
    // An emitter in a prototype.
    let e = load_err(
        &format!(
            "{HEAD}[prototypes.lamp]\nshapes = [{{ type = \"sphere\", center = [0, 0, 0], radius = 1, emission = [1, 1, 1] }}]\n[[shapes]]\ntype = \"instance\"\nprototype = \"lamp\"\n"
        ),
        &[],
    );
    assert!(
        e.contains("scene.toml:8:20: prototype `lamp`: a shape of a prototype cannot emit light"),
        "{e}"
    );
    // Rigid motion inside a prototype.
    let e = load_err(
        &format!(
            "{HEAD}[prototypes.spin]\nshapes = [{{ type = \"sphere\", center = [0, 0, 0], radius = 1, motion = [{{ translate = [0, 0, 0] }}, {{ translate = [1, 0, 0] }}] }}]\n[[shapes]]\ntype = \"instance\"\nprototype = \"spin\"\n"
        ),
        &[],
    );
    assert!(
        e.contains("prototype `spin`: a shape of a prototype cannot move rigidly"),
        "{e}"
    );
    // A malformed transforms file: its own path, line and column.
    let e = load_err(
        &format!("{HEAD}[[shapes]]\ntype = \"instance\"\nprototype = \"ball\"\ntransforms_file = \"t.csv\"\n"),
        &[("t.csv", "# x\n0,0,0, 0,1,0,0, 1,1,1\n0,0,0, 0,1,0,0, 1,one,1\n")],
    );
    assert!(
        e.contains("DIR/t.csv:3:19: expected a number, found `one`"),
        "{e}"
    );
    let e = load_err(
        &format!("{HEAD}[[shapes]]\ntype = \"instance\"\nprototype = \"ball\"\ntransforms_file = \"missing.csv\"\n"),
        &[],
    );
    assert!(
        e.contains("scene.toml:10:19: transforms file `missing.csv` not found"),
        "{e}"
    );
    // Keys that belong to the prototype's shapes.
    let e = load_err(
        &format!("{HEAD}[[shapes]]\ntype = \"instance\"\nprototype = \"ball\"\nmaterial = \"x\"\n"),
        &[],
    );
    assert!(
        e.contains("key `material` does not apply to a shape of type `instance`"),
        "{e}"
    );
}

/// An unused prototype costs nothing (it is not built) and is reported.
#[test]
fn unused_prototypes_are_not_built() {
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/test.toml");
    let s = load_scene_str(HEAD, &base).unwrap();
    assert!(s.geometry.meshes.is_empty() && s.geometry.prototypes.is_empty());
    assert!(
        s.info
            .warnings
            .iter()
            .any(|w| w.contains("prototype `ball` is never instanced")),
        "{:?}",
        s.info.warnings
    );
}
