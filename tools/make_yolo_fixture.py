#!/usr/bin/env python3
"""Build the YOLO-seg test fixture: a random-init ultralytics YOLOv8-seg with the suite's six classes,
exported to ONNX, and ultralytics' own predictions on one synthetic vineyard image.

No weights are downloaded: the network is built from ultralytics' yolov8-seg.yaml (nc=6), its BatchNorm
statistics are recomputed on a few images (otherwise the random network's activations blow up or vanish)
and the class biases are shifted so that some anchors pass conf=0.25. The export is a plain
`model.export(format="onnx")`, so the class names sit in the ONNX metadata exactly as in a trained model.

Needs: pip install ultralytics onnx onnxslim onnxruntime (torch comes with ultralytics; CPU is enough).

    python tools/make_yolo_fixture.py --image demo-out/march/images/000005.png --out tests/fixtures/yolo

Writes into --out: model.onnx, image.png (a copy of --image), expected.json:
    {"imgsz": [h, w], "conf": .., "iou": .., "ultralytics": "<version>",
     "detections": [{"class": "trunk", "class_index": 4, "score": .., "bbox": [x1, y1, x2, y2],
                     "mask": {"size": [h, w], "counts": "<COCO RLE string>"}}]}
Masks are COCO compressed RLE (pycocotools' counts string, column-major) at the original image size: ultralytics' letterbox-size `result.masks.data` brought back with its own
`ops.scale_masks` and thresholded at 0.5.
"""

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np

NAMES = ["building", "pipe", "pole", "robot", "trunk", "vehicle"]


def rle_counts(mask: np.ndarray) -> list[int]:
    """Uncompressed COCO RLE counts (column-major, first run is background)."""
    flat = mask.astype(np.uint8).flatten(order="F")
    counts, last, run = [], 0, 0
    for v in flat:
        if v != last:
            counts.append(run)
            run, last = 0, v
        run += 1
    counts.append(run)
    return counts


