//! End-to-end tests of the `ember` binary: exit codes, messages, and output files.

use std::path::{Path, PathBuf};
use std::process::Output;

use crate::common;
use common::ember;

fn run(args: &[&str]) -> Output {
    ember().args(args).output().expect("ember runs")
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn renders_the_builtin_scene_to_png_and_exr() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["a.png", "a.exr"] {
        let out = dir.path().join(name);
        let o = run(&[
            "render",
            "--spp",
            "2",
            "--res",
            "32x24",
            "-q",
            "-o",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(stderr(&o).contains("rays/s"), "{}", stderr(&o));
        assert!(out.metadata().unwrap().len() > 100);
    }
    let img = renderer::film::read_exr(&dir.path().join("a.exr")).unwrap();
    assert_eq!((img.width, img.height), (32, 24));
    assert!(img.metadata.contains(&("ember.spp".into(), "2".into())));
    // The settings that make the image, defaults included.
    let depth = renderer::scene::DEFAULT_ROULETTE_DEPTH.to_string();
    assert!(img
        .metadata
        .contains(&("ember.roulette_depth".into(), depth)));
    assert!(img.pixels.iter().any(|p| p.max_element() > 0.0));
}

#[test]
fn check_names_the_line_of_a_misspelt_key() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("bad.toml");
    std::fs::write(
        &scene,
        "version = 1\n[camera]\nlook_from = [0, 0, 5]\nlok_at = [0, 0, 0]\n",
    )
    .unwrap();
    let o = run(&["check", scene.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("bad.toml:4:1") && e.contains("lok_at"), "{e}");
}

#[test]
fn check_summarises_a_good_scene() {
    let scene = root().join("scenes/cornell-box/cornell-box-original.toml");
    let o = run(&["check", scene.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("36 triangles") && out.contains("lights: 2 emissive triangles"),
        "{out}"
    );
}

#[test]
fn usage_errors_exit_with_2() {
    assert_eq!(run(&["render", "--res", "0x5"]).status.code(), Some(2));
    assert_eq!(run(&["render", "-o", "x.tiff"]).status.code(), Some(2));
    assert_eq!(run(&["frobnicate"]).status.code(), Some(2));
    let o = run(&[
        "render",
        Path::new("/nonexistent/scene.toml").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("/nonexistent/scene.toml"));
}

#[test]
fn diff_and_converge_report_errors_against_a_reference() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    let o = run(&[
        "render",
        "--spp",
        "256",
        "--res",
        "16x16",
        "--sampler",
        "independent",
        "--variance",
        "-q",
        "-o",
        &p("ref.exr"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run(&[
        "render",
        "--spp",
        "4",
        "--res",
        "16x16",
        "--seed",
        "9",
        "-q",
        "-o",
        &p("a.exr"),
    ]);
    assert!(o.status.success());
    let o = run(&[
        "diff",
        &p("a.exr"),
        &p("ref.exr"),
        "--error-png",
        &p("err.png"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("relmse")
            && out.contains("rmse")
            && out.contains("mape")
            && out.contains("mean"),
        "{out}"
    );
    assert!(Path::new(&p("err.png")).exists());
    // Differing sizes are a usage error.
    let o = run(&[
        "render",
        "--spp",
        "1",
        "--res",
        "8x8",
        "-q",
        "-o",
        &p("small.exr"),
    ]);
    assert!(o.status.success());
    assert_eq!(
        run(&["diff", &p("small.exr"), &p("ref.exr")]).status.code(),
        Some(2)
    );

    let o = run(&[
        "converge",
        "--reference",
        &p("ref.exr"),
        "--res",
        "16x16",
        "--spp-ladder",
        "1,2,4,8",
        "--runs",
        "2",
        "--vary",
        "integrator=nee,mis",
        "-o",
        &p("conv"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in ["samples.csv", "summary.csv", "fit.json", "plot.png"] {
        assert!(dir.path().join("conv").join(f).exists(), "{f}");
    }
    let samples = std::fs::read_to_string(dir.path().join("conv/samples.csv")).unwrap();
    assert_eq!(samples.lines().count(), 1 + 2 * 4 * 2, "{samples}");
    let fit = std::fs::read_to_string(dir.path().join("conv/fit.json")).unwrap();
    assert!(
        fit.contains("integrator=nee") && fit.contains("slope"),
        "{fit}"
    );
}

#[test]
fn a_scene_too_large_for_the_memory_is_refused_before_building() {
    let o = run(&[
        "render",
        "--res",
        "64x64",
        "--spp",
        "1",
        "-q",
        "--memory-limit",
        "1000",
        "-o",
        "never.exr",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("needs an estimated") && e.contains("36 triangles"),
        "{e}"
    );
    assert!(!Path::new("never.exr").exists());
}

#[test]
fn exported_scene_renders_bit_identically_to_the_original() {
    // `ember export` must write the scene exactly as Ember renders it: re-importing the
    // PLY meshes with the manifest's materials and lights gives the same image, bit for
    // bit (same triangles, order, normals, materials and light list). The sphere box has
    // a mirror, a glass sphere, shading normals and an area light.
    let dir = tempfile::tempdir().unwrap();
    let scene = root().join("scenes/cornell-box/cornell-box-sphere.toml");
    let export = dir.path().join("export");
    let manifest = export_manifest(&scene, &export);
    let meshes = manifest["meshes"].as_array().unwrap();
    let kinds: Vec<&str> = meshes
        .iter()
        .map(|m| m["material"]["type"].as_str().unwrap())
        .collect();
    assert!(
        kinds.contains(&"mirror") && kinds.contains(&"dielectric"),
        "{kinds:?}"
    );
    assert!(meshes.iter().any(|m| m["normals"] == true));
    let mut toml = String::from(
        "version = 1\n[camera]\nlook_from = [0, 0.8, 3.4]\nlook_at = [0, 0.8, 0]\nfov = 39\n",
    );
    for (i, m) in meshes.iter().enumerate() {
        toml += &format!("[materials.m{i}]\n");
        for (k, v) in m["material"].as_object().unwrap() {
            toml += &format!("{k} = {v}\n");
        }
    }
    for (i, m) in meshes.iter().enumerate() {
        toml += &format!(
            "[[shapes]]\ntype = \"mesh\"\nfile = {}\nmaterial = \"m{i}\"\n",
            serde_json::Value::from(export.join(m["file"].as_str().unwrap()).to_str().unwrap())
        );
        if !m["emission"].is_null() {
            toml += &format!("emission = {}\n", m["emission"]);
        }
    }
    let reimported = dir.path().join("reimported.toml");
    std::fs::write(&reimported, toml).unwrap();
    assert_renders_alike(dir.path(), &scene, &reimported, "48x48");
}

/// Runs `ember export SCENE -o EXPORT` and returns the manifest it wrote.
fn export_manifest(scene: &Path, export: &Path) -> serde_json::Value {
    let o = run(&[
        "export",
        scene.to_str().unwrap(),
        "-o",
        export.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_str(&std::fs::read_to_string(export.join("manifest.json")).unwrap()).unwrap()
}

/// Renders `scene` and its re-import `reimported` (4 spp at `res`, in `dir`) and asserts
/// that the images are identical bit for bit, and not black.
fn assert_renders_alike(dir: &Path, scene: &Path, reimported: &Path, res: &str) {
    let images: Vec<_> = [scene, reimported]
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let out = dir.join(format!("{i}.exr"));
            let o = run(&[
                "render",
                s.to_str().unwrap(),
                "--spp",
                "4",
                "--res",
                res,
                "-q",
                "-o",
                out.to_str().unwrap(),
            ]);
            assert!(o.status.success(), "{}", stderr(&o));
            renderer::film::read_exr(&out).unwrap()
        })
        .collect();
    assert!(images[0].pixels.iter().any(|p| p.max_element() > 0.0));
    assert!(
        images[0].pixels == images[1].pixels,
        "{}: the re-imported scene renders differently",
        scene.display()
    );
}

/// `ember bench` of the built-in scene with the traversal ceiling, a small ray mix and
/// `args`: its standard output and JSON report.
fn bench_with_ceiling(args: &[&str]) -> (String, serde_json::Value) {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("bench.json");
    let mut all = vec!["bench", "--threads", "1", "--runs", "1", "--rays", "2000"];
    all.extend([
        "--res",
        "32x32",
        "--ceiling",
        "--json",
        json.to_str().unwrap(),
    ]);
    all.extend(args);
    let o = run(&all);
    assert!(o.status.success(), "{}", stderr(&o));
    let report = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    (String::from_utf8_lossy(&o.stdout).into_owned(), report)
}

#[test]
fn bench_reports_rates_shares_and_the_traversal_ceiling() {
    let (stdout, report) = bench_with_ceiling(&["--accel", "embree,bvh", "--render-spp", "1"]);
    assert!(stdout.contains("ceiling (M samples/s)"), "{stdout}");
    let backends = report["backends"].as_array().unwrap();
    assert_eq!(backends.len(), 2);
    for b in backends {
        let r = &b["rates"][0];
        let f = |v: &serde_json::Value| v.as_f64().unwrap();
        let (traversal, render) = (
            f(&r["traversal_us_per_sample"]),
            f(&r["render_us_per_sample"]),
        );
        assert!(traversal > 0.0 && render > 0.0, "{r}");
        assert!(
            (f(&r["traversal_share"]) - traversal / render).abs() < 1e-9,
            "{r}"
        );
        let busy = f(&r["render_busy"]);
        assert!(busy > 0.0 && busy <= 1.0, "{r}");
        // The floor takes each kind of ray in its fastest mode, single rays included.
        let c = &r["ceiling"];
        let floor = f(&c["floor_us_per_sample"]);
        assert!(floor > 0.0 && floor <= traversal, "{r}");
        assert!(
            (f(&c["ceiling_msamples_s"]) * floor - 1.0).abs() < 1e-9,
            "{r}"
        );
        for mode in ["single", "packets", "sorted_packets"] {
            for kind in ["camera", "bounce", "shadow"] {
                assert!(f(&c[mode][kind]) > 0.0, "{mode} {kind}: {r}");
            }
        }
        // Without `--batched` the rates measured are the single rays'.
        assert_eq!(f(&c["single"]["camera"]), f(&r["camera_mrays_s"]), "{r}");
        // The render beyond the packets' traversal of its rays in recorded order.
        let rays = report["rays"]
            .as_array()
            .unwrap()
            .iter()
            .map(f)
            .collect::<Vec<_>>();
        let per_camera = |n: f64| n / rays[0];
        let p = &c["packets"];
        let packets_us = 1.0 / f(&p["camera"])
            + per_camera(rays[1]) / f(&p["bounce"])
            + per_camera(rays[2]) / f(&p["shadow"]);
        assert!(
            (f(&c["above_packets_us_per_sample"]) - (render - packets_us)).abs() < 1e-9,
            "{r}"
        );
    }
    // With `--batched` the rates measured are the packets', and the ceiling's single rays
    // a measurement of their own (not a copy of those rates).
    let (_, report) = bench_with_ceiling(&["--accel", "embree", "--render-spp", "0", "--batched"]);
    let r = &report["backends"][0]["rates"][0];
    for kind in ["camera", "bounce", "shadow"] {
        let single = r["ceiling"]["single"][kind].as_f64().unwrap();
        let measured = r[format!("{kind}_mrays_s")].as_f64().unwrap();
        assert!(single > 0.0 && single != measured, "{kind}: {r}");
    }
}

#[test]
fn an_unwritable_output_is_refused_before_the_scene_is_read() {
    // The scene does not exist either: the output's error coming first shows that the
    // check runs before any loading (let alone rendering).
    let o = run(&[
        "render",
        "no-such-scene.toml",
        "--spp",
        "100000",
        "-o",
        "/nonexistent/dir/x.exr",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("/nonexistent/dir") && e.contains("does not exist"),
        "{e}"
    );
    assert!(!e.contains("no-such-scene"), "{e}");
}

#[test]
fn a_render_whose_output_fails_at_the_end_is_saved_elsewhere() {
    let dir = tempfile::tempdir().unwrap();
    // A folder where the image should go: the early check passes (its parent is
    // writable), the final rename fails, even for root.
    let out = dir.path().join("taken.exr");
    std::fs::create_dir(&out).unwrap();
    let o = ember()
        .current_dir(dir.path())
        .args([
            "render",
            "--spp",
            "3",
            "--res",
            "16x16",
            "-q",
            "-o",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("saved to") && e.contains("ember-rescue-taken-"),
        "{e}"
    );
    let saved: Vec<PathBuf> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|f| f.unwrap().path())
        .filter(|p| p.to_string_lossy().contains("ember-rescue-taken-"))
        .collect();
    assert_eq!(saved.len(), 1, "{e}");
    let img = renderer::film::read_exr(&saved[0]).unwrap();
    assert_eq!((img.width, img.height), (16, 16));
    assert!(img.variance.is_some());
}

#[test]
fn an_environment_map_scene_exports_checks_and_converges() {
    // The export names the map (absolute), its rotation and scale; a scene rebuilt from
    // the manifest renders bit-identically; `check` describes the map; `converge` varies
    // its sampling.
    let dir = tempfile::tempdir().unwrap();
    let p = |f: &str| dir.path().join(f).to_str().unwrap().to_string();
    let scene = root().join("scenes/spheres-under-sky.toml");
    let scene = scene.to_str().unwrap();
    let o = run(&["check", scene]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("environment map") && out.contains("quarry_01_1k.hdr (1024x512, rotate -60°"),
        "{out}"
    );
    let o = run(&["export", scene, "-o", &p("export")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(p("export/manifest.json")).unwrap()).unwrap();
    let env = &manifest["environment_map"];
    assert!(
        Path::new(env["file"].as_str().unwrap()).is_absolute(),
        "{env}"
    );
    assert_eq!(
        (env["rotate"].as_f64(), env["scale"].as_f64()),
        (Some(-60.0), Some(1.0))
    );
    let mut toml = format!(
        "version = 1\n[camera]\nlook_from = [0, 1.4, 6]\nlook_at = [0, 0.7, 0]\nfov = 40\n\
         [environment]\nmap = {}\nrotate = {}\nscale = {}\n",
        env["file"], env["rotate"], env["scale"]
    );
    let meshes = manifest["meshes"].as_array().unwrap();
    for (i, m) in meshes.iter().enumerate() {
        toml += &format!("[materials.m{i}]\n");
        for (k, v) in m["material"].as_object().unwrap() {
            toml += &format!("{k} = {v}\n");
        }
    }
    for (i, m) in meshes.iter().enumerate() {
        let file = Path::new(&p("export")).join(m["file"].as_str().unwrap());
        toml += &format!(
            "[[shapes]]\ntype = \"mesh\"\nfile = {}\nmaterial = \"m{i}\"\n",
            serde_json::Value::from(file.to_str().unwrap())
        );
    }
    std::fs::write(p("reimported.toml"), toml).unwrap();
    let images: Vec<_> = [scene.to_string(), p("reimported.toml")]
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let out = p(&format!("{i}.exr"));
            // The manifest carries the content, not the render settings: the same
            // maximum depth for both (the scene's 8, against a rebuilt scene's default).
            let o = run(&[
                "render",
                s,
                "--spp",
                "4",
                "--res",
                "32x18",
                "--max-depth",
                "8",
                "-q",
                "-o",
                &out,
            ]);
            assert!(o.status.success(), "{}", stderr(&o));
            renderer::film::read_exr(Path::new(&out)).unwrap()
        })
        .collect();
    assert!(
        images[0].pixels == images[1].pixels,
        "the re-imported scene renders differently"
    );
    let o = run(&[
        "render",
        scene,
        "--spp",
        "32",
        "--res",
        "16x9",
        "--variance",
        "-q",
        "-o",
        &p("ref.exr"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run(&[
        "converge",
        scene,
        "--reference",
        &p("ref.exr"),
        "--res",
        "16x9",
        "--spp-ladder",
        "1,2",
        "--runs",
        "2",
        "--vary",
        "env_sampling=importance,uniform",
        "-o",
        &p("conv"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let fit = std::fs::read_to_string(p("conv/fit.json")).unwrap();
    assert!(fit.contains("env_sampling=uniform"), "{fit}");
    let o = run(&[
        "converge",
        scene,
        "--reference",
        &p("ref.exr"),
        "--res",
        "16x9",
        "--vary",
        "env_sampling=cosine",
        "-o",
        &p("conv2"),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

/// A binary little-endian PLY as written by `ember export`: the vertex property names and
/// the vertices' values (every vertex property is a float).
fn read_exported_ply(path: &Path) -> (Vec<String>, Vec<Vec<f32>>) {
    let bytes = std::fs::read(path).unwrap();
    let end = b"end_header\n";
    let at = bytes
        .windows(end.len())
        .position(|w| w == end)
        .expect("a PLY header");
    let header = std::str::from_utf8(&bytes[..at]).unwrap();
    assert!(
        header.contains("format binary_little_endian 1.0"),
        "{header}"
    );
    let (mut props, mut vertices, mut in_vertex) = (Vec::new(), 0, false);
    for line in header.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            ["element", "vertex", n] => (vertices, in_vertex) = (n.parse().unwrap(), true),
            ["element", ..] => in_vertex = false,
            ["property", "float", name] if in_vertex => props.push(name.to_string()),
            _ => {}
        }
    }
    let body = &bytes[at + end.len()..];
    let values = (0..vertices)
        .map(|v| {
            (0..props.len())
                .map(|p| {
                    let o = (v * props.len() + p) * 4;
                    f32::from_le_bytes(body[o..o + 4].try_into().unwrap())
                })
                .collect()
        })
        .collect();
    (props, values)
}

#[test]
fn export_names_textures_and_writes_texture_coordinates() {
    // The cut-outs scene has a colour texture (the floor), an alpha cut-out (the fence) and
    // a normal map (the sphere): the manifest names each image with how Ember reads it,
    // the PLY files carry `u v`, and a scene rebuilt from the export renders bit for bit
    // as the original (same coordinates, textures, maps).
    let dir = tempfile::tempdir().unwrap();
    let scene = root().join("scenes/cut-outs/cut-outs.toml");
    let export = dir.path().join("export");
    let manifest = export_manifest(&scene, &export);
    let meshes = manifest["meshes"].as_array().unwrap();
    let textures = root().join("scenes/cut-outs").canonicalize().unwrap();
    let file = |name: &str| serde_json::Value::from(textures.join(name).to_str().unwrap());
    let floor = &meshes[0];
    let tiles = &floor["material"]["reflectance"];
    assert_eq!(tiles["file"], file("tiles.png"), "{floor}");
    assert_eq!(
        (&tiles["srgb"], &tiles["scale"], &tiles["wrap"]),
        (&true.into(), &1.0.into(), &"repeat".into()),
        "{tiles}"
    );
    assert!(tiles.get("channel").is_none(), "{tiles}");
    let fence = meshes.iter().find(|m| m["name"] == "fence").unwrap();
    let alpha = &fence["alpha"];
    assert_eq!(alpha["file"], file("fence-mask.png"), "{fence}");
    assert_eq!(alpha["srgb"], false, "{alpha}");
    assert!(alpha["channel"].is_string(), "{alpha}");
    let sphere = meshes
        .iter()
        .find(|m| m.get("normal_map").is_some())
        .expect("the sphere's normal map");
    assert_eq!(sphere["normal_map"]["file"], file("bumps-normal.png"));
    assert_eq!(sphere["normal_map"]["srgb"], false);
    assert!(meshes.iter().all(|m| m["uvs"] == true));
    // The floor quad's corners carry (0,0), (1,0), (1,1), (0,1), in Ember's convention.
    let (props, verts) = read_exported_ply(&export.join(floor["file"].as_str().unwrap()));
    assert_eq!(props, ["x", "y", "z", "u", "v"]);
    let uv_at = |p: [f32; 3]| {
        let v = verts.iter().find(|v| v[..3] == p).expect("a corner");
        [v[3], v[4]]
    };
    assert_eq!(uv_at([-3.0, 0.0, 3.0]), [0.0, 0.0]);
    assert_eq!(uv_at([3.0, 0.0, 3.0]), [1.0, 0.0]);
    assert_eq!(uv_at([3.0, 0.0, -3.0]), [1.0, 1.0]);
    assert_eq!(uv_at([-3.0, 0.0, -3.0]), [0.0, 1.0]);
    // Rebuilt from the manifest: texture tables become TOML inline tables.
    let value = |v: &serde_json::Value| match v {
        serde_json::Value::Object(t) => {
            let mut s = format!("{{ texture = {}", t["file"]);
            for k in ["srgb", "scale", "wrap", "channel"] {
                if let Some(x) = t.get(k) {
                    s += &format!(", {k} = {x}");
                }
            }
            s + " }"
        }
        other => other.to_string(),
    };
    let mut toml = String::from(
        "version = 1\n[camera]\nlook_from = [0, 1.6, 4.5]\nlook_at = [0, 0.6, 0]\nfov = 45\n\
         [environment]\nradiance = [0.05, 0.06, 0.08]\n",
    );
    for (i, m) in meshes.iter().enumerate() {
        toml += &format!("[materials.m{i}]\n");
        let material = m["material"].as_object().unwrap();
        for (k, v) in material {
            // The manifest's names are the BSDF's (F0, GGX α), the scene file's differ.
            let k = match (material["type"].as_str().unwrap(), k.as_str()) {
                ("glossy", "f0") => "specular",
                (_, "alpha") => "roughness",
                (_, k) => k,
            };
            toml += &format!("{k} = {}\n", value(v));
        }
        for k in ["alpha", "normal_map", "bump_map"] {
            if let Some(v) = m.get(k) {
                toml += &format!("{k} = {}\n", value(v));
            }
        }
    }
    for (i, m) in meshes.iter().enumerate() {
        toml += &format!(
            "[[shapes]]\ntype = \"mesh\"\nfile = {}\nmaterial = \"m{i}\"\n",
            serde_json::Value::from(export.join(m["file"].as_str().unwrap()).to_str().unwrap())
        );
        if !m["emission"].is_null() {
            toml += &format!(
                "emission = {}\ntwo_sided = {}\n",
                m["emission"], m["two_sided"]
            );
        }
    }
    let reimported = dir.path().join("reimported.toml");
    std::fs::write(&reimported, toml).unwrap();
    assert_renders_alike(dir.path(), &scene, &reimported, "40x30");
}

#[test]
fn normal_map_conventions_are_read_from_the_scene_and_exported() {
    // `normal_maps` on a mesh shape sets the convention of its MTL's `norm` maps,
    // `convention` in a `normal_map` table that of the map; the default is OpenGL's, and
    // `convention` on any other texture is refused.
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::copy(
        root().join("scenes/cut-outs/bumps-normal.png"),
        d.join("n.png"),
    )
    .unwrap();
    std::fs::write(
        d.join("quad.obj"),
        "mtllib quad.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
         usemtl bumpy\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n",
    )
    .unwrap();
    std::fs::write(
        d.join("quad.mtl"),
        "newmtl bumpy\nKd 0.5 0.5 0.5\nnorm n.png\n",
    )
    .unwrap();
    let export = |toml: &str| {
        let scene = d.join("s.toml");
        let camera = "[camera]\nlook_from = [0.5, 0.5, 2]\nlook_at = [0.5, 0.5, 0]\n";
        std::fs::write(&scene, format!("version = 1\n{camera}{toml}")).unwrap();
        let out = d.join("export");
        let o = run(&[
            "export",
            scene.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ]);
        if !o.status.success() {
            return Err(stderr(&o));
        }
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap())
                .unwrap();
        Ok(m["meshes"][0]["normal_map"]["convention"].clone())
    };
    let mesh = "[[shapes]]\ntype = \"mesh\"\nfile = \"quad.obj\"\n";
    assert_eq!(export(mesh).unwrap(), "opengl");
    let directx = format!("{mesh}normal_maps = \"directx\"\n");
    assert_eq!(export(&directx).unwrap(), "directx");
    let table = "[materials.m]\ntype = \"diffuse\"\n\
                 normal_map = { texture = \"n.png\", convention = \"directx\" }\n\
                 [[shapes]]\ntype = \"quad\"\ncorners = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]\n\
                 material = \"m\"\n";
    assert_eq!(export(table).unwrap(), "directx");
    let wrong = table.replace("normal_map", "reflectance");
    let e = export(&wrong).unwrap_err();
    assert!(
        e.contains("`convention` applies to `normal_map` only") && e.contains("s.toml"),
        "{e}"
    );
    let e = export(&format!("{mesh}normal_maps = \"sideways\"\n")).unwrap_err();
    assert!(e.contains("sideways") && e.contains("opengl"), "{e}");
}
