//! Ctrl-C and time limits: the render stops at a pass boundary and writes what it has,
//! with its true spp in the metadata; no temporary file is left behind.

use std::process::{Command, Stdio};

use crate::common;
use common::ember;
use renderer::testing::ImageStats;
use std::time::{Duration, Instant};

/// Standard errors allowed in the z-test of an interrupted image against a complete one.
const Z_MAX: f64 = 4.5;

/// The value of metadata key `ember.<key>` of an EXR written by `ember render`.
fn meta(img: &renderer::film::RgbImage, key: &str) -> String {
    let key = format!("ember.{key}");
    img.metadata
        .iter()
        .find(|(k, _)| *k == key)
        .map(|(_, v)| v.clone())
        .unwrap_or_else(|| panic!("no {key} in the image"))
}

/// Channel-averaged statistics of an EXR written with `--variance`.
fn stats_of(img: &renderer::film::RgbImage) -> ImageStats {
    let var = img.variance.as_ref().expect("written with --variance");
    ImageStats {
        pixel_mean: img
            .pixels
            .iter()
            .map(|c| c.element_sum() as f64 / 3.0)
            .collect(),
        // As ImageStats::of: the conservative bound for correlated channels.
        pixel_var: var.iter().map(|c| c.element_sum() as f64 / 3.0).collect(),
    }
}

fn spp_of(path: &std::path::Path) -> (u32, String) {
    let img = renderer::film::read_exr(path).unwrap();
    let get = |k: &str| {
        img.metadata
            .iter()
            .find(|(key, _)| key == k)
            .map(|(_, v)| v.clone())
            .unwrap()
    };
    (
        get("ember.spp").parse().unwrap(),
        get("ember.stopped_early"),
    )
}

#[test]
fn sigint_writes_the_passes_rendered_so_far() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("interrupted.exr");
    let child = ember()
        .args([
            "render",
            "--spp",
            "100000",
            "--res",
            "64x64",
            "--variance",
            "-q",
            "-o",
        ])
        .arg(&out)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let start = Instant::now();
    let result = child.wait_with_output().unwrap();
    assert!(
        start.elapsed() < Duration::from_secs(20),
        "did not stop promptly"
    );
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    let (spp, early) = spp_of(&out);
    assert!(spp > 0 && spp < 100_000, "spp {spp}");
    assert_eq!(early, "true");
    let leftovers = std::fs::read_dir(dir.path()).unwrap().count();
    assert_eq!(leftovers, 1, "only the image is left");

    // The interrupted image is an unbiased render of the scene: its mean agrees with a
    // complete render's (another seed, so that the two are independent; 256 spp, so that
    // a bias of about 2 % is beyond 4.5 standard errors).
    let complete = dir.path().join("complete.exr");
    let o = ember()
        .args([
            "render",
            "--spp",
            "256",
            "--res",
            "64x64",
            "--seed",
            "1",
            "--variance",
            "-q",
            "-o",
        ])
        .arg(&complete)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (a, b) = (
        renderer::film::read_exr(&out).unwrap(),
        renderer::film::read_exr(&complete).unwrap(),
    );
    let (sa, sb) = (stats_of(&a), stats_of(&b));
    let z = sa.z_against(&sb);
    assert!(
        z.abs() < Z_MAX,
        "interrupted at {spp} spp: mean {} ± {}, complete (256 spp): {} ± {} (z {z:.2})",
        sa.mean(),
        sa.standard_error(),
        sb.mean(),
        sb.standard_error()
    );
    assert!(sa.mean() > 0.05, "the image is not black: {}", sa.mean());
}

#[test]
fn time_limit_stops_at_a_pass_boundary() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("limited.exr");
    let start = Instant::now();
    let o = ember()
        .args(["render", "--time-limit", "1", "--res", "32x32", "-q", "-o"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(start.elapsed() < Duration::from_secs(15));
    let (spp, early) = spp_of(&out);
    assert!(spp > 0);
    assert_eq!(early, "true");
    // The render stops at the first pass boundary at or after the limit (passes are sized
    // to end near it), not before: its sampling loop took at least the limit.
    let img = renderer::film::read_exr(&out).unwrap();
    let render_time: f64 = meta(&img, "render_time_s").parse().unwrap();
    assert!(
        render_time >= 1.0,
        "stopped after {render_time} s ({spp} spp) with a 1 s limit"
    );
}
