#!/usr/bin/env bash
# thread-scaling.sh - how Ember's render scales from 1 to 2 threads, against two
# independent 1-thread processes run side by side on the same machine.
#
# Usage (from the repository root, after `cargo build --release`):
#   scripts/thread-scaling.sh [ROUNDS]        (default 7)
#
# Each round renders the scene three ways, one after another: one process with 1
# thread, one process with 2 threads, and two 1-thread processes at once. The pair's
# summed rate is what two cores give the same work with nothing shared but the
# machine, so "two/pair" below 1 is a loss inside the process (shared state,
# allocation, the end of a pass), and "pair/one" below 2 a loss in the machine (shared
# caches, memory, the host). Rates are the renders' own M samples/s (render time, no
# load or build). Whichever process of the pair ends later renders its last part alone,
# which flatters the pair a little; at the default size that tail is a few per cent of a
# render. The medians over the rounds are printed last.
#
# Environment: EMBER_BIN (default target/release/ember), SCENE (default
# scenes/cornell-box.toml), ENGINE (default wavefront), RES (default 256x256),
# SPP (default 64), SAMPLER (default multijitter).
set -euo pipefail

rounds=${1:-7}
[[ $rounds =~ ^[1-9][0-9]*$ ]] || { echo "thread-scaling.sh: ROUNDS must be a positive number, not '$rounds'" >&2; exit 2; }
bin=${EMBER_BIN:-target/release/ember}
[[ -x $bin ]] || { echo "thread-scaling.sh: no executable $bin (cargo build --release)" >&2; exit 1; }
args=("${SCENE:-scenes/cornell-box.toml}" --res "${RES:-256x256}" --spp "${SPP:-64}"
    --sampler "${SAMPLER:-multijitter}" --engine "${ENGINE:-wavefront}")

out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT

# One render with $1 threads, its summary in $out/$2.log (shown if it fails).
render() {
    "$bin" render "${args[@]}" --threads "$1" -o "$out/$2.exr" 2> "$out/$2.log" \
        || { cat "$out/$2.log" >&2; return 1; }
}
rate() {
    local r
    r=$(grep -o '[0-9.]* M samples/s' "$out/$1.log" | awk '{print $1}')
    [[ -n $r ]] || { echo "thread-scaling.sh: no rate in the $1 render's summary" >&2; return 1; }
    echo "$r"
}

echo "round one_thread two_threads pair_sum two/one pair/one two/pair"
for r in $(seq 1 "$rounds"); do
    render 1 one
    render 2 two
    render 1 p1 & a=$!
    render 1 p2 & b=$!
    wait "$a"
    wait "$b"
    one=$(rate one)
    two=$(rate two)
    p1=$(rate p1)
    p2=$(rate p2)
    awk -v r="$r" -v o="$one" -v t="$two" -v p="$p1" -v q="$p2" \
        'BEGIN{printf "%d %.3f %.3f %.3f %.3f %.3f %.3f\n", r, o, t, p + q, t/o, (p + q)/o, t/(p + q)}' \
        | tee -a "$out/rounds"
done

# Medians of each column over the rounds.
median() {
    cut -d' ' -f"$1" "$out/rounds" | sort -n | awk '{v[NR] = $1}
        END {printf " %.3f", (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2}'
}
printf median
for c in 2 3 4 5 6 7; do median "$c"; done
echo
