//! The Embree the tests run against is the one they were built for: the loaded library's
//! major version matches the headers the bindings came from (`cfg(embree3)` or
//! `cfg(embree4)`, set by build.rs), and, when `EMBER_EXPECT_EMBREE_MAJOR` is set (as
//! `scripts/test-embree4.sh` sets it to 4), the major version asked for.

use renderer::accel::embree::Device;

#[test]
fn loaded_embree_has_the_expected_major_version() {
    let version = Device::new("").expect("Embree device").version();
    let major = version / 10000;
    let compiled_for = if cfg!(embree4) { 4 } else { 3 };
    assert_eq!(
        major, compiled_for,
        "Embree {version} is loaded, but the bindings are for Embree {compiled_for}"
    );
    if let Ok(expected) = std::env::var("EMBER_EXPECT_EMBREE_MAJOR") {
        let expected: u32 = expected
            .parse()
            .expect("EMBER_EXPECT_EMBREE_MAJOR is a number");
        assert_eq!(
            major, expected,
            "Embree {version} is loaded, EMBER_EXPECT_EMBREE_MAJOR asks for {expected}"
        );
    }
}
