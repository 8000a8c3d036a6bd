#!/usr/bin/env bash
# Installs what the tests need on Debian/Ubuntu: Mesa's lavapipe (software Vulkan), the Vulkan
# loader and the validation layers; Slurm, munge and GNU parallel for the farm recipe's test
# (ci/farm/test-slurm.sh); Xvfb, Mesa's OpenGL, the X libraries winit loads and ImageMagick for
# the viewer's real-window test. Run as root (or with sudo).
set -euo pipefail
if [ "$(id -u)" -ne 0 ]; then SUDO=sudo; else SUDO=; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
pkgs=(mesa-vulkan-drivers libvulkan1 vulkan-validationlayers slurm-wlm munge parallel
  xvfb imagemagick libgl1-mesa-dri libegl1 libxkbcommon-x11-0 libxcursor1 libxi6 libxrandr2)
$SUDO apt-get install -y -qq "${pkgs[@]}" >/dev/null
echo "installed: $(dpkg-query -W -f='${Package} ${Version}\n' "${pkgs[@]}" | tr '\n' ';')"
