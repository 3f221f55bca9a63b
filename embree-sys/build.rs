//! Finds the installed Embree (4 or 3), links it, and generates the bindings with bindgen
//! from *its* headers: struct layouts depend on the installed `rtcore_config.h`, so nothing
//! is vendored.
//!
//! Discovery order (the first that yields a header wins):
//! 1. `EMBREE_INCLUDE_DIR` + `EMBREE_LIB_DIR`, or `EMBREE_DIR` (`include/`, `lib/` or `lib64/`);
//! 2. pkg-config: `embree4`, then `embree3`;
//! 3. system paths: `/usr/include/embree4`, `/usr/include/embree3`, `/usr/local/include/...`.
//!
//! Exported to dependants through `links = "embree"` (seen as `DEP_EMBREE_*`):
//! `VERSION` (e.g. `3.13.5`), `MAJOR` (`3` or `4`), `INCLUDE`, `LIB_DIR`, and `SYSTEM`
//! (`1` when the library lives in a default linker path, so no rpath is needed).

use std::env;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

/// Library directories the dynamic loader searches without help (Debian multiarch included).
const SYSTEM_LIB_DIRS: &[&str] = &[
    "/usr/lib/x86_64-linux-gnu",
    "/lib/x86_64-linux-gnu",
    "/usr/lib/aarch64-linux-gnu",
    "/lib/aarch64-linux-gnu",
    "/usr/lib",
    "/lib",
    "/usr/lib64",
    "/lib64",
];

/// Where an Embree install was found.
struct Found {
    /// Directory that contains `embree3/` or `embree4/`.
    include_dir: PathBuf,
    /// Directory with `libembree{3,4}.so`, if known (None: rely on the linker's defaults).
    lib_dir: Option<PathBuf>,
    major: u32,
    how: String,
}

/// Reads an environment variable and asks Cargo to rerun when it changes; also tries the
/// `TARGET`-prefixed name as the openssl-sys crate does.
fn env_var(name: &str) -> Option<String> {
    let target = env::var("TARGET").unwrap_or_default().replace('-', "_");
    let prefixed = format!("{target}_{name}");
    println!("cargo:rerun-if-env-changed={name}");
    println!("cargo:rerun-if-env-changed={prefixed}");
    env::var(&prefixed)
        .ok()
        .or_else(|| env::var(name).ok())
        .filter(|v| !v.is_empty())
}

/// The major version whose header lives below `include_dir`, preferring Embree 4.
fn major_in(include_dir: &Path) -> Option<u32> {
    [4, 3]
        .into_iter()
        .find(|m| include_dir.join(format!("embree{m}/rtcore.h")).is_file())
}

fn from_env(tried: &mut Vec<String>) -> Option<Found> {
    let (inc, lib, how) = if let Some(inc) = env_var("EMBREE_INCLUDE_DIR") {
        let lib = env_var("EMBREE_LIB_DIR");
        (
            PathBuf::from(inc),
            lib.map(PathBuf::from),
            "EMBREE_INCLUDE_DIR",
        )
    } else if let Some(dir) = env_var("EMBREE_DIR") {
        let dir = PathBuf::from(dir);
        let lib = ["lib", "lib64", "lib/x86_64-linux-gnu"]
            .iter()
            .map(|l| dir.join(l))
            .find(|l| l.is_dir());
        (dir.join("include"), lib, "EMBREE_DIR")
    } else {
        tried.push("EMBREE_DIR / EMBREE_INCLUDE_DIR: not set".into());
        return None;
    };
    match major_in(&inc) {
        Some(major) => Some(Found {
            include_dir: inc,
            lib_dir: lib,
            major,
            how: how.into(),
        }),
        None => {
            // A variable the user set that points nowhere is an error, not a fallback.
            fail(&[format!(
                "{how} is set, but {} holds neither embree4/rtcore.h nor embree3/rtcore.h",
                inc.display()
            )]);
        }
    }
}

