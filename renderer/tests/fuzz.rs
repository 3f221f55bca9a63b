//! Property-based fuzzing of everything a user writes: scene files (mutations of valid
//! scenes) and OBJ files (random statements, numbers and indices, valid or not). Loading
//! must return a scene or an error, never panic; a loaded scene must build on both
//! backends and render a few samples to finite values, discarding none (see
//! [`assert_discards`] for the one legitimate exception).
//!
//! `PROPTEST_CASES=100000 cargo test --release -p renderer --test suite fuzz::` fuzzes for longer.

use proptest::prelude::*;
use renderer::accel::bvh::BvhAccel;
use renderer::accel::embree::{Device, EmbreeAccel};
use renderer::accel::BuildOptions;
use renderer::render::{render, RenderControl, RenderStats};
use renderer::scene::{load_scene_str, Scene};
use std::path::Path;

/// Radiances up to this leave a margin of 1e23 below `f32::MAX` for the geometric
/// factor of a light sample (area·cos·cos/distance²): it would take a receiver 1e-7 from
/// a light of area 1e9 to exceed it.
const TAME_RADIANCE: f32 = 1e15;

/// What a fuzzed scene may discard. The loader accepts any finite number, so a fuzzed
/// radiance may come within a few orders of magnitude of `f32::MAX` (an edit inserting
/// `e37` into an emission); its estimate may then overflow, and discarding that value
/// is the guard doing its job (checked by hand: a floor 1e-3 below a light of radiance
/// 1e37, rendered with NEE, discards 12 of 65536 samples as non-finite values and none
/// for throughput). Nothing else may discard: the throughput is a product of BSDF
/// weights (bounded) and of roulette factors (the base scenes use throughput-driven
/// roulette, which keeps it below 1/0.95), whatever the geometry, and no BSDF value or
/// radiance is negative. (200 cases per run; 40 000 per fuzz target gave no discard.)
fn assert_discards(scene: &Scene, stats: &RenderStats, backend: &str) {
    let env = scene
        .lights
        .environment()
        .and_then(|e| e.constant_radiance());
    let brightest = scene
        .shading
        .iter()
        .filter_map(|s| s.emission)
        .chain(env)
        .map(|le| le.max_element())
        .fold(0.0, f32::max);
    let d = stats.discards;
    assert_eq!(stats.discarded, d.total());
    if brightest <= TAME_RADIANCE {
        assert_eq!(stats.discarded, 0, "{backend}: {d:?}");
    } else {
        assert_eq!(
            (d.non_finite_throughput, d.negative_value),
            (0, 0),
            "{backend}: {d:?}"
        );
    }
}

fn exercise(scene: &mut Scene) {
    scene.set_resolution(4, 4);
    scene.settings.spp = 1;
    scene.settings.max_depth = scene.settings.max_depth.min(8);
    let device = Device::new("").unwrap();
    // A geometry Embree refuses is an error, not a crash.
    if let Ok(e) = EmbreeAccel::build(&device, &scene.geometry, &BuildOptions::default()) {
        let (film, stats) = render(scene, &e, &RenderControl::default());
        assert!(film.mean().iter().all(|p| p.is_finite()));
        assert_discards(scene, &stats, "embree");
    }
    let b = BvhAccel::build(&scene.geometry);
    let (film, stats) = render(scene, &b, &RenderControl::default());
    assert!(film.mean().iter().all(|p| p.is_finite()));
    assert_discards(scene, &stats, "bvh");
}

#[derive(Debug, Clone)]
enum Edit {
    Delete(usize, usize),
    Insert(usize, String),
    Digit(usize, char),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), 1usize..8).prop_map(|(a, n)| Edit::Delete(a, n)),
        (any::<usize>(), "[\\[\\]{}=\".,a-z0-9 \n#-]{1,6}").prop_map(|(a, s)| Edit::Insert(a, s)),
        (any::<usize>(), proptest::char::range('0', '9')).prop_map(|(a, c)| Edit::Digit(a, c)),
    ]
}

fn apply(text: &str, edits: &[Edit]) -> String {
    let mut s: Vec<char> = text.chars().collect();
    for e in edits {
        let n = s.len().max(1);
        match e {
            Edit::Delete(a, k) => {
                let a = a % n;
                let b = (a + k).min(s.len());
                s.drain(a.min(s.len())..b);
            }
            Edit::Insert(a, t) => {
                let a = a % (s.len() + 1);
                for (i, c) in t.chars().enumerate() {
                    s.insert(a + i, c);
                }
            }
            Edit::Digit(a, c) => {
                let a = a % n;
                if let Some(x) = s.get_mut(a) {
                    if x.is_ascii_digit() {
                        *x = *c;
                    }
                }
            }
        }
    }
    s.into_iter().collect()
}

fn number() -> impl Strategy<Value = String> {
    prop_oneof![
        (-10.0f32..10.0).prop_map(|x| x.to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("1e38".to_string()),
        Just("1e-45".to_string()),
        Just("x".to_string()),
    ]
}

fn index() -> impl Strategy<Value = String> {
    prop_oneof![
        (1i64..12).prop_map(|i| i.to_string()),
        (-12i64..0).prop_map(|i| i.to_string()),
        Just("0".to_string()),
        Just("99999999999".to_string()),
        (1i64..12, 1i64..4).prop_map(|(i, j)| format!("{i}/{j}")),
        (1i64..12, 1i64..4).prop_map(|(i, j)| format!("{i}//{j}")),
    ]
}

fn obj_line() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => proptest::collection::vec(number(), 0..5).prop_map(|v| format!("v {}", v.join(" "))),
        1 => proptest::collection::vec(number(), 0..4).prop_map(|v| format!("vn {}", v.join(" "))),
        1 => proptest::collection::vec(number(), 0..3).prop_map(|v| format!("vt {}", v.join(" "))),
        4 => proptest::collection::vec(index(), 0..6).prop_map(|v| format!("f {}", v.join(" "))),
        1 => Just("usemtl m".to_string()),
        1 => Just("g part".to_string()),
        1 => "[ -~]{0,12}",
    ]
}

const SCENE_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenes");

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn scene_parser_never_panics(edits in proptest::collection::vec(edit(), 1..6), which in 0usize..3) {
        let base = [
            renderer::scene::BUILTIN_CORNELL_BOX,
            include_str!("../../scenes/depth-of-field.toml"),
            include_str!("../../scenes/motion-rigid.toml"),
        ][which];
        let text = apply(base, &edits);
        if let Ok(mut scene) = load_scene_str(&text, &Path::new(SCENE_DIR).join("fuzz.toml")) {
            exercise(&mut scene);
        }
    }

    #[test]
    fn obj_loading_never_panics(lines in proptest::collection::vec(obj_line(), 0..40)) {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("m.obj"), lines.join("\n")).unwrap();
        let scene = "version = 1\n[camera]\nlook_from = [0, 0, 20]\nlook_at = [0, 0, 0]\n\
                     [environment]\nradiance = [1, 1, 1]\n[[shapes]]\ntype = \"mesh\"\nfile = \"m.obj\"\n";
        if let Ok(mut s) = load_scene_str(scene, &dir.path().join("s.toml")) {
            exercise(&mut s);
        }
    }
}
