//! The farm path end to end with the built binary: pieces merge to the one-process image
//! bit for bit; merges refuse mixed and overlapping pieces and report missing samples;
//! SIGTERM writes a checkpoint and exits 75; a checkpoint survives `kill -9` and the
//! resumed render equals the uninterrupted one; a checkpoint of other settings is refused.

use crate::common;
use common::ember;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn run(dir: &Path, args: &[&str]) -> Output {
    ember().current_dir(dir).args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn render(dir: &Path, extra: &[&str], out: &str) -> Output {
    let mut args = vec!["render", "--res", "24x20", "--spp", "6", "-q", "-o", out];
    args.extend_from_slice(extra);
    let o = run(dir, &args);
    assert!(o.status.success(), "{}", stderr(&o));
    o
}

fn identical(dir: &Path, a: &str, b: &str) -> bool {
    run(dir, &["diff", "--exact", a, b]).status.success()
}

#[test]
fn merge_gives_the_one_process_image_and_refuses_bad_pieces() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    render(d, &[], "one.exr");
    render(d, &["--samples", "0..2"], "a.exr");
    render(d, &["--samples", "2..6", "--crop", "0,0,10,20"], "b.exr");
    render(
        d,
        &["--samples", "2..6", "--crop", "0.4166,0,1.0,1.0"],
        "c.exr",
    );
    let o = run(d, &["merge", "m.exr", "c.exr", "a.exr", "b.exr"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(identical(d, "m.exr", "one.exr"), "merged image differs");

    // A missing range is reported (and refused without --allow-partial).
    let o = run(d, &["merge", "p.exr", "a.exr", "b.exr"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("pixels [10, 24) × [0, 20): samples 2..6 missing"),
        "{}",
        stderr(&o)
    );
    assert!(!d.join("p.exr").exists());
    let o = run(d, &["merge", "p.exr", "a.exr", "b.exr", "--allow-partial"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let img = renderer::film::read_exr(&d.join("p.exr")).unwrap();
    assert!(
        img.metadata
            .contains(&("ember.spp_per_pixel".into(), "channel spp, 2..=6".into())),
        "{:?}",
        img.metadata
    );

    // Overlapping sample ranges on the same pixels.
    render(d, &["--samples", "1..3", "--crop", "5,5,8,8"], "o.exr");
    let o = run(d, &["merge", "x.exr", "a.exr", "b.exr", "c.exr", "o.exr"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("overlap") && stderr(&o).contains("samples 1..2"),
        "{}",
        stderr(&o)
    );

    // Pieces of other settings (seed) and of another scene.
    render(d, &["--samples", "2..6", "--seed", "9"], "s.exr");
    let o = run(d, &["merge", "x.exr", "a.exr", "s.exr"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("settings differs"), "{}", stderr(&o));
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/small-light.toml");
    render(d, &[scene.to_str().unwrap(), "--samples", "2..6"], "t.exr");
    let o = run(d, &["merge", "x.exr", "a.exr", "t.exr"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("scene content hash differs"),
        "{}",
        stderr(&o)
    );
    assert!(!d.join("x.exr").exists());
}

/// Starts a long checkpointed render and waits for its first checkpoint.
fn start_checkpointed(d: &Path, extra: &[&str]) -> (std::process::Child, std::path::PathBuf) {
    // One thread, 64x64 at 400 spp: about 3 s here, several passes of about 0.5 s, so the
    // render is still running well after its first checkpoint (0.3 s, after a whole pass)
    // even on a CPU three times faster.
    let mut args = vec![
        "render",
        "--threads",
        "1",
        "--res",
        "64x64",
        "--spp",
        "400",
        "--checkpoint",
        "0.3",
        "-q",
        "-o",
        "ck.exr",
    ];
    args.extend_from_slice(extra);
    let mut child = ember()
        .current_dir(d)
        .args(&args)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let ck = d.join("ck.checkpoint.exr");
    let start = Instant::now();
    while !ck.exists() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the render ended before its first checkpoint was seen"
        );
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no checkpoint was written"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    (child, ck)
}

#[test]
fn sigterm_writes_a_checkpoint_and_exits_75() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    let (child, ck) = start_checkpointed(d, &["--engine", "wavefront", "--accel", "bvh"]);
    std::fs::remove_file(&ck).unwrap();
    let kill = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(75), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("terminated: checkpoint at sample"),
        "{}",
        stderr(&o)
    );
    let p = renderer::farm::read_piece(&ck).expect("SIGTERM wrote the checkpoint");
    assert!(!p.is_complete() && p.film.spp() > 0);
    assert!(!d.join("ck.exr").exists(), "no output image after SIGTERM");
}

#[test]
fn kill_9_after_a_checkpoint_then_resume_gives_the_uninterrupted_image() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    for engine in ["path", "wavefront"] {
        let (mut child, ck) = start_checkpointed(d, &["--engine", engine]);
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        let held = renderer::farm::read_piece(&ck).unwrap().film.spp();
        let o = run(
            d,
            &[
                "render",
                "--res",
                "64x64",
                "--spp",
                "400",
                "--checkpoint",
                "0.3",
                "--resume",
                "--engine",
                engine,
                "-o",
                "ck.exr",
            ],
        );
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(
            stderr(&o).contains(&format!(
                "resuming from ck.checkpoint.exr at sample {held} "
            )),
            "{}",
            stderr(&o)
        );
        assert!(
            !ck.exists(),
            "the checkpoint is removed once the output is written"
        );
        let o = run(
            d,
            &[
                "render",
                "--res",
                "64x64",
                "--spp",
                "400",
                "--engine",
                engine,
                "-q",
                "-o",
                "whole.exr",
            ],
        );
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(
            identical(d, "ck.exr", "whole.exr"),
            "{engine}: resumed image differs"
        );
        std::fs::remove_file(d.join("ck.exr")).unwrap();
    }
}

#[test]
fn a_checkpoint_of_other_settings_is_refused() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    let (mut child, ck) = start_checkpointed(d, &[]);
    child.kill().unwrap();
    child.wait().unwrap();
    let o = run(
        d,
        &[
            "render",
            "--res",
            "64x64",
            "--spp",
            "400",
            "--max-depth",
            "3",
            "--resume",
            "-q",
            "-o",
            "ck.exr",
        ],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("settings differs"), "{}", stderr(&o));
    assert!(ck.exists(), "the refused checkpoint is left alone");
}

#[test]
fn frames_render_one_file_each_and_pieces_of_other_frames_do_not_merge() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    std::fs::write(
        d.join("anim.toml"),
        r#"version = 1
[render]
resolution = [16, 16]
spp = 4
max_depth = 1
[camera]
look_from = [0, 0, 1]
look_at = [0, 0, 0]
fov = 90
[animation]
frames = 3
[materials.black]
type = "diffuse"
reflectance = 0
[[shapes]]
type = "quad"
corners = [[-0.25, -0.5, 0], [0.25, -0.5, 0], [0.25, 0.5, 0], [-0.25, 0.5, 0]]
material = "black"
emission = [1, 1, 1]
motion = [{ translate = [-1, 0, 0] }, { translate = [1, 0, 0] }]
"#,
    )
    .unwrap();
    let o = run(
        d,
        &["render", "anim.toml", "--frames", "0..3", "-o", "f.exr"],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("####"), "{}", stderr(&o));
    let o = run(
        d,
        &[
            "render",
            "anim.toml",
            "--frames",
            "0..3",
            "-q",
            "-o",
            "f_##.exr",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    for k in 0..3 {
        let img = renderer::film::read_exr(&d.join(format!("f_{k:02}.exr"))).unwrap();
        let shutter = format!("{}..{}", k as f32 / 3.0, (k as f32 + 0.5) / 3.0);
        assert!(img
            .metadata
            .contains(&("ember.frame".into(), k.to_string())));
        assert!(
            img.metadata
                .contains(&("ember.shutter".into(), shutter.clone())),
            "{shutter}: {:?}",
            img.metadata
        );
    }
    let o = run(d, &["render", "anim.toml", "--frame", "3", "-o", "x.exr"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    run(
        d,
        &[
            "render",
            "anim.toml",
            "--frame",
            "1",
            "--samples",
            "0..2",
            "-q",
            "-o",
            "a.exr",
        ],
    );
    run(
        d,
        &[
            "render",
            "anim.toml",
            "--frame",
            "2",
            "--samples",
            "2..4",
            "-q",
            "-o",
            "b.exr",
        ],
    );
    let o = run(d, &["merge", "m.exr", "a.exr", "b.exr"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("frame differs"), "{}", stderr(&o));
}
