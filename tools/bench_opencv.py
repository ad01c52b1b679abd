#!/usr/bin/env python3
"""Times OpenCV SIFT / ORB / BFMatcher against ksi's Rust implementation on the same images, in
the same run, and prints the ratios.

Runs the Rust benchmark (`ksi bench features --json`, release build) on a session, reads the
image list and medians it prints as JSON, then times OpenCV (opencv-python-headless) with matching
settings on exactly those images:
  - SIFT: cv2.SIFT_create(nfeatures=2000) detectAndCompute on the grayscale image
  - ORB:  cv2.ORB_create(nfeatures=2000) detectAndCompute
  - MNN + ratio 0.8 on consecutive frames: BFMatcher knnMatch(k=2) both ways, ratio test on the
    forward pass, mutual check against the backward nearest neighbour (what ksi_match computes
    in one pass), NORM_L2 for SIFT and NORM_HAMMING for ORB.
Ratios are OpenCV time / ksi time (> 1: ksi is faster).

Usage:
  python3 -m venv /tmp/ocv-venv && /tmp/ocv-venv/bin/pip install opencv-python-headless numpy
  /tmp/ocv-venv/bin/python tools/bench_opencv.py <session> [--frames 10] [--threads 2] [--bin path]
(--bin: a prebuilt `ksi` binary; default: `cargo run --release -p ksi-cli --bin ksi`, honouring
CARGO_TARGET_DIR.)
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time


def median_ms(fn, reps=1):
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        ts.append((time.perf_counter() - t) * 1e3)
    return statistics.median(ts)


def mnn_ratio(bf, a, b, ratio=0.8):
    fwd = bf.knnMatch(a, b, k=2)
    bwd = bf.match(b, a)
    back = {m.queryIdx: m.trainIdx for m in bwd}
    out = []
    for pair in fwd:
        if not pair:
            continue
        m = pair[0]
        if len(pair) > 1 and not (m.distance < ratio * pair[1].distance):
            continue
        if back.get(m.trainIdx) != m.queryIdx:
            continue
        out.append(m)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("session")
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--threads", type=int, default=0, help="OpenCV threads (0 = OpenCV default, all cores)")
    ap.add_argument("--bin", help="prebuilt ksi binary")
    args = ap.parse_args()
    try:
        import cv2
        import numpy as np  # noqa: F401  (cv2 needs it)
    except ImportError as e:
        sys.exit(f"needs opencv-python-headless and numpy: {e}")
    if args.threads > 0:
        cv2.setNumThreads(args.threads)

    cmd = [args.bin] if args.bin else ["cargo", "run", "--quiet", "--release", "-p", "ksi-cli", "--bin", "ksi", "--"]
    cmd += ["bench", "features", args.session, "--frames", str(args.frames), "--json"]
    print("running:", " ".join(cmd), flush=True)
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        sys.exit(f"ksi bench features failed:\n{res.stderr}")
    lines = res.stdout.strip().splitlines()
    print("\n".join(lines[:-1]))
    rust = json.loads(lines[-1])

    sift = cv2.SIFT_create(nfeatures=2000)
    orb = cv2.ORB_create(nfeatures=2000)
    bf_l2 = cv2.BFMatcher(cv2.NORM_L2)
    bf_ham = cv2.BFMatcher(cv2.NORM_HAMMING)
    t_sift, t_orb, t_ml2, t_mham = [], [], [], []
    n_sift = n_orb = n_ml2 = n_mham = 0
    prev = None
    for path in rust["images"]:
        img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if img is None:
            sys.exit(f"cannot read {path}")
        t = time.perf_counter()
        ks, ds = sift.detectAndCompute(img, None)
        t_sift.append((time.perf_counter() - t) * 1e3)
        t = time.perf_counter()
        ko, do = orb.detectAndCompute(img, None)
        t_orb.append((time.perf_counter() - t) * 1e3)
        n_sift += len(ks)
        n_orb += len(ko)
        if prev is not None:
            pds, pdo = prev
            if pds is not None and ds is not None:
                t = time.perf_counter()
                n_ml2 += len(mnn_ratio(bf_l2, pds, ds))
                t_ml2.append((time.perf_counter() - t) * 1e3)
            if pdo is not None and do is not None:
                t = time.perf_counter()
                n_mham += len(mnn_ratio(bf_ham, pdo, do))
                t_mham.append((time.perf_counter() - t) * 1e3)
        prev = (ds, do)
    n = len(rust["images"])
    pairs = max(n - 1, 1)
    cv = {
        "sift_ms": statistics.median(t_sift),
        "orb_ms": statistics.median(t_orb),
        "mnn_l2_ms": statistics.median(t_ml2) if t_ml2 else float("nan"),
        "mnn_hamming_ms": statistics.median(t_mham) if t_mham else float("nan"),
    }
    print(f"\nOpenCV {cv2.__version__} on the same {n} images ({cv2.getNumThreads()} threads), medians:")
    print(f"  SIFT extract (nfeatures 2000): {cv['sift_ms']:8.2f} ms/image ({n_sift / n:.0f} keypoints)")
    print(f"  ORB extract (nfeatures 2000):  {cv['orb_ms']:8.2f} ms/image ({n_orb / n:.0f} keypoints)")
    print(f"  BFMatcher MNN + ratio, L2:     {cv['mnn_l2_ms']:8.2f} ms/pair ({n_ml2 / pairs:.0f} matches)")
    print(f"  BFMatcher MNN + ratio, Hamming:{cv['mnn_hamming_ms']:8.2f} ms/pair ({n_mham / pairs:.0f} matches)")
    print("\nratio OpenCV / ksi (> 1: ksi faster):")
    for key, label in [("sift_ms", "SIFT extract"), ("orb_ms", "ORB extract"), ("mnn_l2_ms", "MNN L2"), ("mnn_hamming_ms", "MNN Hamming")]:
        print(f"  {label:14s} {cv[key] / rust[key]:6.2f}   (OpenCV {cv[key]:.2f} ms, ksi {rust[key]:.2f} ms)")
    print(json.dumps({"ksi": {k: rust[k] for k in cv}, "opencv": cv, "opencv_version": cv2.__version__, "images": n}))


if __name__ == "__main__":
    main()
