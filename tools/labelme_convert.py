#!/usr/bin/env python3
"""labelme JSON <-> KSI per-image annotation files (issue 18: labelme import/export).

  labelme_convert.py import LABELME_DIR SESSION_DIR [--class-map cordon=trunk,grass=-]
      every <stem>.json of labelme (polygon, rectangle and mask shapes) becomes
      SESSION_DIR/annotations/<stem>.json (source: import, review pending); group_id -> track_id.
      Labels that are neither a suite class nor mapped are an error naming all of them.
  labelme_convert.py export SESSION_DIR OUT_DIR
      every KSI annotation file becomes OUT_DIR/<stem>.json for labelme: polygon instances
      without holes as polygon shapes, raster instances and polygons with holes as labelme 5
      mask shapes (box + PNG of the crop).
  labelme_convert.py --self-test
      round trip of polygons, a raster mask and a holed polygon, no files needed.

KSI masks are COCO compressed RLE (column-major); the encoder/decoder here is the COCO one
(pycocotools maskApi.c), written out so that only numpy and Pillow are needed.
"""
import argparse
import base64
import io
import json
import os
import sys

import numpy as np
from PIL import Image, ImageDraw

CLASSES = ["building", "pipe", "pole", "robot", "trunk", "vehicle"]


def rle_encode(mask):
    """COCO compressed RLE string of a HxW bool mask (column-major runs, starting with 0s)."""
    flat = mask.T.reshape(-1).astype(np.uint8)
    runs, prev, n = [], 0, 0
    for v in flat:
        if v != prev:
            runs.append(n)
            n, prev = 0, v
        n += 1
    runs.append(n)
    out = []
    for i, x in enumerate(runs):
        if i > 2:
            x -= runs[i - 2]
        more = True
        while more:
            c = x & 0x1F
            x >>= 5
            more = (x != -1) if (c & 0x10) else (x != 0)
            if more:
                c |= 0x20
            out.append(chr(c + 48))
    return "".join(out)


def rle_decode(counts, h, w):
    runs, i = [], 0
    while i < len(counts):
        x, k, more = 0, 0, True
        while more:
            c = ord(counts[i]) - 48
            x |= (c & 0x1F) << (5 * k)
            more = bool(c & 0x20)
            i += 1
            k += 1
            if not more and (c & 0x10):
                x |= -1 << (5 * k)
        if len(runs) > 2:
            x += runs[-2]
        runs.append(x)
    flat = np.zeros(h * w, dtype=bool)
    pos, val = 0, False
    for r in runs:
        flat[pos:pos + r] = val
        pos += r
        val = not val
    return flat.reshape(w, h).T


def fill_polygons(polys, h, w):
    """Pixels whose centre is inside the outer ring and outside the holes (PIL fill: boundary
    pixels may differ by one from the suite's own rasteriser; only used for holed polygons)."""
    img = Image.new("1", (w, h), 0)
    d = ImageDraw.Draw(img)
    for p in polys:
        d.polygon([(x - 0.5, y - 0.5) for x, y in p["outer"]], fill=1)
        for hole in p.get("holes", []):
            d.polygon([(x - 0.5, y - 0.5) for x, y in hole], fill=0)
    return np.array(img, dtype=bool)


def parse_map(text):
    m = {}
    for part in filter(None, (p.strip() for p in (text or "").split(","))):
        if "=" not in part:
            raise SystemExit(f"--class-map: `{part}`: expected label=class or label=-")
        k, v = (s.strip() for s in part.split("=", 1))
        if v != "-" and v not in CLASSES:
            raise SystemExit(f"--class-map: `{v}` is not a suite class ({', '.join(CLASSES)})")
        m[k] = None if v == "-" else v
    return m


def from_labelme(lm, cmap, image_name):
    w, h = int(lm["imageWidth"]), int(lm["imageHeight"])
    out = {"format": "ksi-annotations", "version": 1, "image": image_name, "width": w, "height": h, "status": "annotated", "instances": []}
    unknown = sorted({s["label"] for s in lm.get("shapes", []) if s["label"] not in cmap and s["label"] not in CLASSES})
    if unknown:
        raise ValueError(f"labels not in the suite and not mapped: {', '.join(unknown)} (use --class-map {','.join(u + '=<class or ->' for u in unknown)})")
    for s in lm.get("shapes", []):
        cls = cmap.get(s["label"], s["label"])
        if cls is None:
            continue
        inst = {"id": len(out["instances"]) + 1, "class": cls, "source": "import", "review": "pending"}
        if s.get("group_id") is not None:
            inst["track_id"] = int(s["group_id"])
        kind = s.get("shape_type") or "polygon"
        pts = [[float(x), float(y)] for x, y in s["points"]]
        if kind == "polygon":
            inst["polygons"] = [{"outer": pts}]
        elif kind == "rectangle":
            (x0, y0), (x1, y1) = pts
            inst["polygons"] = [{"outer": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]}]
        elif kind == "mask":
            crop = np.array(Image.open(io.BytesIO(base64.b64decode(s["mask"]))).convert("L")) > 0
            (x0, y0) = (int(round(pts[0][0])), int(round(pts[0][1])))
            full = np.zeros((h, w), dtype=bool)
            ch, cw = crop.shape
            full[y0:y0 + ch, x0:x0 + cw] = crop[: h - y0, : w - x0]
            inst["rle"] = {"size": [h, w], "counts": rle_encode(full)}
        else:
            raise ValueError(f"shape `{s['label']}`: shape_type {kind} is not supported (polygon, rectangle, mask)")
        out["instances"].append(inst)
    return out


