#!/usr/bin/env python3
"""Essential-matrix and PnP RANSAC: ksi-geom next to OpenCV and poselib, on the same data, in one run.

Generates synthetic correspondences (default: 20 instances of 2000 2D-2D matches with 20 % outliers,
and 20 instances of 500 2D-3D matches with 30 % outliers, 0.5 px Gaussian noise, a 640x360 camera),
writes them to a JSON file, runs
  - OpenCV: cv2.findEssentialMat (RANSAC) + cv2.recoverPose; cv2.solvePnPRansac (AP3P, then the
    usual LM refinement on the inliers via cv2.solvePnPRefineLM),
  - poselib: estimate_relative_pose; estimate_absolute_pose,
  - ksi-geom: `cargo run --release -p ksi-geom --example bench_geometry` (or --rust-cmd) on the file,
and prints one table: median time (ms), rotation error (deg), translation error (direction in deg
for the relative pose, camera centre in cm for PnP), failures.

Needs numpy, opencv-python-headless and poselib, e.g.
  python3 -m venv /tmp/venv-geom && /tmp/venv-geom/bin/pip install opencv-python-headless poselib numpy
  /tmp/venv-geom/bin/python tools/bench_geometry.py
"""

import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time

try:
    import numpy as np
except ImportError:
    sys.exit("bench_geometry.py: numpy is missing (pip install numpy opencv-python-headless poselib)")
MISSING = []
try:
    import cv2
except ImportError:
    cv2 = None
    MISSING.append("opencv-python-headless")
try:
    import poselib
except ImportError:
    poselib = None
    MISSING.append("poselib")

W, H, F = 640, 360, 352.333
CX, CY = 317.23, 184.37


def rot_err_deg(ra, rb):
    c = (np.trace(ra.T @ rb) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def dir_err_deg(ta, tb):
    na, nb = np.linalg.norm(ta), np.linalg.norm(tb)
    if na < 1e-15 or nb < 1e-15:
        return float("nan")
    return float(np.degrees(np.arccos(np.clip(ta @ tb / (na * nb), -1.0, 1.0))))


def random_rotation(rng, max_angle):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    a = rng.uniform(0.2 * max_angle, max_angle)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k


def project(p):
    return np.stack([F * p[:, 0] / p[:, 2] + CX, F * p[:, 1] / p[:, 2] + CY], axis=1)


def inside(u):
    return (u[:, 0] >= 0) & (u[:, 0] < W) & (u[:, 1] >= 0) & (u[:, 1] < H)


def make_relpose(rng, n, outliers, noise):
    r = random_rotation(rng, 0.2)
    t = rng.normal(size=3)
    t[1] *= 0.2
    t = t / np.linalg.norm(t) * 0.5
    x1, x2 = [], []
    while len(x1) < n:
        p = np.stack([rng.uniform(-5, 5, 4 * n), rng.uniform(-2.5, 2.5, 4 * n), rng.uniform(3, 20, 4 * n)], axis=1)
        q = p @ r.T + t
        ok = (q[:, 2] > 0.1)
        p, q = p[ok], q[ok]
        u1, u2 = project(p), project(q)
        ok = inside(u1) & inside(u2)
        x1.extend(u1[ok].tolist())
        x2.extend(u2[ok].tolist())
    x1, x2 = np.array(x1[:n]), np.array(x2[:n])
    bad = rng.random(n) < outliers
    x2[bad] = np.stack([rng.uniform(0, W, bad.sum()), rng.uniform(0, H, bad.sum())], axis=1)
    x1 += rng.normal(scale=noise, size=x1.shape)
    x2 += rng.normal(scale=noise, size=x2.shape)
    return {"R": r.tolist(), "t": t.tolist(), "x1": x1.tolist(), "x2": x2.tolist(), "threshold_px": 1.0, "iterations": 100}


def make_pnp(rng, n, outliers, noise):
    r = random_rotation(rng, np.pi)
    centre = rng.uniform(-50, 50, 3)
    t = -r @ centre  # cam_from_world: x_c = R x_w + t
    pts, px = [], []
    while len(pts) < n:
        pc = np.stack([rng.uniform(-4, 4, 4 * n), rng.uniform(-2, 2, 4 * n), rng.uniform(2, 15, 4 * n)], axis=1)
        u = project(pc)
        ok = inside(u)
        pw = (pc[ok] - t) @ r  # x_w = R^T (x_c - t)
        pts.extend(pw.tolist())
        px.extend(u[ok].tolist())
    pts, px = np.array(pts[:n]), np.array(px[:n])
    bad = rng.random(n) < outliers
    px[bad] = np.stack([rng.uniform(0, W, bad.sum()), rng.uniform(0, H, bad.sum())], axis=1)
    px += rng.normal(scale=noise, size=px.shape)
    return {"R": r.tolist(), "t": t.tolist(), "world": pts.tolist(), "pixels": px.tolist(), "threshold_px": 4.0, "iterations": 1000}


def timed(fn, repeat):
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, (time.perf_counter() - t0) * 1e3)
    return best, out


