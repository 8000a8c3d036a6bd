#!/usr/bin/env bash
# Installs what the tests need on Debian/Ubuntu: Mesa's lavapipe (software Vulkan), the Vulkan
# loader and the validation layers; Slurm, munge and GNU parallel for the farm recipe's test
# (ci/farm/test-slurm.sh). Run as root (or with sudo).
set -euo pipefail
if [ "$(id -u)" -ne 0 ]; then SUDO=sudo; else SUDO=; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
pkgs=(mesa-vulkan-drivers libvulkan1 vulkan-validationlayers slurm-wlm munge parallel)
$SUDO apt-get install -y -qq "${pkgs[@]}" >/dev/null
echo "installed: $(dpkg-query -W -f='${Package} ${Version}\n' "${pkgs[@]}" | tr '\n' ';')"
