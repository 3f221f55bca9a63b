//! Selects the Embree API the safe layer compiles against, from `embree-sys`'s `links`
//! metadata (`DEP_EMBREE_MAJOR`): `cfg(embree3)` or `cfg(embree4)`; and links the tests
//! with `--allow-shlib-undefined` under `EMBREE_ALLOW_SHLIB_UNDEFINED=1` (see
//! `embree-sys/build.rs`).
fn main() {
    println!("cargo:rerun-if-env-changed=EMBREE_ALLOW_SHLIB_UNDEFINED");
    if std::env::var("EMBREE_ALLOW_SHLIB_UNDEFINED").as_deref() == Ok("1") {
        println!("cargo:rustc-link-arg=-Wl,--allow-shlib-undefined");
    }
    println!("cargo::rustc-check-cfg=cfg(embree3)");
    println!("cargo::rustc-check-cfg=cfg(embree4)");
    println!("cargo:rerun-if-env-changed=DEP_EMBREE_MAJOR");
    match std::env::var("DEP_EMBREE_MAJOR").as_deref() {
        Ok("4") => println!("cargo:rustc-cfg=embree4"),
        Ok("3") => println!("cargo:rustc-cfg=embree3"),
        other => panic!("embree-sys exported no usable DEP_EMBREE_MAJOR ({other:?})"),
    }
}
