#!/usr/bin/env python3
"""Independent check of the matching difficulty of `ksi sim` worlds (OpenCV, not the ksi code).

For every month folder of a world, frame pairs are chosen by pose: within a month at a baseline
(metres between the two camera centres, optical axes within 30 deg), and across months each frame
of month B against the nearest March pose (within 0.5 m and 30 deg). Keypoints: OpenCV SIFT
(default settings) and ORB (2000 features); matches: mutual nearest neighbour with Lowe's ratio
0.8. Each keypoint gets the track id of the instance mask under its rounded pixel centre (from
annotations/*.json, COCO RLE). Reported:

  acc_both   share of matches with both keypoints on instances whose track ids agree
             (the paper's instance accuracy; denominator n_both)
  acc_first  share of matches whose first keypoint is on an instance that land on the same
             track id (denominator n_first; a match into the background counts as wrong)

Usage: match_accuracy.py WORLD_DIR [--months march,...] [--baselines 0.5,1,2.5] [--max-pairs N]
       [--json out.json]
Needs: pip install opencv-python-headless numpy
"""
import argparse
import json
import math
import os
import sys

import cv2
import numpy as np


def rle_decode(counts, h, w):
    """COCO compressed RLE string (column-major runs) -> bool mask h x w."""
    if isinstance(counts, list):
        runs = counts
    else:
        runs, p, s = [], 0, counts.encode()
        while p < len(s):
            x, k, more = 0, 0, True
            while more:
                c = s[p] - 48
                x |= (c & 0x1F) << (5 * k)
                more = bool(c & 0x20)
                p += 1
                k += 1
                if not more and (c & 0x10):
                    x |= -1 << (5 * k)
            if len(runs) > 2:
                x += runs[-2]
            runs.append(x)
    flat = np.zeros(h * w, dtype=bool)
    pos, val = 0, False
    for r in runs:
        if val:
            flat[pos:pos + r] = True
        pos += r
        val = not val
    return flat.reshape((w, h)).T


def quat_to_r(qx, qy, qz, qw):
    x, y, z, w = qx, qy, qz, qw
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


class Session:
    def __init__(self, d, limit=0):
        self.dir = d
        meta = json.load(open(os.path.join(d, "session.json")))
        self.frames = meta["frames"][: limit or None]
        poses = [l.split() for l in open(os.path.join(d, "poses.tum")) if l.strip() and not l.startswith("#")]
        self.centres, self.axes = [], []
        for p in poses[: len(self.frames)]:
            t = np.array([float(v) for v in p[1:4]])
            r = quat_to_r(*[float(v) for v in p[4:8]])
            self.centres.append(t)
            self.axes.append(r[:, 2])
        self.cache = {}

    def features(self, i, kind):
        key = (i, kind)
        if key in self.cache:
            return self.cache[key]
        f = self.frames[i]
        img = cv2.imread(os.path.join(self.dir, f["image"]), cv2.IMREAD_GRAYSCALE)
        det = cv2.SIFT_create() if kind == "sift" else cv2.ORB_create(nfeatures=2000)
        kps, desc = det.detectAndCompute(img, None)
        stem = os.path.splitext(os.path.basename(f["image"]))[0]
        ann = json.load(open(os.path.join(self.dir, "annotations", stem + ".json")))
        h, w = img.shape
        raster = np.zeros((h, w), dtype=np.int64)
        for inst in ann.get("instances", []):
            if inst.get("rle") is None or inst.get("track_id") is None:
                continue
            m = rle_decode(inst["rle"]["counts"], h, w)
            raster[m] = inst["track_id"]
        xy = np.array([k.pt for k in kps]).reshape(-1, 2)
        c = np.clip(np.floor(xy[:, 0] + 0.5).astype(int), 0, w - 1)
        r = np.clip(np.floor(xy[:, 1] + 0.5).astype(int), 0, h - 1)
        tracks = raster[r, c] if len(kps) else np.zeros(0, dtype=np.int64)
        out = (desc, tracks)
        self.cache[key] = out
        return out


def mnn_ratio(da, db, kind, ratio=0.8):
    if da is None or db is None or len(da) < 2 or len(db) < 2:
        return []
    norm = cv2.NORM_L2 if kind == "sift" else cv2.NORM_HAMMING
    bf = cv2.BFMatcher(norm)
    ab = bf.knnMatch(da, db, k=2)
    ba = bf.match(db, da)
    back = {m.queryIdx: m.trainIdx for m in ba}
    out = []
    for pair in ab:
        if len(pair) < 2:
            continue
        m, n = pair
        if m.distance < ratio * n.distance and back.get(m.trainIdx) == m.queryIdx:
            out.append((m.queryIdx, m.trainIdx))
    return out


