#!/usr/bin/env bash
# The long-ladder slope check of the README: relative RMSE against spp for the unbiased
# estimators on the two scenes whose error is heavy-tailed (the mirror box's caustics, the
# small light), far enough into the asymptotic regime that the slope is −0.5.
#
# Usage: scripts/slope-study.sh [OUT_DIR]     (default target/slopes)
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-target/slopes}"
mkdir -p "$out"
cargo build --release -q
ember=./target/release/ember
for s in cornell-box/cornell-box-mirror.toml small-light.toml; do
    name=$(basename "$s" .toml)
    [ -f "$out/$name-ref.exr" ] || "$ember" render "scenes/$s" --res 32x32 --spp 65536 --sampler independent --variance -q -o "$out/$name-ref.exr"
    "$ember" converge "scenes/$s" --reference "$out/$name-ref.exr" --res 32x32 --sampler independent \
        --spp-ladder 16,32,64,128,256,512,1024,2048 --runs 8 --vary integrator=nee,mis -o "$out/$name" | sed "s/^/$name: /"
done