fn from_pkg_config(tried: &mut Vec<String>) -> Option<Found> {
    for (name, major) in [("embree4", 4), ("embree3", 3)] {
        match pkg_config::Config::new()
            .cargo_metadata(false)
            .print_system_libs(false)
            .probe(name)
        {
            Ok(lib) => {
                let include_dir = lib
                    .include_paths
                    .iter()
                    .find(|p| major_in(p) == Some(major))
                    .cloned()
                    .or_else(|| {
                        // Some .pc files point at `include/embree4` itself.
                        lib.include_paths
                            .iter()
                            .filter_map(|p| p.parent())
                            .find(|p| major_in(p) == Some(major))
                            .map(Path::to_path_buf)
                    });
                if let Some(include_dir) = include_dir {
                    return Some(Found {
                        include_dir,
                        lib_dir: lib.link_paths.first().cloned(),
                        major,
                        how: format!("pkg-config {name}"),
                    });
                }
                tried.push(format!(
                    "pkg-config {name}: found, but no rtcore.h in its include paths"
                ));
            }
            Err(e) => tried.push(format!(
                "pkg-config {name}: {}",
                e.to_string().lines().next().unwrap_or("not found")
            )),
        }
    }
    None
}

fn from_system(tried: &mut Vec<String>) -> Option<Found> {
    for inc in [
        "/usr/include",
        "/usr/local/include",
        "/opt/homebrew/include",
    ] {
        let inc = PathBuf::from(inc);
        if let Some(major) = major_in(&inc) {
            let lib = ["/usr/local/lib", "/opt/homebrew/lib"]
                .iter()
                .map(PathBuf::from)
                .find(|l| inc.starts_with(l.parent().unwrap_or(l)) && has_lib(l, major));
            return Some(Found {
                include_dir: inc,
                lib_dir: lib,
                major,
                how: "system path".into(),
            });
        }
        tried.push(format!("{}/embree{{4,3}}/rtcore.h: absent", inc.display()));
    }
    None
}

fn has_lib(dir: &Path, major: u32) -> bool {
    dir.join(format!("libembree{major}.so")).exists()
        || dir.join(format!("libembree{major}.dylib")).exists()
}

fn fail(tried: &[String]) -> ! {
    let mut msg = String::from(
        "\n\nembree-sys: could not find Intel Embree (3.13 or 4.x).\n\nTried, in order:\n",
    );
    for t in tried {
        let _ = writeln!(msg, "  - {t}");
    }
    msg.push_str(
        "\nOn Debian or Ubuntu install the headers, the library and bindgen's libclang:\n\
         \n    apt-get install libembree-dev libclang-dev\n\
         \nOr point the build at another install:\n\
         \n    EMBREE_DIR=/path/to/embree            (uses include/ and lib/)\n\
         \n    EMBREE_INCLUDE_DIR=... EMBREE_LIB_DIR=...\n\n",
    );
    let _ = writeln!(
        msg,
        "host {}, target {}",
        env::var("HOST").unwrap_or_default(),
        env::var("TARGET").unwrap_or_default()
    );
    panic!("{msg}");
}

/// Reads `RTC_VERSION_STRING` from the installed `rtcore_config.h`.
fn version_string(found: &Found) -> String {
    let cfg = found
        .include_dir
        .join(format!("embree{}/rtcore_config.h", found.major));
    println!("cargo:rerun-if-changed={}", cfg.display());
    fs::read_to_string(&cfg)
        .ok()
        .and_then(|text| {
            text.lines().find_map(|l| {
                let rest = l.trim().strip_prefix("#define RTC_VERSION_STRING")?;
                Some(rest.trim().trim_matches('"').to_string())
            })
        })
        .unwrap_or_else(|| format!("{}.unknown", found.major))
}