def to_labelme(ann, image_path):
    w, h = ann["width"], ann["height"]
    shapes = []
    for inst in ann["instances"]:
        base = {"label": inst["class"], "group_id": inst.get("track_id"), "description": f"ksi source {inst['source']}", "flags": {}}
        polys = inst.get("polygons") or []
        if "rle" not in inst and polys and not any(p.get("holes") for p in polys):
            for p in polys:
                shapes.append(dict(base, shape_type="polygon", points=p["outer"]))
            continue
        m = rle_decode(inst["rle"]["counts"], h, w) if "rle" in inst else fill_polygons(polys, h, w)
        ys, xs = np.nonzero(m)
        if len(xs) == 0:
            continue
        x0, x1, y0, y1 = xs.min(), xs.max(), ys.min(), ys.max()
        buf = io.BytesIO()
        Image.fromarray((m[y0:y1 + 1, x0:x1 + 1] * 255).astype(np.uint8)).save(buf, format="PNG")
        shapes.append(dict(base, shape_type="mask", points=[[float(x0), float(y0)], [float(x1), float(y1)]], mask=base64.b64encode(buf.getvalue()).decode()))
    return {"version": "5.5.0", "flags": {}, "shapes": shapes, "imagePath": image_path, "imageData": None, "imageHeight": h, "imageWidth": w}


def self_test():
    h, w = 24, 32
    m = np.zeros((h, w), dtype=bool)
    m[3:9, 5:20] = True
    m[10, 2] = True
    assert (rle_decode(rle_encode(m), h, w) == m).all()
    ann = {"format": "ksi-annotations", "version": 1, "image": "images/a.png", "width": w, "height": h, "status": "annotated", "instances": [
        {"id": 1, "class": "trunk", "source": "manual", "track_id": 4, "polygons": [{"outer": [[1, 1], [10, 1], [10, 12]]}]},
        {"id": 2, "class": "pole", "source": "model", "rle": {"size": [h, w], "counts": rle_encode(m)}},
        {"id": 3, "class": "pipe", "source": "manual", "polygons": [{"outer": [[12, 12], [30, 12], [30, 22], [12, 22]], "holes": [[[16, 14], [20, 14], [20, 18]]]}]},
    ]}
    lm = to_labelme(ann, "a.png")
    assert [s["shape_type"] for s in lm["shapes"]] == ["polygon", "mask", "mask"]
    back = from_labelme(json.loads(json.dumps(lm)), {}, "images/a.png")
    assert back["instances"][0]["polygons"][0]["outer"] == [[1.0, 1.0], [10.0, 1.0], [10.0, 12.0]] and back["instances"][0]["track_id"] == 4
    assert (rle_decode(back["instances"][1]["rle"]["counts"], h, w) == m).all()
    holed = rle_decode(back["instances"][2]["rle"]["counts"], h, w)
    assert holed.sum() == fill_polygons(ann["instances"][2]["polygons"], h, w).sum() and not holed[15, 18]
    try:
        from_labelme({"imageWidth": w, "imageHeight": h, "shapes": [{"label": "cordon", "points": [[0, 0], [1, 0], [1, 1]]}]}, {}, "x")
        raise AssertionError("unmapped label accepted")
    except ValueError as e:
        assert "cordon" in str(e)
    dropped = from_labelme({"imageWidth": w, "imageHeight": h, "shapes": [{"label": "cordon", "points": [[0, 0], [1, 0], [1, 1]]}]}, parse_map("cordon=-"), "x")
    assert dropped["instances"] == []
    print("labelme round trip: ok")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("cmd", nargs="?", choices=["import", "export"])
    ap.add_argument("src", nargs="?")
    ap.add_argument("dst", nargs="?")
    ap.add_argument("--class-map", default="")
    ap.add_argument("--self-test", action="store_true")
    a = ap.parse_args()
    if a.self_test:
        self_test()
        return 0
    if not (a.cmd and a.src and a.dst):
        ap.error("usage: import LABELME_DIR SESSION_DIR | export SESSION_DIR OUT_DIR | --self-test")
    if a.cmd == "import":
        session = json.load(open(os.path.join(a.dst, "session.json")))
        by_stem = {os.path.splitext(os.path.basename(f["image"]))[0]: f["image"] for f in session["frames"]}
        cmap = parse_map(a.class_map)
        os.makedirs(os.path.join(a.dst, "annotations"), exist_ok=True)
        n = 0
        for name in sorted(os.listdir(a.src)):
            stem, ext = os.path.splitext(name)
            if ext != ".json":
                continue
            if stem not in by_stem:
                raise SystemExit(f"{name}: no frame {stem} in {a.dst}/session.json")
            try:
                ann = from_labelme(json.load(open(os.path.join(a.src, name))), cmap, by_stem[stem])
            except ValueError as e:
                raise SystemExit(f"{os.path.join(a.src, name)}: {e}")
            path = os.path.join(a.dst, "annotations", stem + ".json")
            tmp = path + ".tmp"
            with open(tmp, "w") as f:
                json.dump(ann, f, indent=1)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
            n += 1
        print(f"imported {n} labelme file(s) into {a.dst}/annotations")
    else:
        os.makedirs(a.dst, exist_ok=True)
        n = 0
        adir = os.path.join(a.src, "annotations")
        for name in sorted(os.listdir(adir)):
            if not name.endswith(".json") or name.startswith("."):
                continue
            ann = json.load(open(os.path.join(adir, name)))
            lm = to_labelme(ann, os.path.relpath(os.path.join(a.src, ann["image"]), a.dst))
            json.dump(lm, open(os.path.join(a.dst, name), "w"), indent=1)
            n += 1
        print(f"exported {n} file(s) to {a.dst}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
