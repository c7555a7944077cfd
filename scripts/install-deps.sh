#!/usr/bin/env bash
# Installs the Debian 12 packages burdencal needs to build, test and run.
set -euo pipefail
SUDO=""
if [ "$(id -u)" != 0 ]; then SUDO=sudo; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update
$SUDO apt-get install -y --no-install-recommends \
  build-essential cmake pkg-config \
  libeigen3-dev libnlopt-cxx-dev libceres-dev libopencv-dev libhdf5-dev catch2 \
  libcli11-dev nlohmann-json3-dev libfmt-dev libspdlog-dev \
  libopenmpi-dev openmpi-bin ffmpeg liggghts liggghts-doc gnuplot hdf5-tools
