//! The bad-input corpus (`tests/bad-inputs/`): every file is checked and rendered by the
//! `ember` binary, and must give the exit code, message and location its first line
//! states (`# expect: exit=N location=L:C|none message="..."` or `warning="..."`), and
//! never a panic.

use std::path::PathBuf;

use crate::common;
use common::ember;

fn field<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let start = header.find(&format!("{key}="))? + key.len() + 1;
    let rest = &header[start..];
    if let Some(quoted) = rest.strip_prefix('"') {
        quoted.find('"').map(|end| &quoted[..end])
    } else {
        rest.split_whitespace().next()
    }
}

#[test]
fn every_bad_input_gives_its_clear_error() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/bad-inputs");
    let out = tempfile::tempdir().unwrap();
    let mut n = 0;
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    for scene in files {
        let text = std::fs::read_to_string(&scene).unwrap();
        let header = text.lines().next().unwrap_or_default();
        assert!(
            header.starts_with("# expect:"),
            "{}: no expectation line",
            scene.display()
        );
        let exit: i32 = field(header, "exit").unwrap().parse().unwrap();
        let name = scene.file_name().unwrap().to_string_lossy().into_owned();
        let image = out.path().join(format!("{name}.exr"));
        for args in [
            vec!["check".to_string(), scene.display().to_string()],
            vec![
                "render".into(),
                scene.display().to_string(),
                "--spp".into(),
                "1".into(),
                "--res".into(),
                "8x8".into(),
                "-q".into(),
                "-o".into(),
                image.display().to_string(),
            ],
        ] {
            let o = ember().args(&args).output().unwrap();
            let stderr = String::from_utf8_lossy(&o.stderr);
            let stdout = String::from_utf8_lossy(&o.stdout);
            assert!(!stderr.contains("panicked"), "{name}: panic: {stderr}");
            assert_eq!(
                o.status.code(),
                Some(exit),
                "{name} ({}): {stderr}",
                args[0]
            );
            if let Some(msg) = field(header, "message") {
                assert!(
                    stderr.contains(msg),
                    "{name}: expected `{msg}` in: {stderr}"
                );
                assert_eq!(
                    stderr.matches("error:").count(),
                    1,
                    "{name}: one error message: {stderr}"
                );
            }
            match field(header, "location") {
                Some("none") | None => {}
                Some(loc) => {
                    // `L:C` is in the scene file; `FILE:L:C` in another (an MTL).
                    let want = if loc.starts_with(|c: char| c.is_ascii_digit()) {
                        format!("{name}:{loc}")
                    } else {
                        loc.to_string()
                    };
                    assert!(
                        stderr.contains(&want),
                        "{name}: expected location `{want}` in: {stderr}"
                    );
                }
            }
            if let Some(w) = field(header, "warning") {
                let all = format!("{stdout}{stderr}");
                assert!(all.contains(w), "{name}: expected warning `{w}` in: {all}");
            }
            if args[0] == "render" {
                assert_eq!(
                    image.exists(),
                    exit == 0,
                    "{name}: image written iff the render succeeded"
                );
            }
        }
        n += 1;
    }
    assert!(n >= 20, "only {n} cases");
}
