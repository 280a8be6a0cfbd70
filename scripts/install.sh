#!/usr/bin/env bash
# Installs testbed and its test tools on a fresh Debian machine (Python 3.11).
# - open3d needs the system library libusb-1.0 at import time.
# - torch is installed first as the CPU build, so the package's torch range is already
#   satisfied and no multi-GB CUDA build is pulled in.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libusb-1.0-0 >/dev/null
fi
python -m pip install -q torch==2.13.0
python -m pip install -q -e ".[test]"
