#!/usr/bin/env python3
"""Cross-check ksi-dataset exports with the reference Python tools.

In: a COCO export (`annotations.json` beside `images/`) and/or a YOLO-seg export folder (with
`data.yaml`). Out: counts and every failure on stdout; exit status 0 when all checks pass, 1 when
any fails, 2 on bad usage. Never needed by `cargo test`.

COCO: loads the file with pycocotools and checks, for every annotation, that
`annToMask(ann).sum() == ann['area']`, that `toBbox` of its RLE equals `ann['bbox']`, and that
the mask has the image's shape.

YOLO: when `ultralytics` is importable, runs ultralytics' own `check_det_dataset` on `data.yaml`
(which resolves the image folders the way training does, so a dataset moved to another folder
must still resolve), `verify_image_label` on every image/label pair, and its segmentation
dataset loader (`YOLODataset`, task segment) over every split, checking that every image loads
with as many masks as label rows (any corrupt image or label fails). `--require-ultralytics`
makes a missing ultralytics a failure instead of a fallback.
Without it, re-implements the label checks of `verify_image_label`: image opens with PIL, is at least 10x10 px, is a known format and a
JPEG is not truncated; every row of a label file parses as `cls x1 y1 ...`, polygon rows
reshape to (-1, 2) (an odd coordinate count is an error there), the boxes derived from the
segments (`segments2boxes`) give 5 columns, every coordinate is <= 1, no value is negative, every
class id is < nc, duplicate rows are counted (ultralytics drops them with a warning; here they
fail).

    python3 -m venv /tmp/venv && /tmp/venv/bin/pip install pycocotools numpy pillow
    # optional, for ultralytics' own checker (pulls torch and opencv-python; use its own venv)
    python3 -m venv /tmp/venv-yolo && /tmp/venv-yolo/bin/pip install ultralytics
    /tmp/venv/bin/python tools/check_exports.py --coco out/coco/annotations.json --yolo out/yolo
"""

import argparse
import os
import sys

IMG_FORMATS = {"bmp", "dng", "jpeg", "jpg", "mpo", "png", "tif", "tiff", "webp", "pfm", "heic"}


def check_coco(path: str) -> bool:
    import numpy as np
    from pycocotools import mask as mask_utils
    from pycocotools.coco import COCO

    coco = COCO(path)
    ok = True
    bad = 0
    kinds = {"polygon": 0, "rle": 0}
    for ann in coco.dataset["annotations"]:
        img = coco.imgs[ann["image_id"]]
        m = coco.annToMask(ann)
        seg = ann["segmentation"]
        kinds["polygon" if isinstance(seg, list) else "rle"] += 1
        problems = []
        if m.shape != (img["height"], img["width"]):
            problems.append(f"mask shape {m.shape} vs image {img['height']}x{img['width']}")
        if int(m.sum()) != ann["area"]:
            problems.append(f"annToMask sum {int(m.sum())} != area {ann['area']}")
        box = mask_utils.toBbox(coco.annToRLE(ann)).tolist()
        if not np.allclose(box, ann["bbox"], atol=1e-6):
            problems.append(f"toBbox {box} != bbox {ann['bbox']}")
        if ann.get("iscrowd", 0) not in (0, 1):
            problems.append(f"iscrowd is {ann.get('iscrowd')}")
        if ann.get("iscrowd", 0) == 1 and isinstance(seg, list):
            problems.append("crowd region (iscrowd 1) is not RLE")
        if problems:
            bad += 1
            ok = False
            if bad <= 20:
                print(f"{path}: annotation {ann['id']}: " + "; ".join(problems))
    for key in ("info", "licenses"):
        if key not in coco.dataset:
            print(f"{path}: `{key}` missing")
            ok = False
    print(
        f"COCO {path}: {len(coco.imgs)} images, {len(coco.anns)} annotations "
        f"({kinds['polygon']} polygon, {kinds['rle']} RLE), {len(coco.cats)} categories: "
        + ("PASS" if ok else f"FAIL ({bad} bad annotations)")
    )
    return ok