/// With `EMBREE_ALLOW_SHLIB_UNDEFINED=1`, links this crate's tests with
/// `--allow-shlib-undefined`: an Embree built against a newer C library than the build
/// machine's (Debian 13's Embree 4 on Debian 12, `scripts/test-embree4.sh`) then links,
/// and its newer symbols are resolved by the loader it runs under. The packages that link
/// binaries above this one (`renderer`, `ember-cli`, `ember`) read the same variable.
/// A build-script setting rather than `RUSTFLAGS`, which would rebuild every dependency.
fn allow_shlib_undefined() {
    if env_var("EMBREE_ALLOW_SHLIB_UNDEFINED").as_deref() == Some("1") {
        println!("cargo:rustc-link-arg=-Wl,--allow-shlib-undefined");
    }
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo::rustc-check-cfg=cfg(embree4)");
    println!("cargo::rustc-check-cfg=cfg(embree3)");
    allow_shlib_undefined();

    let mut tried = Vec::new();
    let found = from_env(&mut tried)
        .or_else(|| from_pkg_config(&mut tried))
        .or_else(|| from_system(&mut tried))
        .unwrap_or_else(|| fail(&tried));
    let version = version_string(&found);
    let major = found.major;

    // --- link ---
    let system = match &found.lib_dir {
        Some(dir) => {
            if !has_lib(dir, major) && !dir.join(format!("libembree{major}.so.{major}")).exists() {
                fail(&[format!(
                    "found headers for Embree {version} via {}, but {} holds no libembree{major}.so",
                    found.how,
                    dir.display()
                )]);
            }
            let system = SYSTEM_LIB_DIRS
                .iter()
                .any(|s| Path::new(s) == dir.as_path());
            if !system {
                println!("cargo:rustc-link-search=native={}", dir.display());
            }
            system
        }
        None => true,
    };
    println!("cargo:rustc-link-lib=dylib=embree{major}");
    println!("cargo:rustc-cfg=embree{major}");

    // --- metadata for dependants (DEP_EMBREE_*) ---
    println!("cargo:version={version}");
    println!("cargo:major={major}");
    println!("cargo:include={}", found.include_dir.display());
    if let Some(dir) = &found.lib_dir {
        println!("cargo:lib_dir={}", dir.display());
    }
    println!("cargo:system={}", u8::from(system));

    // --- bindings ---
    let out = PathBuf::from(env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    let wrapper = out.join("wrapper.h");
    fs::write(&wrapper, format!("#include <embree{major}/rtcore.h>\n"))
        .expect("OUT_DIR is writable");
    // Optional struct members follow the install's configuration.
    let config = fs::read_to_string(
        found
            .include_dir
            .join(format!("embree{major}/rtcore_config.h")),
    )
    .unwrap_or_default();
    println!("cargo::rustc-check-cfg=cfg(embree_instance_array)");
    if config.contains("#define RTC_GEOMETRY_INSTANCE_ARRAY") {
        println!("cargo:rustc-cfg=embree_instance_array");
    }

    let builder = bindgen::Builder::default()
        .header(wrapper.to_string_lossy())
        .clang_arg(format!("-I{}", found.include_dir.display()))
        .allowlist_function("rtc.*")
        .allowlist_type("RTC.*")
        .allowlist_var("RTC.*")
        .rustified_enum("RTC(Format|BufferType|GeometryType|Error|BuildQuality|DeviceProperty)")
        .bitfield_enum("RTC.*Flags")
        .size_t_is_usize(true)
        .layout_tests(true)
        .derive_default(true)
        .generate_comments(false);
    // bindgen panics (rather than failing) when it cannot load libclang: turn that into
    // the same helpful message.
    let bindings =
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(move || builder.generate()))
            .unwrap_or_else(|_| {
                fail(&[format!(
                    "Embree {version} headers found in {}, but bindgen could not load libclang. \
                 Install it (apt-get install libclang-dev) or set LIBCLANG_PATH.",
                    found.include_dir.display()
                )])
            });
    let bindings = match bindings {
        Ok(b) => b,
        Err(e) => fail(&[format!(
            "Embree {version} headers found via {} in {}, but bindgen failed: {e}. \
             Is libclang installed (apt-get install libclang-dev), or LIBCLANG_PATH set?",
            found.how,
            found.include_dir.display()
        )]),
    };
    bindings
        .write_to_file(out.join("bindings.rs"))
        .expect("OUT_DIR is writable");
    // Visible with `cargo build -vv`.
    println!("embree-sys: using Embree {version} via {}", found.how);
}
