//! Ctrl-C and time limits: the render stops at a pass boundary and writes what it has,
//! with its true spp in the metadata; no temporary file is left behind.

use std::process::{Command, Stdio};

mod common;
use common::ember;
use std::time::{Duration, Instant};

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
        .args(["render", "--spp", "100000", "--res", "64x64", "-q", "-o"])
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
}
