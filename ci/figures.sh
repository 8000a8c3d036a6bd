#!/usr/bin/env bash
# The figures run: regenerates, on the machine at hand, every generated figure file under docs/
# and stamps each with the commit, the machine (CPU model and cores, Vulkan driver) and the date:
#   docs/images/*.png          ci/pictures.sh (the staleness test compares them)
#   docs/bench/matrix.*, *.svg eyerays bench matrix (speed, error, memory; plots)
#   docs/bench/preview.md      eyerays bench preview (the viewer's preview loop)
#   docs/bench/embree.md       ci/bench-embree.sh (needs the peer's venv, see that script)
#   docs/bench/textured.md     ci/textured-ratio.sh (what textures cost the CPU, paired)
#   docs/bench/bench.md        the eyerays bench / render runs docs/benchmarks.md cites
#   docs/bench/stress.md       eyerays stress (docs/robustness.md)
#   docs/bench/stamp.md        the stamp itself
# Usage: ci/figures.sh [--no-embree]. Prose in docs/*.md cites these files' numbers.
set -euo pipefail
cd "$(dirname "$0")/.."
export EYERAYS_SCENE_PATH=${EYERAYS_SCENE_PATH:-$(cd .. && pwd)/shared/scenes}
cargo build --release --locked
B=target/release/eyerays
commit=$(git rev-parse --short HEAD)
git diff --quiet HEAD || commit="$commit + uncommitted changes"
cpu=$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ *//')
device=$("$B" devices 2>/dev/null | sed -n 's/^0: //p' | head -1 || true)
stamp="Figures of commit $commit on $(nproc) × $cpu, Vulkan: ${device:-none}, $(date -u +%F) (ci/figures.sh)."
mkdir -p docs/bench
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
echo "$stamp" > docs/bench/stamp.md
bash ci/pictures.sh
"$B" bench matrix --out docs/bench --repeats 3 --stamp "$stamp"
{
  echo "$stamp"
  echo
  "$B" bench preview scenes/cornell-box.gltf scenes/sponza.toml scenes/crytek-sponza.toml \
    --engines cpu,vulkan --threads 2 --frames 21
} > docs/bench/preview.md
{
  echo "$stamp"
  for s in crytek-sponza sponza; do for t in "" --no-textures; do
    echo; echo "### \`eyerays bench scenes/$s.toml --size 1280x720 --threads 1,2 --engine cpu,vulkan --repeats 9 $t\`"; echo
    "$B" bench "scenes/$s.toml" --size 1280x720 --threads 1,2 --engine cpu,vulkan --repeats 9 $t
  done; done
  echo; echo "### \`eyerays bench scenes/crytek-sponza.toml --size 1280x720 --threads 2 --engine cpu,vulkan --repeats 9 --filter bilinear\`"; echo
  "$B" bench scenes/crytek-sponza.toml --size 1280x720 --threads 2 --engine cpu,vulkan --repeats 9 --filter bilinear
  for t in "" --no-textures; do
    echo; echo "### \`EYERAYS_SIMD=avx2 eyerays bench scenes/crytek-sponza.toml --engine cpu,vulkan --threads 2 --repeats 9 $t\`"; echo
    EYERAYS_SIMD=avx2 "$B" bench scenes/crytek-sponza.toml --engine cpu,vulkan --threads 2 --repeats 9 $t
  done
  echo; echo "### \`eyerays bench --size 640x400 --accel array --threads 1,2 --engine cpu,vulkan --repeats 5\`"; echo
  "$B" bench --size 640x400 --accel array --threads 1,2 --engine cpu,vulkan --repeats 5
  echo; echo "### \`eyerays bench scenes/crytek-sponza.toml --size 64x36 --accel array --threads 2 --engine cpu,vulkan --repeats 3 --no-textures\`"; echo
  "$B" bench scenes/crytek-sponza.toml --size 64x36 --accel array --threads 2 --engine cpu,vulkan --repeats 3 --no-textures
  echo; echo "### Time to image and peak memory: \`eyerays render SCENE --size 1280x720 --engine E --json\` (textured, files cached; the median of 3 runs by time to image)"; echo
  echo "| scene | engine | load s (decode) | mips s | BVH s | upload s | compile s | render s | PNG s | time to image s | peak RSS MB |"
  echo "|---|---|---|---|---|---|---|---|---|---|---|"
  for s in sponza crytek-sponza; do for e in cpu vulkan; do
    for _ in 1 2 3; do
      "$B" render "scenes/$s.toml" --size 1280x720 --engine "$e" --json -o "$T/t.png" 2>/dev/null
    done | python3 -c "
import json, sys
runs = sorted((json.loads(l) for l in sys.stdin if l.startswith('{')), key=lambda d: d['time_to_image_seconds'])
d = runs[len(runs) // 2]
f = lambda k: '–' if d.get(k) is None else f'{d[k]:.3f}'
print(f\"| $s | $e | {f('load_seconds')} ({f('decode_seconds')}) | {f('mip_seconds')} | {f('build_seconds')} | {f('upload_seconds')} | {f('compile_seconds')} | {f('render_seconds')} | {f('write_seconds')} | {f('time_to_image_seconds')} | {(d.get('peak_memory_bytes') or 0) / 1e6:.0f} |\")"
  done; done
} > docs/bench/bench.md
{ echo "$stamp"; echo; "$B" stress; } > docs/bench/stress.md
{
  echo "$stamp"; echo; echo '```'
  for t in 1 2; do EYERAYS_BIN=$B bash ci/textured-ratio.sh 5 "$t"; done
  echo '```'
} > docs/bench/textured.md
if [ "${1:-}" != --no-embree ]; then
  { echo "$stamp"; echo; echo '```'; bash ci/bench-embree.sh 9; echo '```'; } > docs/bench/embree.md
fi
echo "ci/figures.sh: $stamp"
