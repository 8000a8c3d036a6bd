#!/usr/bin/env bash
# Where the CPU engine's render time goes, by function, sampled by `perf` (one thread, Crytek
# Sponza 1280×720 from the benchmark camera, 25 renders of `eyerays bench`): the samples of the
# packet walk, the packet shading, the eye rays and the band loop, and each one's share of the
# four (load, BVH build and the bench's check also run, and are left out). With SYM set, the
# hottest instructions of that function follow (`perf annotate`); with LINES=N as well, its
# samples by source line instead, through the outermost N inlined frames (`ci/perf-lines.py`;
# LINE_PREFIX keeps the chains under one line). Sample counts change with the machine's load;
# compare shares, or builds in alternating runs.
# Usage: ci/perf-cpu.sh BIN [bench flags…]   (e.g. SYM=packet_shade ci/perf-cpu.sh target/release/eyerays --no-textures;
#        SYM=packet_shade::shade::avx512 LINES=3 ci/perf-cpu.sh target/release/eyerays)
set -euo pipefail
b=$(realpath "$1")
shift
cd "$(dirname "$0")/.."
export EYERAYS_SCENE_PATH=${EYERAYS_SCENE_PATH:-$(cd .. && pwd)/shared/scenes}
command -v perf >/dev/null || { echo "perf is not installed" >&2; exit 1; }
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
perf record -q -o "$T/perf.data" -F 4000 "$b" bench scenes/crytek-sponza.toml --engine cpu \
  --threads 1 --repeats 25 --size 1280x720 "$@" >/dev/null 2>"$T/log" || { cat "$T/log" >&2; exit 1; }
perf report -i "$T/perf.data" --no-children --sort sym -g none --show-nr-samples 2>/dev/null |
  grep -E 'eyerays::cpu::(packet::packet_simd|packet_shade::shade|packet::eye_rays|trace_region_until)' |
  awk '{n[$NF]+=$2; t+=$2} END {for (s in n) printf "%8d samples %5.1f %%  %s\n", n[s], 100*n[s]/t, s}' |
  sort -rn
if [ -n "${SYM:-}" ]; then
  s=$(perf report -i "$T/perf.data" --no-children --sort sym -g none 2>/dev/null | grep -o "eyerays::[^ ]*${SYM}[^ ]*" | head -1)
  [ -n "$s" ] || { echo "no sampled function matches $SYM" >&2; exit 1; }
  if [ -n "${LINES:-}" ]; then
    command -v addr2line >/dev/null || { echo "addr2line (binutils) is not installed" >&2; exit 1; }
    perf script -i "$T/perf.data" -F ip,sym,symoff 2>/dev/null |
      python3 ci/perf-lines.py "$b" "$s" "$LINES" "${LINE_PREFIX:-}"
    exit 0
  fi
  echo "hottest instructions of $s:"
  perf annotate -i "$T/perf.data" --stdio -s "$s" 2>/dev/null | grep -E '^ +[0-9]+\.[0-9]+ :' | sort -rn | head -12
fi
