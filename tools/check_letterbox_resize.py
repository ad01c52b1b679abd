#!/usr/bin/env python3
"""OpenCV INTER_LINEAR resize fixtures for `ksi_onnx::yolo::resize_linear_u8` (issue 18 item 7).

ultralytics' LetterBox resizes with cv2.resize(..., INTER_LINEAR) and pads with 114. This script
builds deterministic RGB test images (an integer hash, so that the Rust test regenerates the same
pixels without a file), resizes them with OpenCV to the letterbox sizes of imgsz 640 for the
awkward input sizes of the issue (720x540, 405x720, 333x187, plus 1:1 and 2x cases), and writes
one FNV-1a-64 hash of each result (and the first row, for a readable diff) to
crates/ksi-onnx/tests/fixtures/opencv_resize.json. The fixture stays a few kB.

With --compare RAW_DIR it also reads `<w>x<h>-<dw>x<dh>-<pattern>.rgb` files written by the Rust
test (KSI_RESIZE_DUMP=RAW_DIR) and prints how many values differ and by how much.

Usage: python3 -m venv /tmp/venv-annotate && /tmp/venv-annotate/bin/pip install opencv-python-headless numpy
       /tmp/venv-annotate/bin/python tools/check_letterbox_resize.py [--compare DIR]
"""
import argparse
import json
import os
import sys

import cv2
import numpy as np

CASES = [(720, 540), (405, 720), (333, 187), (640, 360), (1280, 720), (1920, 1080)]
IMGSZ = 640


def pattern(w, h, kind):
    y, x, c = np.meshgrid(np.arange(h, dtype=np.uint32), np.arange(w, dtype=np.uint32), np.arange(3, dtype=np.uint32), indexing="ij")
    if kind == "noise":
        v = (x * np.uint32(73856093)) ^ (y * np.uint32(19349663)) ^ (c * np.uint32(83492791))
        v ^= v >> np.uint32(13)
        v = v * np.uint32(0x5BD1E995)
        v ^= v >> np.uint32(15)
        return (v & np.uint32(0xFF)).astype(np.uint8)
    # "ramp": smooth with sharp steps every 37 px
    v = (x * 3 + y * 2 + c * 50 + ((x // 37 + y // 37) % 2) * 90) % 256
    return v.astype(np.uint8)


def fnv64(b):
    h = 0xCBF29CE484222325
    for byte in b:
        h ^= byte
        h = (h * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


def letterbox_size(w, h):
    r = min(IMGSZ / h, IMGSZ / w)
    return int(round(w * r)), int(round(h * r))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--compare", help="folder of raw RGB outputs of the Rust resize")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "crates/ksi-onnx/tests/fixtures/opencv_resize.json"))
    a = ap.parse_args()
    cases = []
    worst = 0
    for w, h in CASES:
        dw, dh = letterbox_size(w, h)
        for kind in ("noise", "ramp"):
            img = pattern(w, h, kind)
            out = cv2.resize(img, (dw, dh), interpolation=cv2.INTER_LINEAR)
            b = np.ascontiguousarray(out).tobytes()
            cases.append({"w": w, "h": h, "dw": dw, "dh": dh, "pattern": kind, "fnv64": f"{fnv64(b):016x}", "row0": out[0, :8].reshape(-1).tolist()})
            if a.compare:
                p = os.path.join(a.compare, f"{w}x{h}-{dw}x{dh}-{kind}.rgb")
                mine = np.frombuffer(open(p, "rb").read(), dtype=np.uint8).reshape(out.shape)
                d = np.abs(mine.astype(int) - out.astype(int))
                worst = max(worst, int(d.max()))
                print(f"{w}x{h} -> {dw}x{dh} {kind}: {int((d > 0).sum())} of {d.size} values differ ({100.0 * (d > 0).mean():.2f} %), max {int(d.max())}")
    meta = {"opencv": cv2.__version__, "numpy": np.__version__, "cases": cases}
    with open(a.out, "w") as f:
        json.dump(meta, f, indent=1)
        f.write("\n")
    print(f"wrote {len(cases)} cases (OpenCV {cv2.__version__}) to {a.out}")
    return 1 if worst > 0 else 0


if __name__ == "__main__":
    sys.exit(main())