def read_names(yaml_path: str) -> dict:
    """The `names` block map of a data.yaml as written by ksi-dataset (no PyYAML needed)."""
    names, inside = {}, False
    with open(yaml_path) as f:
        for line in f:
            if line.startswith("names:"):
                inside = True
                continue
            if inside:
                if not line.startswith((" ", "\t")):
                    break
                k, v = line.strip().split(":", 1)
                names[int(k)] = v.strip()
    return names


def segments2boxes(segments):
    import numpy as np

    boxes = []
    for s in segments:
        x, y = s.T
        boxes.append([x.min(), y.min(), x.max(), y.max()])
    b = np.array(boxes)
    return np.stack([(b[:, 0] + b[:, 2]) / 2, (b[:, 1] + b[:, 3]) / 2, b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]], 1)


def verify_image_label(im_file: str, lb_file: str, num_cls: int) -> list:
    """ultralytics.data.utils.verify_image_label, minus its auto-fixes: returns the problems."""
    import numpy as np
    from PIL import Image

    problems = []
    try:
        im = Image.open(im_file)
        im.verify()
        w, h = Image.open(im_file).size
        if w < 10 or h < 10:
            problems.append(f"image size {w}x{h} < 10 pixels")
        if (im.format or "").lower() not in IMG_FORMATS:
            problems.append(f"invalid image format {im.format}")
        if (im.format or "").lower() in ("jpg", "jpeg"):
            with open(im_file, "rb") as f:
                f.seek(-2, 2)
                if f.read() != b"\xff\xd9":
                    problems.append("corrupt JPEG")
    except Exception as e:
        return [f"image: {e}"]
    if not os.path.isfile(lb_file):
        return problems + ["label missing"]
    with open(lb_file) as f:
        rows = [x.split() for x in f.read().strip().splitlines() if len(x)]
    if not rows:
        return problems  # background image
    try:
        if any(len(x) > 6 for x in rows):
            classes = np.array([x[0] for x in rows], dtype=np.float32)
            segments = [np.array(x[1:], dtype=np.float32).reshape(-1, 2) for x in rows]
            lb = np.concatenate((classes.reshape(-1, 1), segments2boxes(segments)), 1)
        else:
            lb = np.array(rows, dtype=np.float32)
            segments = []
    except ValueError as e:
        return problems + [f"label does not parse: {e}"]
    if lb.shape[1] != 5:
        problems.append(f"labels require 5 columns, {lb.shape[1]} columns detected")
    if lb[:, 1:].max() > 1:
        problems.append(f"non-normalized or out of bounds coordinates {lb[:, 1:][lb[:, 1:] > 1]}")
    if lb.min() < 0:
        problems.append(f"negative label values {lb[lb < 0]}")
    for s in segments:
        if s.min() < 0 or s.max() > 1:
            problems.append("segment coordinate outside [0, 1]")
            break
    if lb[:, 0].max() >= num_cls or (lb[:, 0] != lb[:, 0].round()).any():
        problems.append(f"label class {int(lb[:, 0].max())} exceeds dataset class count {num_cls}")
    if len({" ".join(r) for r in rows}) < len(rows):
        problems.append(f"{len(rows) - len({' '.join(r) for r in rows})} duplicate labels")
    return problems


def ultralytics_verifier():
    """ultralytics' own `verify_image_label`, or None when ultralytics is not installed."""
    try:
        from ultralytics.data.utils import verify_image_label as v  # noqa: PLC0415
    except Exception:  # noqa: BLE001 - any import failure means "not available"
        return None

    def run(im: str, lb: str, nc: int) -> list:
        out = v((im, lb, "", False, nc, 0, 0, False))
        nm, nf, ne, ncorrupt, msg = out[5], out[6], out[7], out[8], out[9]
        problems = []
        if ncorrupt:
            problems.append(f"ultralytics rejects it: {msg}")
        elif msg:
            problems.append(f"ultralytics warns: {msg}")
        return problems

    return run