def rle_string(counts: list[int]) -> str:
    """pycocotools' compressed counts string (maskApi.c rleToString)."""
    out = []
    for i, x in enumerate(counts):
        if i > 2:
            x -= counts[i - 2]
        more = True
        while more:
            c = x & 0x1F
            x >>= 5
            more = (x != -1) if (c & 0x10) else (x != 0)
            if more:
                c |= 0x20
            out.append(chr(c + 48))
    return "".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--image", required=True, help="synthetic frame to predict on (PNG)")
    ap.add_argument("--calib", nargs="*", default=[], help="extra images for the BatchNorm statistics")
    ap.add_argument("--out", required=True)
    ap.add_argument("--imgsz", type=int, default=320)
    ap.add_argument("--width", type=float, default=0.125, help="width multiple (yolov8n is 0.25)")
    ap.add_argument("--depth", type=float, default=0.33, help="depth multiple (yolov8n is 0.33)")
    ap.add_argument("--opset", type=int, default=17)
    ap.add_argument("--per-class", type=int, default=3, help="anchors per class pushed above conf")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    import cv2
    import torch
    import ultralytics
    import yaml
    from ultralytics import YOLO
    from ultralytics.nn.tasks import SegmentationModel
    from ultralytics.utils import ops

    torch.manual_seed(args.seed)
    np.random.seed(args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    cfg_path = Path(ultralytics.__file__).parent / "cfg/models/v8/yolov8-seg.yaml"
    cfg = yaml.safe_load(cfg_path.read_text())
    cfg["nc"] = len(NAMES)
    cfg["scales"] = {"n": [args.depth, args.width, 1024]}
    cfg["scale"] = "n"
    cfg["yaml_file"] = "yolov8n-seg.yaml"
    model = SegmentationModel(cfg, ch=3, nc=len(NAMES), verbose=False)
    model.names = {i: n for i, n in enumerate(NAMES)}

    # BatchNorm statistics from letterboxed images (cumulative average over all batches).
    from ultralytics.data.augment import LetterBox

    def tensor(path: str) -> torch.Tensor:
        im = cv2.imread(path)
        im = LetterBox((args.imgsz, args.imgsz))(image=im)
        im = im[..., ::-1].transpose(2, 0, 1).copy()
        return torch.from_numpy(im).float().div(255)[None]

    calib = [tensor(p) for p in [args.image, *args.calib]]
    batch = torch.cat(calib + [c.flip(-1) for c in calib])
    for m in model.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            m.reset_running_stats()
            m.momentum = None
    model.train()
    with torch.no_grad():
        for _ in range(3):
            model(batch)
    model.eval()

    # Shift each class bias so that the top `per_class` anchors of the image score ~0.5.
    head = model.model[-1]
    with torch.no_grad():
        x = tensor(args.image)
        pred = model(x)[0]
        pred = pred[0] if isinstance(pred, (tuple, list)) else pred  # (1, 4+nc+nm, N)
        cls = pred[0, 4 : 4 + len(NAMES)].clamp(1e-6, 1 - 1e-6)
        logit = torch.log(cls / (1 - cls))
        k = min(args.per_class, logit.shape[1])
        kth = logit.topk(k, dim=1).values[:, -1]
        shift = 0.0 - kth  # the k-th anchor lands at logit 0 (score 0.5)
        for seq in head.cv3:
            seq[-1].bias.data[: len(NAMES)] += shift
        # Keep every anchor's best score away from conf=0.25, so that float noise between
        # backends cannot flip a candidate: nudge all class biases until none is within 0.002.
        for _ in range(50):
            pred = model(x)[0]
            pred = pred[0] if isinstance(pred, (tuple, list)) else pred
            best = pred[0, 4 : 4 + len(NAMES)].amax(0)
            if not ((best - 0.25).abs() < 0.002).any():
                break
            for seq in head.cv3:
                seq[-1].bias.data[: len(NAMES)] -= 0.013

    ckpt = out / "model.pt"
    model.args = {"task": "segment", "imgsz": args.imgsz}
    torch.save({"model": model.float(), "train_args": {"task": "segment", "imgsz": args.imgsz}, "date": None, "version": ultralytics.__version__}, ckpt)
    yolo = YOLO(str(ckpt), task="segment")
    onnx_path = Path(yolo.export(format="onnx", imgsz=args.imgsz, opset=args.opset, simplify=True, dynamic=False, half=False))
    shutil.move(onnx_path, out / "model.onnx")
    ckpt.unlink()
    shutil.copy(args.image, out / "image.png")

    onnx_model = YOLO(str(out / "model.onnx"), task="segment")
    res = onnx_model.predict(str(out / "image.png"), imgsz=args.imgsz, conf=0.25, iou=0.7, max_det=300, verbose=False)[0]
    h, w = res.orig_shape
    dets = []
    if res.masks is not None and len(res.boxes):
        full = ops.scale_masks(res.masks.data[None].float(), (h, w))[0] > 0.5
        for i in range(len(res.boxes)):
            m = full[i].cpu().numpy()
            dets.append(
                {
                    "class": NAMES[int(res.boxes.cls[i])],
                    "class_index": int(res.boxes.cls[i]),
                    "score": float(res.boxes.conf[i]),
                    "bbox": [float(v) for v in res.boxes.xyxy[i].tolist()],
                    "area": int(m.sum()),
                    "mask": {"size": [h, w], "counts": rle_string(rle_counts(m))},
                }
            )
    doc = {
        "imgsz": [args.imgsz, args.imgsz],
        "conf": 0.25,
        "iou": 0.7,
        "ultralytics": ultralytics.__version__,
        "torch": torch.__version__,
        "arch": f"yolov8-seg depth {args.depth} width {args.width} nc {len(NAMES)}",
        "detections": dets,
    }
    (out / "expected.json").write_text(json.dumps(doc))
    print(f"{len(dets)} detections: " + ", ".join(f"{d['class']} {d['score']:.3f}" for d in dets))
    print(f"wrote {out}/model.onnx ({(out / 'model.onnx').stat().st_size / 1e6:.1f} MB), image.png, expected.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
