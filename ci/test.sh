#!/usr/bin/env bash
# The full test suite: formatting, lints, docs, then every test. Vulkan tests run on lavapipe
# and fail (never skip) without it. Tests build in the release profile, so they reuse the
# artifacts of `cargo build --release` / `cargo run --release`.
set -euo pipefail
cd "$(dirname "$0")/.."
export EYERAYS_SCENE_PATH="${EYERAYS_SCENE_PATH:-$(cd .. && pwd)/shared/scenes}"
if [ ! -f "$EYERAYS_SCENE_PATH/README.md" ]; then
  echo "ci/test.sh: shared scenes not found at $EYERAYS_SCENE_PATH" >&2
  exit 1
fi
if ! ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1; then
  echo "ci/test.sh: lavapipe (mesa-vulkan-drivers) is not installed; run ci/install-deps.sh" >&2
  exit 1
fi
for tool in Xvfb import; do
  if ! command -v "$tool" >/dev/null; then
    echo "ci/test.sh: $tool is missing (the viewer's real-window test needs it); run ci/install-deps.sh" >&2
    exit 1
  fi
done
cargo fmt --check
cargo clippy --locked --all-targets -- -D warnings
# Servers and farm nodes build without the viewer.
cargo check --locked --no-default-features --all-targets
RUSTDOCFLAGS="-D warnings" cargo doc --locked --no-deps
# The Vulkan tests pick lavapipe by name (EYERAYS_TEST_DEVICE overrides) and fail without it.
cargo test --release --locked -- --test-threads=2
# The farm recipe on a one-node Slurm cluster (needs root; fails without Slurm).
bash ci/farm/test-slurm.sh
