#!/usr/bin/env bash
# The README's screenshot of the viewer: `eyerays view SCENE` on a virtual display (Xvfb, Mesa's
# OpenGL), captured with ImageMagick once the preview has refined. Usage:
#   ci/viewer-screenshot.sh [SCENE] [OUT]   (default scenes/crytek-sponza.toml, docs/images/viewer.png)
# The window's preview is checked against a CPU render by tests/suite/viewer.rs
# (real_window_shows_the_ray_cast_scene); this script only takes the picture.
set -euo pipefail
cd "$(dirname "$0")/.."
scene=${1:-scenes/crytek-sponza.toml}
out=${2:-docs/images/viewer.png}
B=${EYERAYS_BIN:-target/release/eyerays}
export EYERAYS_SCENE_PATH=${EYERAYS_SCENE_PATH:-$(cd .. && pwd)/shared/scenes}
mkdir -p "$(dirname "$out")"
exec 3< <(Xvfb -displayfd 1 -screen 0 1180x760x24 -nolisten tcp 2>/dev/null)
read -r n <&3
export DISPLAY=":$n"
"$B" view "$scene" --threads 2 2>/dev/null &
viewer=$!
trap 'kill $viewer 2>/dev/null; pkill -f "Xvfb -displayfd 1 -screen 0 1180x760x24" || true' EXIT
sleep 10
import -window root "$out"
echo "wrote $out"
