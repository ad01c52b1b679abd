#!/usr/bin/env bash
# Fetches ONNX Runtime's shared library for ksi-onnx's `onnxruntime` backend from the PyPI
# `onnxruntime` wheel (CPU build; no Python package is installed) and prints the line to export.
#
#   tools/fetch_onnxruntime.sh [VERSION] [CACHE_DIR]
#   eval "$(tools/fetch_onnxruntime.sh | tail -n 1)"   # sets ORT_DYLIB_PATH in this shell
#
# VERSION defaults to 1.24.4 (any release >= 1.24 works: ksi-onnx asks for C API version 24).
# CACHE_DIR defaults to ${XDG_CACHE_HOME:-~/.cache}/ksi/onnxruntime.
set -euo pipefail
version="${1:-1.24.4}"
cache="${2:-${XDG_CACHE_HOME:-$HOME/.cache}/ksi/onnxruntime}"
dest="$cache/$version"
lib=""
if [ -d "$dest" ]; then
  lib="$(find "$dest" -maxdepth 1 -name 'libonnxruntime.so.*' -type f | sort | tail -n 1)"
fi
if [ -z "$lib" ]; then
  mkdir -p "$dest/wheel"
  py="$(command -v python3 || command -v python)" || { echo "python3 with pip is needed to download the wheel" >&2; exit 1; }
  "$py" -m pip download --no-deps --only-binary=:all: --dest "$dest/wheel" "onnxruntime==$version" >&2
  wheel="$(find "$dest/wheel" -name 'onnxruntime-*.whl' | head -n 1)"
  [ -n "$wheel" ] || { echo "no onnxruntime wheel downloaded" >&2; exit 1; }
  # A wheel is a zip; take only the shared libraries from onnxruntime/capi/.
  "$py" - "$wheel" "$dest" <<'PY'
import sys, zipfile, os, shutil
wheel, dest = sys.argv[1], sys.argv[2]
with zipfile.ZipFile(wheel) as z:
    for name in z.namelist():
        base = os.path.basename(name)
        if name.startswith("onnxruntime/capi/") and base.startswith("libonnxruntime") and ".so" in base:
            with z.open(name) as src, open(os.path.join(dest, base), "wb") as out:
                shutil.copyfileobj(src, out)
PY
  rm -rf "$dest/wheel"
  lib="$(find "$dest" -maxdepth 1 -name 'libonnxruntime.so.*' -type f | sort | tail -n 1)"
  [ -n "$lib" ] || { echo "the wheel has no libonnxruntime.so.*" >&2; exit 1; }
fi
echo "ONNX Runtime $version: $lib" >&2
echo "export ORT_DYLIB_PATH=$lib"
