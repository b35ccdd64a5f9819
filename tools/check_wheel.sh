#!/usr/bin/env bash
# Proves `pip install .` needs no CasADi: builds the wheel with build isolation (only the
# build-system requirements of pyproject.toml), installs it into a fresh venv that has no
# CasADi, and evaluates a compiled kernel there.
set -euo pipefail
PY=${1:-python3}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$PY" -m pip wheel -q --no-deps -w "$tmp/wheel" . 
"$PY" -m venv "$tmp/venv"
"$tmp/venv/bin/pip" install -q "$tmp"/wheel/quadgen-*.whl
cd "$tmp"
"$tmp/venv/bin/python" - <<'PYEOF'
import importlib.util
import numpy as np
assert importlib.util.find_spec("casadi") is None, "casadi leaked into the clean venv"
from quadgen import kernels
t = kernels.cbf_terms(np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3), np.array([1.0, 0, 0]),
                      np.zeros(3), np.zeros(3), 0.25, 0.0, 0.0, m=0.52, J=np.array([2.32e-3, 2.32e-3, 7.6e-3]),
                      g=9.81, beta=1.5, gamma=2.0, a1=0.1, a2=1.0, a3=0.0)
assert np.isfinite(t.h)
print(f"check-wheel: wheel built without CasADi and imported in a clean venv (h = {t.h:.6f})")
PYEOF
