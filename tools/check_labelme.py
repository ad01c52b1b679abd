#!/usr/bin/env python3
"""Loads a labelme folder (`ksi data export --format labelme`) with labelme's own code.

  check_labelme.py DIR [--masks OUT]

Every JSON is opened with `labelme.LabelFile` (the app's loader: shape structure, the image and
its size against imageWidth/imageHeight, mask PNGs), and
`labelme.utils.shapes_to_label` rasterises it (instances keyed by (label, group_id), as labelme
and labelme2coco do). With --masks, writes OUT/<json stem>.png: the instance-id raster (16-bit,
0 = none, ids in order of first appearance). Exits non-zero on any problem.

labelme pulls in PyQt5 (imported, no display needed): `pip install labelme` in its own venv.
With KSI_LABELME_PYTHON=<that python>, crates/ksi-dataset/tests/labelme.rs runs this on a fresh
export and compares the rasters with the session's masks.
"""
import argparse
import io
import os
import sys

import numpy as np
import PIL.Image


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir")
    ap.add_argument("--masks")
    a = ap.parse_args()
    import labelme
    from labelme import LabelFile
    from labelme.utils import shapes_to_label

    problems, n = [], 0
    names = sorted(f for f in os.listdir(a.dir) if f.endswith(".json"))
    for name in names:
        path = os.path.join(a.dir, name)
        try:
            lf = LabelFile(path)
            img = np.array(PIL.Image.open(io.BytesIO(lf.imageData)))  # labelme checks its size
            labels = {"_background_": 0}
            for s in lf.shapes:
                labels.setdefault(s["label"], len(labels))
            _, ins = shapes_to_label(img.shape, lf.shapes, labels)
            if a.masks:
                os.makedirs(a.masks, exist_ok=True)
                PIL.Image.fromarray(ins.astype(np.uint16)).save(os.path.join(a.masks, name[:-5] + ".png"))
            n += 1
        except Exception as e:  # report every file, not just the first
            problems.append(f"{name}: {type(e).__name__}: {e}")
    print(f"labelme {labelme.__version__}: loaded {n}/{len(names)} files")
    for p in problems:
        print("problem:", p)
    return 1 if problems or not names else 0


if __name__ == "__main__":
    sys.exit(main())
