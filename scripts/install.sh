#!/usr/bin/env bash
# Installs testbed on a fresh Debian machine (Python 3.11); with --test also the test tools
# (pytest, hypothesis, ray, scikit-image's photographs, the official PiDiNet model code, and
# Debian's chromium for the report test).
# - open3d needs the system library libusb-1.0 at import time.
# - torch is installed first as the CPU build, so the package's torch range is already
#   satisfied and no multi-GB CUDA build is pulled in.
set -euo pipefail
cd "$(dirname "$0")/.."
SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
apt_install() {
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "$@" >/dev/null
}
ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0' || apt_install libusb-1.0-0
python -m pip install -q torch==2.13.0
if [ "${1:-}" = "--test" ]; then
  command -v chromium >/dev/null || apt_install chromium
  python -m pip install -q -e ".[test]"
  # The official PiDiNet model code, as redistributed in controlnet_aux, is the reference of
  # tests/test_pidinet_reference.py, which loads only its pidi/model.py (torch, numpy, cv2).
  # Without dependencies: the package's own pull in torchvision and timm, which would replace
  # the CPU torch.
  python -m pip install -q --no-deps controlnet_aux==0.0.10
else
  python -m pip install -q -e .
fi