def angle_deg(a, b):
    return math.degrees(math.acos(max(-1.0, min(1.0, float(np.dot(a, b))))))


def pairs_at_baseline(s, baseline, tol=0.25):
    out = []
    n = len(s.frames)
    for i in range(n):
        best, best_err = None, None
        for j in range(i + 1, n):
            d = float(np.linalg.norm(s.centres[j] - s.centres[i]))
            if d > baseline * (1 + tol) + 1.0:
                break
            err = abs(d - baseline)
            if err <= tol * baseline and angle_deg(s.axes[i], s.axes[j]) < 30 and (best_err is None or err < best_err):
                best, best_err = j, err
        if best is not None:
            out.append((i, best))
    return out


def cross_pairs(ref, s, max_d=0.5, max_deg=30):
    out = []
    rc = np.array(ref.centres)
    for j in range(len(s.frames)):
        d = np.linalg.norm(rc - s.centres[j], axis=1)
        order = np.argsort(d)
        for i in order[:5]:
            if d[i] > max_d:
                break
            if angle_deg(ref.axes[i], s.axes[j]) < max_deg:
                out.append((int(i), j))
                break
    return out


def score(sa, sb, pairs, kind):
    both = same_both = first = same_first = total = 0
    for i, j in pairs:
        da, ta = sa.features(i, kind)
        db, tb = sb.features(j, kind)
        for a, b in mnn_ratio(da, db, kind):
            total += 1
            if ta[a] > 0:
                first += 1
                same_first += int(ta[a] == tb[b])
                if tb[b] > 0:
                    both += 1
                    same_both += int(ta[a] == tb[b])
    return {
        "pairs": len(pairs),
        "matches": total,
        "n_both": both,
        "acc_both": same_both / both if both else None,
        "n_first": first,
        "acc_first": same_first / first if first else None,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("world")
    ap.add_argument("--months", default="march,april,may,june,september")
    ap.add_argument("--baselines", default="0.5,1,2.5")
    ap.add_argument("--max-pairs", type=int, default=0, help="at most N pairs per cell (evenly spread)")
    ap.add_argument("--frames", type=int, default=0, help="use only the first N frames of each month")
    ap.add_argument("--features", default="sift,orb")
    ap.add_argument("--json")
    a = ap.parse_args()
    months = [m for m in a.months.split(",") if os.path.isdir(os.path.join(a.world, m))]
    if not months:
        sys.exit(f"{a.world}: no month folders among {a.months}")
    sess = {m: Session(os.path.join(a.world, m), a.frames) for m in months}
    baselines = [float(b) for b in a.baselines.split(",")]

    def thin(p):
        if a.max_pairs and len(p) > a.max_pairs:
            step = len(p) / a.max_pairs
            return [p[int(k * step)] for k in range(a.max_pairs)]
        return p

    results = []
    for kind in a.features.split(","):
        for m in months:
            for b in baselines:
                r = score(sess[m], sess[m], thin(pairs_at_baseline(sess[m], b)), kind)
                results.append({"features": kind, "month": m, "rule": f"{b:g} m", **r})
            if "march" in sess and m != "march":
                r = score(sess["march"], sess[m], thin(cross_pairs(sess["march"], sess[m])), kind)
                results.append({"features": kind, "month": m, "rule": "march vs month", **r})
    fmt = lambda v: "-" if v is None else f"{100 * v:.1f} %"
    print("| features | rule | " + " | ".join(months) + " |")
    print("|---|---|" + "---|" * len(months))
    rules = []
    for r in results:
        if (r["features"], r["rule"]) not in rules:
            rules.append((r["features"], r["rule"]))
    for kind, rule in rules:
        cells = []
        for m in months:
            r = next((x for x in results if x["features"] == kind and x["rule"] == rule and x["month"] == m), None)
            cells.append("-" if r is None else f"{fmt(r['acc_both'])} / {fmt(r['acc_first'])} ({r['n_both']}/{r['n_first']}, {r['pairs']} p)")
        print(f"| {kind} | {rule} | " + " | ".join(cells) + " |")
    print("\ncells: accuracy over matches with both keypoints on instances / with the first keypoint on an instance"
          " (their counts, pairs)")
    if a.json:
        json.dump(results, open(a.json, "w"), indent=1)


if __name__ == "__main__":
    main()