def med(v):
    return float(np.median(v)) if len(v) else float("nan")


def run_opencv(data, repeat):
    k = np.array([[F, 0, CX], [0, F, CY], [0, 0, 1.0]])
    rel_t, rel_r, rel_d, rel_fail = [], [], [], 0
    for inst in data["relpose"]:
        x1, x2 = np.array(inst["x1"]), np.array(inst["x2"])

        def go():
            e, mask = cv2.findEssentialMat(x1, x2, k, method=cv2.RANSAC, prob=0.9999, threshold=inst["threshold_px"], maxIters=inst["iterations"])
            if e is None or e.shape != (3, 3):
                return None
            _, r, t, _ = cv2.recoverPose(e, x1, x2, k, mask=mask)
            return r, t.ravel()

        ms, out = timed(go, repeat)
        rel_t.append(ms)
        if out is None:
            rel_fail += 1
            continue
        rel_r.append(rot_err_deg(out[0], np.array(inst["R"])))
        rel_d.append(dir_err_deg(out[1], np.array(inst["t"])))
    abs_t, abs_r, abs_c, abs_fail = [], [], [], 0
    for inst in data["pnp"]:
        w, px = np.array(inst["world"]), np.array(inst["pixels"])

        def go():
            ok, rvec, tvec, inl = cv2.solvePnPRansac(w, px, k, None, iterationsCount=inst["iterations"], reprojectionError=inst["threshold_px"],
                                                     confidence=0.9999, flags=cv2.SOLVEPNP_AP3P)
            if not ok or inl is None:
                return None
            idx = inl.ravel()
            rvec, tvec = cv2.solvePnPRefineLM(w[idx], px[idx], k, None, rvec, tvec)
            return cv2.Rodrigues(rvec)[0], tvec.ravel()

        ms, out = timed(go, repeat)
        abs_t.append(ms)
        if out is None:
            abs_fail += 1
            continue
        r_gt, t_gt = np.array(inst["R"]), np.array(inst["t"])
        abs_r.append(rot_err_deg(out[0], r_gt))
        abs_c.append(float(np.linalg.norm(-out[0].T @ out[1] + r_gt.T @ t_gt)))
    return (med(rel_t), med(rel_r), med(rel_d), rel_fail), (med(abs_t), med(abs_r), med(abs_c), abs_fail)


def run_poselib(data, repeat):
    cam = {"model": "PINHOLE", "width": W, "height": H, "params": [F, F, CX, CY]}
    rel_t, rel_r, rel_d, rel_fail = [], [], [], 0
    for inst in data["relpose"]:
        x1, x2 = np.array(inst["x1"]), np.array(inst["x2"])
        n_it = inst["iterations"]
        opt = {"max_epipolar_error": inst["threshold_px"], "max_iterations": n_it, "min_iterations": n_it, "success_prob": 0.9999}
        ms, out = timed(lambda: poselib.estimate_relative_pose(x1, x2, cam, cam, opt, {}), repeat)
        rel_t.append(ms)
        pose, info = out
        if pose is None:
            rel_fail += 1
            continue
        rel_r.append(rot_err_deg(pose.R, np.array(inst["R"])))
        rel_d.append(dir_err_deg(np.array(pose.t), np.array(inst["t"])))
    abs_t, abs_r, abs_c, abs_fail = [], [], [], 0
    for inst in data["pnp"]:
        w, px = np.array(inst["world"]), np.array(inst["pixels"])
        opt = {"max_reproj_error": inst["threshold_px"], "max_iterations": inst["iterations"], "success_prob": 0.9999}
        ms, out = timed(lambda: poselib.estimate_absolute_pose(px, w, cam, opt, {}), repeat)
        abs_t.append(ms)
        pose, info = out
        if pose is None:
            abs_fail += 1
            continue
        r_gt, t_gt = np.array(inst["R"]), np.array(inst["t"])
        abs_r.append(rot_err_deg(pose.R, r_gt))
        abs_c.append(float(np.linalg.norm(pose.center() - (-r_gt.T @ t_gt))))
    return (med(rel_t), med(rel_r), med(rel_d), rel_fail), (med(abs_t), med(abs_r), med(abs_c), abs_fail)


