#!/usr/bin/env bash
# The figures run: regenerates, on the machine at hand, every generated figure file under docs/
# and stamps each with the commit, the machine (CPU model and cores, Vulkan driver) and the date:
#   docs/images/*.png          ci/pictures.sh (the staleness test compares them)
#   docs/bench/matrix.*, *.svg eyerays bench matrix (speed, error, memory; plots)
#   docs/bench/preview.md      eyerays bench preview (the viewer's preview loop)
#   docs/bench/embree.md       ci/bench-embree.sh (needs the peer's venv, see that script)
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
echo "$stamp" > docs/bench/stamp.md
bash ci/pictures.sh
"$B" bench matrix --out docs/bench --repeats 3 --stamp "$stamp"
{
  echo "$stamp"
  echo
  "$B" bench preview scenes/cornell-box.gltf scenes/sponza.toml scenes/crytek-sponza.toml \
    --engines cpu,vulkan --threads 2 --frames 21
} > docs/bench/preview.md
if [ "${1:-}" != --no-embree ]; then
  { echo "$stamp"; echo; echo '```'; bash ci/bench-embree.sh 5; echo '```'; } > docs/bench/embree.md
fi
echo "ci/figures.sh: $stamp"
