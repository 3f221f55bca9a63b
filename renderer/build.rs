//! Selects the Embree API the safe layer compiles against, from `embree-sys`'s `links`
//! metadata (`DEP_EMBREE_MAJOR`): `cfg(embree3)` or `cfg(embree4)`.
fn main() {
    println!("cargo::rustc-check-cfg=cfg(embree3)");
    println!("cargo::rustc-check-cfg=cfg(embree4)");
    println!("cargo:rerun-if-env-changed=DEP_EMBREE_MAJOR");
    match std::env::var("DEP_EMBREE_MAJOR").as_deref() {
        Ok("4") => println!("cargo:rustc-cfg=embree4"),
        Ok("3") => println!("cargo:rustc-cfg=embree3"),
        other => panic!("embree-sys exported no usable DEP_EMBREE_MAJOR ({other:?})"),
    }
}
