//! Gives the `ember` binary (and the end-to-end tests that run it) an rpath to the Embree
//! library when `embree-sys` found it outside the loader's default paths, so `ember` runs
//! without `LD_LIBRARY_PATH`. The information comes from `embree-sys`'s `links = "embree"`
//! metadata: `DEP_EMBREE_LIB_DIR` and `DEP_EMBREE_SYSTEM`. Under
//! `EMBREE_ALLOW_SHLIB_UNDEFINED=1` it links them with `--allow-shlib-undefined` (see
//! `embree-sys/build.rs`).
fn main() {
    println!("cargo:rerun-if-env-changed=EMBREE_ALLOW_SHLIB_UNDEFINED");
    if std::env::var("EMBREE_ALLOW_SHLIB_UNDEFINED").as_deref() == Ok("1") {
        println!("cargo:rustc-link-arg=-Wl,--allow-shlib-undefined");
    }
    println!("cargo:rerun-if-env-changed=DEP_EMBREE_LIB_DIR");
    println!("cargo:rerun-if-env-changed=DEP_EMBREE_SYSTEM");
    let system = std::env::var("DEP_EMBREE_SYSTEM").map_or(true, |s| s == "1");
    if let (false, Ok(dir)) = (system, std::env::var("DEP_EMBREE_LIB_DIR")) {
        println!("cargo:rustc-link-arg-bins=-Wl,-rpath,{dir}");
        println!("cargo:rustc-link-arg-tests=-Wl,-rpath,{dir}");
    }
}
