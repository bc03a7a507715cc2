#!/usr/bin/env bash
# Creates the training environment .venv-train with the pinned tools/requirements-train.txt (JAX, flax,
# optax, jax2onnx, onnx, onnxruntime; CPU wheels from PyPI); safe to run again.
# Separate from .venv (scripts/setup.sh), which holds the runtime's onnxruntime and stays as it is.
# A stamp file keeps reruns fast: the requirements are installed again only when the file changed.
#
#   scripts/setup-train.sh
#   .venv-train/bin/python tools/train_number.py
#   .venv-train/bin/python tools/train_keypoint.py
set -euo pipefail
cd "$(dirname "$0")/.."
req=tools/requirements-train.txt
venv=.venv-train
stamp=$venv/.hawkeye-requirements-train

# The system interpreter (Debian's, which python3-venv belongs to), not a pyenv shim.
py=/usr/bin/python3
[ -x "$py" ] || py=$(command -v python3 || true)
[ -n "$py" ] || { echo "setup-train: python3 not found (apt-get install python3 python3-venv)" >&2; exit 1; }
if ! "$py" -c 'import ensurepip, venv' 2>/dev/null; then
  if command -v apt-get >/dev/null; then
    echo "setup-train: installing python3-venv" >&2
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    $sudo env DEBIAN_FRONTEND=noninteractive apt-get update -qq
    $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-venv >/dev/null
  else
    echo "setup-train: $py has no venv module; install python3-venv" >&2
    exit 1
  fi
fi
version=$("$py" -c 'import sys; print("%d.%d" % sys.version_info[:2])')
[ "$version" = "3.11" ] || echo "setup-train: warning: $py is Python $version; $req was resolved for 3.11" >&2

if [ ! -x "$venv/bin/python" ]; then
  echo "setup-train: creating $venv ($py, Python $version)" >&2
  "$py" -m venv "$venv"
fi
if ! cmp -s "$req" "$stamp" || ! "$venv/bin/python" -c 'import jax, flax, optax, jax2onnx, onnxruntime' 2>/dev/null; then
  echo "setup-train: installing $req into $venv (first time: about 1 GB installed)" >&2
  rm -f "$stamp"
  "$venv/bin/python" -m pip install -q --disable-pip-version-check -r "$req"
  cp "$req" "$stamp"
fi
"$venv/bin/python" - <<'EOF' >&2
import flax, jax, jax2onnx, onnxruntime, optax, scipy  # noqa: F401
from importlib.metadata import version
print("setup-train: .venv-train ready: " + ", ".join(
    f"{p} {version(p)}" for p in ("jax", "flax", "optax", "jax2onnx", "onnx", "onnxruntime")))
print("setup-train: train with .venv-train/bin/python tools/train_number.py "
      "(or tools/train_keypoint.py)")
EOF
