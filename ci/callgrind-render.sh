#!/usr/bin/env bash
# Instructions executed inside the CPU engine's render loop (`trace_region_until`, one thread),
# counted by valgrind's callgrind: a figure that does not depend on the machine's load, for
# comparing builds when timings are too noisy. Crytek Sponza 640×360 from the benchmark camera;
# valgrind has no AVX-512, so the packet paths run their AVX2 copies. Instruction counts miss
# memory stalls: confirm a change with ci/compare-builds.sh before keeping it.
# Usage: ci/callgrind-render.sh BIN [render flags…]   (e.g. ci/callgrind-render.sh target/release/eyerays --no-textures)
set -euo pipefail
b=$(realpath "$1")
shift
cd "$(dirname "$0")/.."
export EYERAYS_SCENE_PATH=${EYERAYS_SCENE_PATH:-$(cd .. && pwd)/shared/scenes}
command -v valgrind >/dev/null || { echo "valgrind is not installed" >&2; exit 1; }
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
valgrind --tool=callgrind --callgrind-out-file="$T/out" --toggle-collect='*trace_region_until*' \
  "$b" render scenes/crytek-sponza.toml --size 640x360 --threads 1 -o "$T/image.png" "$@" >/dev/null 2>"$T/log" ||
  { cat "$T/log" >&2; exit 1; }
callgrind_annotate "$T/out" | awk '/PROGRAM TOTALS/ {print $1 " instructions in trace_region_until"}'
