#!/usr/bin/env bash
# Renders every picture in docs/images (the README's, the report's and benchmarks.md's) into OUT
# (default docs/images). tests/suite/pictures.rs runs it into a temporary folder and fails when a
# committed picture differs from a fresh render, so a change to the image path forces them to be
# regenerated with this script. EYERAYS_BIN: the binary (default target/release/eyerays).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-docs/images}
B=${EYERAYS_BIN:-target/release/eyerays}
export EYERAYS_SCENE_PATH=${EYERAYS_SCENE_PATH:-$(cd .. && pwd)/shared/scenes}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
mkdir -p "$out"
# The Vulkan picture on the test device (lavapipe unless EYERAYS_TEST_DEVICE names another).
dev=${EYERAYS_TEST_DEVICE:-llvmpipe}
r() { "$B" render "$@"; }
r -o "$out/cornell-box.png" --size 640x400
r scenes/sponza.toml -o "$out/sponza-dabrovic.png" --size 640x400
r scenes/crytek-sponza.toml -o "$out/sponza-crytek.png" --size 640x360
r scenes/crytek-sponza.toml -o "$out/sponza-crytek-vulkan.png" --size 640x360 --engine vulkan --device "$dev"
r scenes/texture-showcase.gltf -o "$out/texture-showcase.png" --size 640x400
r scenes/damaged-helmet.toml -o "$out/damaged-helmet.png" --size 400x300
# The report's difference images, Dabrovic Sponza 640×400: the engines as they render by default,
# and the f32 CPU against the f64 reference with the reference's full-resolution textures.
r scenes/sponza.toml --size 640x400 -o "$T/cpu.exr"
r scenes/sponza.toml --size 640x400 --engine vulkan --device "$dev" -o "$T/gpu.exr"
r scenes/sponza.toml --size 640x400 --filter bilinear -o "$T/cpu-level0.exr"
r scenes/sponza.toml --size 640x400 --reference -o "$T/f64.exr"
"$B" diff "$T/gpu.exr" "$T/cpu.exr" --heatmap "$out/diff-vulkan-vs-cpu.png"
"$B" diff "$T/cpu-level0.exr" "$T/f64.exr" --heatmap "$out/diff-cpu-vs-f64.png"
