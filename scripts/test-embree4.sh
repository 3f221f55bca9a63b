#!/usr/bin/env bash
# Runs the whole test suite against Embree 4 (Debian 13's 4.3.3), on a Debian 12 machine
# whose system Embree is 3.13.
#
# scripts/fetch-embree4.sh downloads Debian 13's Embree 4 and the newer glibc/libstdc++ it
# needs into a private folder. We then build with bindings generated from those headers
# (EMBREE_INCLUDE_DIR / EMBREE_LIB_DIR), link with --allow-shlib-undefined (libembree4's
# newer glibc/libstdc++ symbols resolve at run time; EMBREE_ALLOW_SHLIB_UNDEFINED=1, read by
# the build scripts, so that no dependency is rebuilt), and run every test binary, and the
# `ember` binary the CLI tests start, through that folder's dynamic loader (a cargo target
# runner). The build goes to EMBREE4_TARGET_DIR (default target/embree4, which keeps the
# Embree 3 build intact; CI passes `target`, so that only embree-sys and the crates above it
# are rebuilt).
#
# The loaded Embree must report version 4.x: EMBER_EXPECT_EMBREE_MAJOR=4 makes the test
# `embree_version` fail otherwise (a build that silently fell back to the system's Embree 3
# would pass every other test). Clippy runs here too, since `cfg(embree4)` code is linted
# only in this configuration.
#
# Usage: scripts/test-embree4.sh [extra cargo test arguments, e.g. a test name filter]
set -euo pipefail
cd "$(dirname "$0")/.."

# Captured first: inside `eval "$(...)"` a failed fetch would go unnoticed (eval of an
# empty string succeeds).
if ! fetched="$(scripts/fetch-embree4.sh)"; then
    echo "test-embree4: fetching Embree 4 failed" >&2
    exit 1
fi
eval "$fetched"
if [[ "${EMBREE4_VERSION:-}" != 4.* ]]; then
    echo "test-embree4: the fetched headers are Embree '${EMBREE4_VERSION:-}', not 4.x" >&2
    exit 1
fi
export EMBREE_INCLUDE_DIR EMBREE_LIB_DIR
export EMBER_EXPECT_EMBREE_MAJOR=4
unset EMBREE_DIR
export CARGO_TARGET_DIR="${EMBREE4_TARGET_DIR:-${CARGO_TARGET_DIR:-target}/embree4}"
export EMBREE_ALLOW_SHLIB_UNDEFINED=1
export CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUNNER="$EMBREE4_LD_SO --library-path $EMBREE4_LIBRARY_PATH"

echo "test-embree4: Embree $EMBREE4_VERSION from $EMBREE4_ROOT" >&2
# The whole workspace, so that features unify as in the Embree 3 build and no dependency
# is rebuilt (selecting packages with -p changes the unified features).
cargo clippy --workspace --all-targets -- -D warnings
cargo test --workspace "$@"
