#!/usr/bin/env bash
# Runs the whole test suite against Embree 4 (Debian 13's 4.3.3), on a Debian 12 machine
# whose system Embree is 3.13.
#
# scripts/fetch-embree4.sh downloads Debian 13's Embree 4 and the newer glibc/libstdc++ it
# needs into a private folder. We then build with bindings generated from those headers
# (EMBREE_INCLUDE_DIR / EMBREE_LIB_DIR), link with --allow-shlib-undefined (libembree4's
# newer glibc/libstdc++ symbols resolve at run time), and run every test binary, and the
# `ember` binary the CLI tests start, through that folder's dynamic loader (a cargo target
# runner). A separate target directory keeps the Embree 3 build intact.
#
# Usage: scripts/test-embree4.sh [extra cargo test arguments]
set -euo pipefail
cd "$(dirname "$0")/.."

eval "$(scripts/fetch-embree4.sh)"
export EMBREE_INCLUDE_DIR EMBREE_LIB_DIR
unset EMBREE_DIR
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target}/embree4"
export RUSTFLAGS="${RUSTFLAGS:-} -C link-arg=-Wl,--allow-shlib-undefined"
export CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUNNER="$EMBREE4_LD_SO --library-path $EMBREE4_LIBRARY_PATH"

echo "test-embree4: Embree $EMBREE4_VERSION from $EMBREE4_ROOT" >&2
cargo test --workspace "$@"
