#!/usr/bin/env bash
# Time the PyTorch reference update (learner/nets/benches/torch_reference.py: the DreamerV3 update
# as dreamerv3-torch computes it, re-implemented at the nets preset sizes) on one thread.
# Creates the project-local venv .venv (git-ignored) with torch 2.11.0 on first use; the torch
# wheel comes from the setup cache when present (PyPI otherwise; its CUDA dependencies are large).
#
#   deploy/bench-torch.sh [--preset cpu|tiny] [--set model.deter=256 ...] [--batch B] [--seq T]
#                         [--iters N] [--threads N] [--label NAME] [--header]
# Everything goes to torch_reference.py (see its --help).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
CACHE="${LSI_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/ls-imagine}/wheels"
PY="${PYTHON:-python3}"

die() { echo "bench-torch: $*" >&2; exit 1; }

if ! "$VENV/bin/python" -c 'import torch, numpy; assert torch.__version__.startswith("2.11.0")' 2>/dev/null; then
  command -v "$PY" >/dev/null || die "python3 (3.11, with venv) is needed"
  [ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV" || die "could not create $VENV"
  echo "bench-torch: installing torch 2.11.0 and numpy into $VENV (once)" >&2
  "$VENV/bin/python" -m pip install -q --find-links "$CACHE" "torch==2.11.0" numpy \
    || die "pip could not install torch==2.11.0 (needs PyPI or the wheel in $CACHE)"
fi
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
exec "$VENV/bin/python" "$ROOT/learner/nets/benches/torch_reference.py" --root "$ROOT" "$@"