def run_rust(path, cmd, repeat):
    full = shlex.split(cmd) + [path, "--repeat", str(repeat)]
    out = subprocess.run(full, check=True, capture_output=True, text=True, cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    r = json.loads(out.stdout.strip().splitlines()[-1])
    rel, ab = r["relpose"], r["pnp"]
    return ((rel["time_ms"], rel["rot_err_deg"], rel["t_err_deg"], rel["failures"]),
            (ab["time_ms"], ab["rot_err_deg"], ab["t_err_m"], ab["failures"]))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--instances", type=int, default=20)
    ap.add_argument("--matches", type=int, default=2000)
    ap.add_argument("--rel-outliers", type=float, default=0.2)
    ap.add_argument("--points", type=int, default=500)
    ap.add_argument("--pnp-outliers", type=float, default=0.3)
    ap.add_argument("--noise", type=float, default=0.5, help="pixel noise sigma")
    ap.add_argument("--repeat", type=int, default=3, help="time = best of this many runs per instance")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", help="keep the correspondence file here")
    ap.add_argument("--rust-cmd", default="cargo run --release -q -p ksi-geom --example bench_geometry --",
                    help="command that runs the Rust bench (the file path is appended)")
    args = ap.parse_args()
    if MISSING:
        print("bench_geometry.py: missing Python packages: " + ", ".join(MISSING) + " -- their rows are skipped.\n"
              "  python3 -m venv /tmp/venv-geom && /tmp/venv-geom/bin/pip install opencv-python-headless poselib numpy", file=sys.stderr)
    rng = np.random.default_rng(args.seed)
    data = {
        "camera": {"width": W, "height": H, "fx": F, "fy": F, "cx": CX, "cy": CY},
        "relpose": [make_relpose(rng, args.matches, args.rel_outliers, args.noise) for _ in range(args.instances)],
        "pnp": [make_pnp(rng, args.points, args.pnp_outliers, args.noise) for _ in range(args.instances)],
    }
    path = args.out or os.path.join(tempfile.mkdtemp(prefix="ksi-geom-bench-"), "correspondences.json")
    with open(path, "w") as f:
        json.dump(data, f)
    rows = []
    rows.append(("ksi-geom", *run_rust(path, args.rust_cmd, args.repeat)))
    if cv2 is not None:
        rows.append((f"OpenCV {cv2.__version__}", *run_opencv(data, args.repeat)))
    if poselib is not None:
        rows.append((f"poselib {getattr(poselib, '__version__', '')}".strip(), *run_poselib(data, args.repeat)))
    print(f"{args.instances} instances each; relative pose: {args.matches} matches, {args.rel_outliers:.0%} outliers, 1 px, 100 iterations; "
          f"PnP: {args.points} 2D-3D, {args.pnp_outliers:.0%} outliers, 4 px, <= 1000 iterations; noise {args.noise} px; medians, time best of {args.repeat}")
    print()
    print("| tool | E: time (ms) | E: rot err (deg) | E: t dir err (deg) | E: fails | PnP: time (ms) | PnP: rot err (deg) | PnP: centre err (cm) | PnP: fails |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, rel, ab in rows:
        print(f"| {name} | {rel[0]:.2f} | {rel[1]:.4f} | {rel[2]:.4f} | {rel[3]} | {ab[0]:.3f} | {ab[1]:.4f} | {100 * ab[2]:.3f} | {ab[3]} |")
    if MISSING:
        print(f"\n(missing: {', '.join(MISSING)})")


if __name__ == "__main__":
    main()
