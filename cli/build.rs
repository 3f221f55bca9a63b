//! Links the command line's own test binary with `--allow-shlib-undefined` under
//! `EMBREE_ALLOW_SHLIB_UNDEFINED=1`, as `embree-sys/build.rs` explains: it links Embree
//! through `renderer`.
fn main() {
    println!("cargo:rerun-if-env-changed=EMBREE_ALLOW_SHLIB_UNDEFINED");
    if std::env::var("EMBREE_ALLOW_SHLIB_UNDEFINED").as_deref() == Ok("1") {
        println!("cargo:rustc-link-arg=-Wl,--allow-shlib-undefined");
    }
}
