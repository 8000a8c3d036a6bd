#!/usr/bin/env bash
# Regenerates the test files of this folder from eyerays' own scenes with real tools
# (@gltf-transform/cli 4.5.1 from the npm registry):
#   npm install @gltf-transform/cli@4.5.1 && PATH=$PWD/node_modules/.bin:$PATH bash make_test_files.sh
set -euo pipefail
cd "$(dirname "$0")"
python3 make_fan.py > fan.gltf
gltf-transform sparse --vertex-layout separate fan.gltf fan-sparse.gltf
gltf-transform quantize ../../scenes/cornell-box.gltf cornell-quantized.gltf
gltf-transform quantize ../../scenes/texture-showcase.gltf showcase-quantized.gltf
gltf-transform meshopt ../../scenes/cornell-box.gltf cornell-meshopt.gltf
# Binary seeds for the loader fuzzer (tests/suite/fuzz_loading.rs): data the mutations reach.
gltf-transform meshopt ../../scenes/cornell-box.gltf cornell-meshopt.glb
gltf-transform sparse --vertex-layout separate fan.gltf fan-sparse.glb
