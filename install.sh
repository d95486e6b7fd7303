#!/usr/bin/env bash
# Installs everything this project needs on a fresh Debian 12 machine (run as root), then makes
# .venv: a virtual environment over Debian's /usr/bin/python3 (which is the interpreter that
# sees python3-dolfinx), with this project installed in editable mode. Idempotent and quiet.
set -euo pipefail
cd "$(dirname "$0")"
PKGS="python3-dolfinx python3-numba python3-gmsh python3-pytest python3-matplotlib python3-tqdm python3-scipy
      python3-venv python3-pip python3-setuptools python3-wheel openmpi-bin"
missing=""
for p in $PKGS; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "ok installed" || missing="$missing $p"
done
if [ -n "$missing" ]; then
  echo "install.sh: installing Debian packages:$missing"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq $missing > /dev/null
fi
if [ ! -x .venv/bin/python ]; then
  /usr/bin/python3 -m venv --system-site-packages .venv
fi
if ! .venv/bin/python -c "import coupling.cli" 2>/dev/null || [ pyproject.toml -nt .venv/.installed ]; then
  .venv/bin/pip install -q --no-build-isolation --no-deps -e . && touch .venv/.installed
fi
# Warm the caches once (Numba kernels: __pycache__; FFCx forms: ~/.cache/fenics; matplotlib's
# font list), so that the first run after installing is as fast as later ones: the first step
# of the small demo, and the default job up to t = 0.05 s (its dead load, the rock's first
# contact with the net, every output), plus the static solver's tangent forms on a small net.
# ROCKFALL_NO_WARM=1 skips it.
if [ -z "${ROCKFALL_NO_WARM:-}" ]; then
  warm="$(mktemp -d)"
  SECONDS=0
  .venv/bin/rockfall run demos/sphere_on_net.toml --out "$warm/sphere_on_net" --set time.end=1e-9 > /dev/null
  .venv/bin/rockfall run demos/t092.toml --out "$warm/t092" --set time.end=0.05 > /dev/null
  sed '/^\[time\]/,/^dt = /d' demos/net_sag.toml > "$warm/net.toml"
  .venv/bin/rockfall static "$warm/net.toml" --out "$warm/static" > /dev/null
  rm -rf "$warm"
  echo "install.sh: caches warmed in ${SECONDS} s"
fi
