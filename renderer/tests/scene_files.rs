//! Scene parsing: strict keys and types with line and column, name resolution, MTL
//! mapping, and every shipped scene loading and rendering without a discarded sample.

use crate::common;

use common::{scenes_dir, shipped_scenes, RenderTask};
use renderer::accel::backend::{AccelKind, Backend};
use renderer::accel::BuildOptions;
use renderer::bsdf::Bsdf;
use renderer::integrator::PathEngine;
use renderer::scene::{load_scene, load_scene_str, Location, SceneError};
use std::time::Instant;

fn parse(text: &str) -> Result<renderer::scene::Scene, SceneError> {
    load_scene_str(text, &scenes_dir().join("inline.toml"))
}

/// The error's location and message.
fn invalid(text: &str) -> (Option<Location>, String) {
    match parse(text) {
        Err(SceneError::Invalid {
            location, message, ..
        }) => (location, message),
        Err(e) => panic!("expected an Invalid error, got {e}"),
        Ok(_) => panic!("expected an error for:\n{text}"),
    }
}

const MINIMAL: &str = "version = 1\n[camera]\nlook_from = [0, 0, 5]\nlook_at = [0, 0, 0]\n";

#[test]
fn minimal_scene_is_a_camera() {
    let s = parse(MINIMAL).unwrap();
    assert_eq!(s.geometry.meshes.len(), 0);
    assert_eq!((s.settings.width, s.settings.spp), (512, 64));
}

#[test]
fn misspelt_keys_are_rejected_with_their_line() {
    let cases = [
        (format!("{MINIMAL}[render]\nsp = 4\n"), 6, "sp"),
        (format!("{MINIMAL}fovv = 30\n"), 5, "fovv"),
        (format!("{MINIMAL}[materials.a]\ntype = \"diffuse\"\nreflectanse = 0.5\n"), 7, "reflectanse"),
        (format!("{MINIMAL}[[shapes]]\ntype = \"sphere\"\ncenter = [0,0,0]\nradius = 1\nmaterail = \"x\"\n"), 9, "materail"),
        (format!("{MINIMAL}[environment]\nradianse = [1, 1, 1]\n"), 6, "radianse"),
    ];
    for (text, line, key) in cases {
        let (loc, msg) = invalid(&text);
        assert_eq!(loc.map(|l| l.line), Some(line), "{msg}");
        assert!(msg.contains(key), "{msg}");
    }
}

#[test]
fn wrong_types_and_values_point_at_the_value() {
    let (loc, msg) = invalid(&format!("{MINIMAL}[render]\nspp = \"many\"\n"));
    assert_eq!(loc, Some(Location { line: 6, col: 7 }), "{msg}");
    let (loc, msg) = invalid(&format!("{MINIMAL}[render]\nspp = 0\n"));
    assert_eq!(loc.map(|l| l.line), Some(6));
    assert!(msg.contains("positive"), "{msg}");
    let (loc, msg) = invalid(&format!(
        "{MINIMAL}[materials.a]\ntype = \"diffuse\"\nreflectance = 1.5\n"
    ));
    assert_eq!(loc.map(|l| l.line), Some(7));
    assert!(msg.contains("[0, 1]"), "{msg}");
    let (_, msg) = invalid(&format!("{MINIMAL}[materials.a]\ntype = \"difuse\"\n"));
    assert!(msg.contains("difuse"), "{msg}");
    let (loc, msg) = invalid(&format!(
        "{MINIMAL}[materials.a]\ntype = \"diffuse\"\neta = 1.5\n"
    ));
    assert_eq!(loc.map(|l| l.line), Some(7));
    assert!(msg.contains("does not apply"), "{msg}");
    let (_, msg) = invalid("version = 2\n[camera]\nlook_from = [0, 0, 5]\nlook_at = [0, 0, 0]\n");
    assert!(msg.contains("version"), "{msg}");
    let (_, msg) = invalid("version = 1\n");
    assert!(msg.contains("camera"), "{msg}");
}

#[test]
fn unknown_material_and_missing_file_are_named() {
    let (loc, msg) = invalid(&format!(
        "{MINIMAL}[[shapes]]\ntype = \"sphere\"\ncenter = [0,0,0]\nradius = 1\nmaterial = \"gold\"\n"
    ));
    assert_eq!(loc.map(|l| l.line), Some(9));
    assert!(msg.contains("gold"), "{msg}");
    let (loc, msg) = invalid(&format!(
        "{MINIMAL}[[shapes]]\ntype = \"mesh\"\nfile = \"nope.obj\"\n"
    ));
    assert_eq!(loc.map(|l| l.line), Some(7));
    assert!(msg.contains("nope.obj"), "{msg}");
}

#[test]
fn mtl_materials_map_to_bsdfs() {
    let s = load_scene(&scenes_dir().join("cornell-box/cornell-box-sphere.toml")).unwrap();
    let find = |name: &str| {
        let i = s
            .info
            .material_names
            .iter()
            .position(|n| n.ends_with(name))
            .unwrap();
        s.materials[i].constant_bsdf().unwrap()
    };
    assert!(matches!(find(":leftSphere"), Bsdf::Mirror(_)));
    assert!(matches!(find(":rightSphere"), Bsdf::Dielectric(d) if (d.eta - 2.5).abs() < 1e-6));
    assert!(matches!(find(":floor"), Bsdf::Diffuse(_)));
    assert_eq!(s.lights.triangle_count(), 2);
}

/// Every scene that ships loads (this keeps `scenes/` from rotting).
#[test]
fn every_shipped_scene_loads() {
    let n = shipped_scenes().len();
    assert!(n >= 5, "only {n} scenes found");
}

/// Every shipped scene whose meshes are present renders on both backends without a
/// discarded sample: no NaN, infinity or negative value, no broken path. A shared scene
/// (`scenes/shared/`) is skipped when a mesh it names is absent (they live in
/// ../shared, or are generated); any other load error fails.
#[test]
fn every_shipped_scene_renders_without_discards_on_both_backends() {
    let mut rendered = Vec::new();
    for (file, mut scene) in shipped_scenes() {
        let start = Instant::now();
        scene.set_resolution(32, 32);
        scene.settings.spp = 16;
        let triangles: usize = scene.geometry.meshes.iter().map(|m| m.indices.len()).sum();
        for &kind in AccelKind::ALL {
            let backend = Backend::build(kind, &scene.geometry, &BuildOptions::default(), 0)
                .unwrap_or_else(|e| panic!("{} on {kind}: {e}", file.display()));
            let (_, stats) = backend.run(RenderTask {
                scene: &scene,
                engine: &PathEngine,
            });
            assert_eq!(stats.samples, 32 * 32 * scene.settings.spp as u64);
            assert_eq!(
                stats.discarded,
                0,
                "{} on {kind}: discarded {:?}",
                file.display(),
                stats.discards
            );
        }
        eprintln!(
            "{}: {triangles} triangles, {:.2} s",
            file.display(),
            start.elapsed().as_secs_f64()
        );
        rendered.push(file);
    }
    eprintln!("rendered {}", rendered.len());
    assert!(
        rendered.len() >= 10,
        "only {} scenes rendered",
        rendered.len()
    );
}