def ultralytics_loader(info: dict) -> bool:
    """Loads every split with ultralytics' segmentation dataset: masks per image == label rows."""
    from ultralytics.data.dataset import YOLODataset  # noqa: PLC0415

    ok = True
    for split in ("train", "val", "test"):
        if not info.get(split):
            continue
        paths = info[split] if isinstance(info[split], list) else [info[split]]
        if not any(os.path.isdir(str(p)) and os.listdir(str(p)) for p in paths):
            continue
        ds = YOLODataset(img_path=info[split], data=info, task="segment", imgsz=320, augment=False, batch_size=1)
        n_img, n_inst = 0, 0
        for i in range(len(ds)):
            item = ds[i]
            rows = len(ds.labels[i]["cls"])
            masks = item["masks"]
            # With overlap masks (the default) the masks are one index image; else one per row.
            got = int(masks.max()) if masks.ndim == 3 and masks.shape[0] == 1 and rows > 1 else (masks.shape[0] if rows else 0)
            if rows and got != rows:
                print(f"{ds.im_files[i]}: ultralytics loader gives {got} masks for {rows} label rows")
                ok = False
            n_img += 1
            n_inst += rows
        print(f"  ultralytics YOLODataset {split}: {n_img} images, {n_inst} instances loaded")
    return ok


def check_yolo(root: str, require_ultralytics: bool = False) -> bool:
    names = read_names(os.path.join(root, "data.yaml"))
    real = ultralytics_verifier()
    if real is None and require_ultralytics:
        print(f"{root}: ultralytics is not importable but --require-ultralytics was given: FAIL")
        return False
    loader_ok = True
    if real is not None:
        from ultralytics.data.utils import check_det_dataset  # noqa: PLC0415

        info = check_det_dataset(os.path.abspath(os.path.join(root, "data.yaml")))
        if info["nc"] != len(names):
            print(f"{root}: ultralytics reads nc={info['nc']}, data.yaml names {len(names)}")
            return False
        for split in ("train", "val"):
            if os.path.realpath(str(info[split])) != os.path.realpath(os.path.join(root, "images", split)):
                print(f"{root}: ultralytics resolves {split} to {info[split]}, not this folder's images/{split}")
                return False
        print(f"{root}: ultralytics check_det_dataset OK (nc={info['nc']}, train -> {info['train']}); using ultralytics' verify_image_label")
        loader_ok = ultralytics_loader(info)
    ok, images, rows = True, 0, 0
    for split in ("train", "val", "test"):
        idir = os.path.join(root, "images", split)
        if not os.path.isdir(idir):
            if split != "test":
                print(f"{root}: images/{split} missing")
                ok = False
            continue
        for name in sorted(os.listdir(idir)):
            if name.rsplit(".", 1)[-1].lower() not in IMG_FORMATS:
                continue
            images += 1
            im = os.path.join(idir, name)
            lb = os.path.join(root, "labels", split, name.rsplit(".", 1)[0] + ".txt")
            if os.path.isfile(lb):
                with open(lb) as f:
                    rows += sum(1 for x in f if x.strip())
            checks = real(im, lb, len(names)) if real is not None else verify_image_label(im, lb, len(names))
            for p in checks:
                ok = False
                print(f"{lb}: {p}")
    ok = ok and loader_ok
    print(f"YOLO {root}: {images} images, {rows} label rows, {len(names)} classes: " + ("PASS" if ok else "FAIL"))
    return ok


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--coco", action="append", default=[], help="COCO annotations.json of an export")
    ap.add_argument("--yolo", action="append", default=[], help="YOLO-seg export folder")
    ap.add_argument("--require-ultralytics", action="store_true", help="fail when ultralytics is not importable")
    a = ap.parse_args()
    if not a.coco and not a.yolo:
        ap.print_usage()
        return 2
    ok = all([check_coco(p) for p in a.coco] + [check_yolo(d, a.require_ultralytics) for d in a.yolo])
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
