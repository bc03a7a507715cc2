#!/usr/bin/env bash
# Installs what hawkeye needs on Debian 12 when it is missing; safe to run again.
# Debian packages (OpenCV, clang, python3-venv, Aravis for GenICam cameras and its fake GigE camera,
# Chromium and its WebDriver for the live view's browser test), then the project virtual environment .venv with
# the pinned tools/requirements.txt (ONNX Runtime for the detector's number classifier, and the
# training tools). A stamp file keeps reruns fast.
set -euo pipefail
cd "$(dirname "$0")/.."
pkgs=(libopencv-dev clang libclang-dev pkg-config python3 python3-venv libaravis-dev libusb-1.0-0-dev aravis-tools chromium chromium-driver)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}" >&2
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get update -qq
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
fi
command -v cargo >/dev/null || { echo "setup: cargo not found; install the Rust toolchain (rustup)" >&2; exit 1; }

# The system interpreter (Debian's, which python3-venv belongs to), not a pyenv shim.
py=/usr/bin/python3
[ -x "$py" ] || py=$(command -v python3)
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv" >&2
  "$py" -m venv .venv
fi
stamp=.venv/.hawkeye-requirements
if ! cmp -s tools/requirements.txt "$stamp" \
  || ! compgen -G ".venv/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so*" >/dev/null; then
  echo "setup: installing tools/requirements.txt into .venv" >&2
  .venv/bin/python -m pip install -q --disable-pip-version-check -r tools/requirements.txt
  cp tools/requirements.txt "$stamp"
fi
