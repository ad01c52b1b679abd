#!/usr/bin/env python3
"""How close `ksi sim` frames look to real vineyard photos, by five image statistics.

Statistics per image (grayscale unless said): SIFT keypoints per megapixel (OpenCV SIFT,
default settings), the slope of the radially averaged power spectrum in log-log (Hann window,
0.02-0.35 cycles/pixel), the mean gradient magnitude (Sobel 3x3 / 8, grey levels per pixel), and
the mean HSV saturation and value (OpenCV's 0-255 scales). Reported as the mean over the real
photos and over the frames of each session, with the ratio to the real figure.

Usage: realism.py --reference DIR SESSION_OR_WORLD... [--every N] [--json out.json]
       [--check september]   exit 1 unless that month is within 25 % of the real figures on
                             keypoints, gradient, saturation and value and within 0.3 on slope
Needs: pip install opencv-python-headless numpy
"""
import argparse
import glob
import json
import os
import sys

import cv2
import numpy as np

KEYS = ["sift_per_mp", "spectrum_slope", "gradient", "saturation", "value"]


def stats(bgr):
    gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    h, w = gray.shape
    kps = cv2.SIFT_create().detect(gray, None)
    g = gray.astype(np.float64)
    gx = cv2.Sobel(g, cv2.CV_64F, 1, 0, ksize=3) / 8.0
    gy = cv2.Sobel(g, cv2.CV_64F, 0, 1, ksize=3) / 8.0
    hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
    return {
        "sift_per_mp": len(kps) / (w * h / 1e6),
        "spectrum_slope": spectrum_slope(g),
        "gradient": float(np.mean(np.hypot(gx, gy))),
        "saturation": float(hsv[:, :, 1].mean()),
        "value": float(hsv[:, :, 2].mean()),
    }


def spectrum_slope(g):
    h, w = g.shape
    win = np.outer(np.hanning(h), np.hanning(w))
    f = np.fft.fftshift(np.fft.fft2((g - g.mean()) * win))
    p = np.abs(f) ** 2
    fy = np.fft.fftshift(np.fft.fftfreq(h))[:, None]
    fx = np.fft.fftshift(np.fft.fftfreq(w))[None, :]
    r = np.hypot(fx, fy)
    edges = np.logspace(np.log10(0.02), np.log10(0.35), 25)
    xs, ys = [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (r >= lo) & (r < hi)
        if m.any():
            xs.append(np.log10(np.sqrt(lo * hi)))
            ys.append(np.log10(p[m].mean()))
    return float(np.polyfit(xs, ys, 1)[0])


def session_images(d, every):
    meta = os.path.join(d, "session.json")
    if not os.path.exists(meta):
        return []
    frames = json.load(open(meta))["frames"]
    return [os.path.join(d, f["image"]) for f in frames[::every]]


def mean_stats(paths):
    rows = []
    for p in paths:
        img = cv2.imread(p, cv2.IMREAD_COLOR)
        if img is None:
            sys.exit(f"{p}: cannot read the image")
        rows.append(stats(img))
    return {k: float(np.mean([r[k] for r in rows])) for k in KEYS}, len(rows)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reference", required=True, help="folder of real photos (jpg/png)")
    ap.add_argument("inputs", nargs="+", help="session folders, or world folders holding month sessions")
    ap.add_argument("--every", type=int, default=1, help="use every N-th frame")
    ap.add_argument("--json")
    ap.add_argument("--check", help="month whose figures must be within the targets")
    a = ap.parse_args()
    refs = sorted(glob.glob(os.path.join(a.reference, "*.jpg")) + glob.glob(os.path.join(a.reference, "*.png")))
    if not refs:
        sys.exit(f"{a.reference}: no .jpg/.png photos")
    real, nreal = mean_stats(refs)
    sessions = []
    for d in a.inputs:
        if os.path.exists(os.path.join(d, "session.json")):
            sessions.append(d)
        else:
            sessions += sorted(os.path.dirname(p) for p in glob.glob(os.path.join(d, "*", "session.json")))
    if not sessions:
        sys.exit("no session folders among the inputs")
    out = {"real": {"images": nreal, **real}, "sessions": {}}
    print(f"| images | n | {' | '.join(KEYS)} |")
    print("|---|---|" + "---|" * len(KEYS))
    print(f"| real ({a.reference}) | {nreal} | " + " | ".join(f"{real[k]:.2f}" for k in KEYS) + " |")
    for s in sessions:
        name = os.path.basename(os.path.normpath(s))
        m, n = mean_stats(session_images(s, max(1, a.every)))
        out["sessions"][name] = {"path": s, "images": n, **m}
        cells = []
        for k in KEYS:
            if k == "spectrum_slope":
                cells.append(f"{m[k]:.2f} ({m[k] - real[k]:+.2f})")
            else:
                cells.append(f"{m[k]:.1f} ({100 * (m[k] / real[k] - 1):+.0f} %)")
        print(f"| {name} | {n} | " + " | ".join(cells) + " |")
    if a.json:
        json.dump(out, open(a.json, "w"), indent=1)
    if a.check:
        m = out["sessions"].get(a.check)
        if m is None:
            sys.exit(f"--check {a.check}: no such session among the inputs")
        bad = []
        for k in KEYS:
            if k == "spectrum_slope":
                if abs(m[k] - real[k]) > 0.3:
                    bad.append(f"{k} {m[k]:.2f} vs real {real[k]:.2f} (more than 0.3 apart)")
            elif abs(m[k] / real[k] - 1) > 0.25:
                bad.append(f"{k} {m[k]:.1f} vs real {real[k]:.1f} (more than 25 % apart)")
        if bad:
            print(f"{a.check}: outside the realism targets: " + "; ".join(bad))
            sys.exit(1)
        print(f"{a.check}: within the realism targets")


if __name__ == "__main__":
    main()
