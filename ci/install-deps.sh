#!/usr/bin/env bash
# Installs what the tests need on Debian/Ubuntu: Mesa's lavapipe (software Vulkan), the Vulkan
# loader and the validation layers. Run as root (or with sudo).
set -euo pipefail
if [ "$(id -u)" -ne 0 ]; then SUDO=sudo; else SUDO=; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq mesa-vulkan-drivers libvulkan1 vulkan-validationlayers >/dev/null
echo "installed: $(dpkg-query -W -f='${Package} ${Version}\n' mesa-vulkan-drivers libvulkan1 vulkan-validationlayers | tr '\n' ';')"
