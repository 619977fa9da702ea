#!/usr/bin/env bash
# Provision everything the build needs, idempotently: a CPU libtorch 2.11.0 tree assembled from the
# PyPI torch wheel (no download.pytorch.org here), checked before use. Wheels are cached outside the
# repo so a rerun takes seconds. Usage: deploy/setup.sh [--check]
#   --check   only verify an existing tree (no downloads); exit 1 with a one-line reason otherwise.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
TORCH_VERSION="2.11.0"
# The torch 2.11.0 wheel pins cuda-toolkit==13.0.2, which pins these two (its METADATA).
CUDART_VERSION="13.0.96"
CUPTI_VERSION="13.0.85"
TREE="${LSI_LIBTORCH:-$ROOT/.libtorch}"
CACHE="${LSI_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/ls-imagine}/wheels"
PY="${PYTHON:-python3}"

die() { echo "setup: $*" >&2; exit 1; }
log() { echo "setup: $*" >&2; }

check_tree() {
  [ -d "$TREE" ] || { echo "libtorch not found at $TREE (run deploy/setup.sh to assemble it)"; return 1; }
  [ "$(cat "$TREE/build-version" 2>/dev/null)" = "$TORCH_VERSION" ] \
    || { echo "libtorch at $TREE is not version $TORCH_VERSION (remove it and run deploy/setup.sh)"; return 1; }
  for f in include/torch/csrc/api/include/torch/torch.h lib/libtorch_cpu.so lib/libc10.so lib/libtorch.so; do
    [ -e "$TREE/$f" ] || { echo "libtorch at $TREE is incomplete: $f is missing (remove it and run deploy/setup.sh)"; return 1; }
  done
  local missing
  missing=$(LD_LIBRARY_PATH="$TREE/lib" ldd "$TREE/lib/libtorch_cpu.so" 2>/dev/null | grep 'not found' || true)
  [ -z "$missing" ] || { echo "libtorch at $TREE cannot load: $(echo "$missing" | head -1 | xargs)"; return 1; }
  return 0
}

if [ "${1:-}" = "--check" ]; then
  msg=$(check_tree) || die "$msg"
  exit 0
fi

if msg=$(check_tree); then
  log "libtorch $TORCH_VERSION ready at $TREE"
else
  command -v "$PY" >/dev/null || die "python3 with pip is needed to fetch the torch wheel from PyPI"
  command -v gcc >/dev/null || die "gcc is needed (apt-get install gcc)"
  command -v unzip >/dev/null || { log "installing unzip"; apt-get install -y -q unzip >/dev/null 2>&1 || die "unzip is missing and could not be installed"; }
  mkdir -p "$CACHE"
  pipdl=("$PY" -m pip download -q --no-deps --only-binary=:all: --python-version 3.11 --implementation cp
         --platform manylinux_2_28_x86_64 --platform manylinux_2_25_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 -d "$CACHE")
  ls "$CACHE"/torch-"$TORCH_VERSION"-*.whl >/dev/null 2>&1 \
    || { log "downloading torch $TORCH_VERSION wheel (~530 MB, once)"; "${pipdl[@]}" "torch==$TORCH_VERSION" || die "could not download torch==$TORCH_VERSION from PyPI"; }
  ls "$CACHE"/nvidia_cuda_runtime*.whl >/dev/null 2>&1 && ls "$CACHE"/nvidia_cuda_cupti*.whl >/dev/null 2>&1 \
    || { log "downloading the CUDA runtime and CUPTI wheels (~13 MB, once)"; "${pipdl[@]}" "nvidia-cuda-runtime==$CUDART_VERSION.*" "nvidia-cuda-cupti==$CUPTI_VERSION.*" \
         || die "could not download nvidia-cuda-runtime==$CUDART_VERSION / nvidia-cuda-cupti==$CUPTI_VERSION from PyPI"; }
  tmp="$(mktemp -d)"; trap 'rm -rf "$tmp"' EXIT
  log "assembling libtorch into $TREE"
  whl=$(ls "$CACHE"/torch-"$TORCH_VERSION"-*.whl | head -1)
  unzip -q "$whl" 'torch/include/*' 'torch/lib/libc10.so' 'torch/lib/libtorch_cpu.so' 'torch/lib/libgomp*' 'torch/lib/libshm.so' -d "$tmp/w"
  for w in "$CACHE"/nvidia_cuda_runtime*.whl "$CACHE"/nvidia_cuda_cupti*.whl; do unzip -q -o "$w" -d "$tmp/cuda"; done
  rm -rf "$TREE.partial"; mkdir -p "$TREE.partial/lib"
  mv "$tmp/w/torch/include" "$TREE.partial/include"
  mv "$tmp/w/torch/lib/"* "$TREE.partial/lib/"
  find "$tmp/cuda" \( -name 'libcudart.so.*' -o -name 'libcupti.so.*' \) -exec cp {} "$TREE.partial/lib/" \;
  # The wheel's libtorch.so only pulls in libtorch_cuda.so; a stub keeps -ltorch working on CPU.
  echo 'void lsi_libtorch_cpu_stub(void) {}' > "$tmp/stub.c"
  gcc -shared -fPIC -Wl,-soname,libtorch.so -o "$TREE.partial/lib/libtorch.so" "$tmp/stub.c"
  echo "$TORCH_VERSION" > "$TREE.partial/build-version"
  rm -rf "$TREE"; mv "$TREE.partial" "$TREE"
  msg=$(check_tree) || die "$msg"
  log "libtorch $TORCH_VERSION ready at $TREE"
fi

# /dev/shm holds the iceoryx2 segments; too little is a SIGBUS later, so say it now.
shm_mb=$(df -Pm /dev/shm 2>/dev/null | awk 'NR==2 {print $4}')
[ -n "$shm_mb" ] && [ "$shm_mb" -lt 512 ] && log "warning: only ${shm_mb} MB free in /dev/shm; the services need ~512 MB or more"
exit 0
