#!/usr/bin/env bash
# Renders every scene under scenes/ (whose meshes are present) at 40x40, 8 spp, on both
# backends, plus the bsdf/nee integrators and the Sobol sampler on a few, with the ember
# binary EMBER into OUTDIR. With a third argument BEFORE_DIR, compares every image with
# the one of the same name there and reports any that is not bit-identical (RMSE 0).
#
# Used during refactors that must not change images:
#   scripts/check-identical.sh /tmp/ember-before /tmp/before      # old binary
#   scripts/check-identical.sh target/release/ember /tmp/after /tmp/before
set -uo pipefail
ember=$1; out=$2; before=${3:-}
cd "$(dirname "$0")/.."
mkdir -p "$out"
name() { echo "$1" | tr '/' '_' | sed 's/.toml$//'; }
render() { "$ember" render "$@" --res 40x40 --spp 8 >/dev/null 2>&1; }
for s in $(find scenes -name '*.toml' | sort); do
  for a in embree bvh; do
    render "$s" --accel $a --threads 2 -o "$out/$(name "$s").$a.exr" || echo "skipped $s ($a): did not render"
  done
done
for i in bsdf nee; do
  for s in scenes/cornell-box/cornell-box-glossy.toml scenes/motion-rigid.toml scenes/shared/sponza-sky.toml; do
    render "$s" --integrator $i -o "$out/$(name "$s").$i.exr" || echo "skipped $s ($i)"
  done
done
render -o "$out/builtin.embree.exr"
render scenes/depth-of-field.toml --sampler sobol -o "$out/dof.sobol.exr"
render scenes/motion-camera-pan.toml --sampler sobol --accel bvh -o "$out/pan.sobol.exr"
[ -n "$before" ] || exit 0
bad=0; n=0
for f in "$before"/*.exr; do
  g="$out/$(basename "$f")"; n=$((n + 1))
  r=$("$ember" diff "$g" "$f" --metric rmse 2>&1)
  if [ "$r" != "rmse: 0.000000e0" ]; then echo "differs: $(basename "$f"): $r"; bad=$((bad + 1)); fi
done
echo "$n images compared, $bad differ"
[ "$bad" -eq 0 ]
