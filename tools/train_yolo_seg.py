#!/usr/bin/env python3
"""Train a YOLO-seg model with ultralytics on a `ksi data export --format yolo` dataset, report
ultralytics' own validation mAP, and export the model to ONNX for `ksi segment --model`.

In: a YOLO-seg dataset folder (`data.yaml`, `images/{train,val}`, `labels/{train,val}`) as written
by `ksi data export --format yolo`. Its `data.yaml` has no `path:` (the dataset can be moved), so
the script writes `--out/run/data.yaml` with `path:` set to the dataset's absolute folder and
trains on that. Out, in `--out`:

    model.onnx     ultralytics' `export(format="onnx")` of the best checkpoint (fixed input
                   [1, 3, imgsz, imgsz]; `names`, `imgsz`, `task` in the ONNX metadata, which is
                   what `ksi segment` reads)
    metrics.json   versions, settings, image counts, training wall and CPU time (total and per
                   epoch), ultralytics' validation on the val split: box and mask mAP50-95 /
                   mAP50 overall and per class with instance counts, the ONNX metadata, and any
                   network access that was blocked. Written atomically (temp file, fsync, rename).
    run/           ultralytics' own run folders: run/train (weights/best.pt, last.pt, results.csv,
                   args.yaml, plots), run/val (the validation below), run/data.yaml

The model is built from its yaml (`yolov8n-seg.yaml` by default, random initialisation,
`pretrained=False`): nothing is downloaded, so no `.pt` name that would have to be fetched is
accepted (a local `.pt` file is, to fine-tune it). Training runs on the CPU (`device=cpu`,
`amp=False`); ultralytics itself drops the data-loader workers to 0 on the CPU, so `--workers`
only matters for a GPU build. The validation is `YOLO(best.pt).val(split="val")` with
ultralytics' defaults (conf 0.001, IoU 0.7), i.e. the same figures ultralytics prints.

Offline by construction: before ultralytics is imported the script sets `YOLO_OFFLINE=1` (no
analytics events, no pip update check, no requirement auto-install), `YOLO_AUTOINSTALL=false`,
and `YOLO_CONFIG_DIR` to a private temporary folder holding a fresh `settings.json` (logger
integrations off) and a copy of matplotlib's DejaVu Sans under the names `Arial.ttf` /
`Arial.Unicode.ttf` (ultralytics' `check_font`, called by every dataset check and plot, would
otherwise HEAD-request and download Arial.ttf from ultralytics' assets). Internet sockets are
then refused in this process (`getaddrinfo`, and `connect` on AF_INET / AF_INET6; Unix sockets
still work); every refused attempt is printed and listed in metrics.json. `--allow-network`
lifts the guard (the environment variables stay).

Needs Python >= 3.9 with ultralytics (>= 8.3; torch, torchvision, opencv come with it), onnx,
and for the simplified export onnxslim + onnxruntime (without them the export is not simplified):

    python3 -m venv /tmp/ksi-ci-venv-ultralytics
    /tmp/ksi-ci-venv-ultralytics/bin/pip install -r tools/requirements-train.txt
    ksi sim --months march,june,september --frames 100 --seed 101 --out /tmp/yolo/train_world
    ksi data export --format yolo /tmp/yolo/train_world/{march,june,september} --out /tmp/yolo/ds
    /tmp/ksi-ci-venv-ultralytics/bin/python tools/train_yolo_seg.py --data /tmp/yolo/ds \\
        --epochs 12 --imgsz 320 --threads 2 --out /tmp/yolo/e12
    # or: --hours 0.6 (as many epochs as fit in 36 minutes of training, ultralytics' `time` mode)
    ksi segment <session> --model /tmp/yolo/e12/model.onnx

Exit status: 0 on success, 2 on bad input (missing data.yaml or split folders, a model that
would need a download, an --out that holds a previous run without --overwrite), 3 when a
required package is missing, 1 when training, validation or export fails.
"""

import argparse
import json
import os
import resource
import shutil
import socket
import sys
import tempfile
import time
import traceback
from pathlib import Path

IMG_SUFFIXES = {".bmp", ".dng", ".jpeg", ".jpg", ".mpo", ".png", ".tif", ".tiff", ".webp", ".pfm", ".heic"}


class UsageError(Exception):
    """Bad input: exit status 2."""


class MissingPackage(Exception):
    """A required Python package is not installed: exit status 3."""


# ---------------------------------------------------------------------------------------------
# Network guard


BLOCKED: list[str] = []


def _caller() -> str:
    """The innermost frame outside this file and the socket/http libraries, for the log."""
    skip = ("socket.py", "connection.py", "connectionpool.py", "adapters.py", "sessions.py", "api.py", "util/")
    for frame in reversed(traceback.extract_stack()[:-2]):
        if frame.filename == __file__ or any(s in frame.filename for s in skip):
            continue
        return f"{Path(frame.filename).parent.name}/{Path(frame.filename).name}:{frame.lineno} {frame.name}"
    return "?"


def install_network_guard() -> None:
    """Refuse DNS look-ups and Internet connects in this process; record each attempt."""
    real_getaddrinfo = socket.getaddrinfo
    real_connect = socket.socket.connect
    real_connect_ex = socket.socket.connect_ex

    def note(what: str) -> OSError:
        msg = f"{what} (from {_caller()})"
        BLOCKED.append(msg)
        print(f"train_yolo_seg: blocked network access: {msg}", file=sys.stderr, flush=True)
        return OSError(f"network access blocked by train_yolo_seg.py: {what}")

    def getaddrinfo(host, port, *args, **kwargs):
        if host in (None, "localhost", "127.0.0.1", "::1"):
            return real_getaddrinfo(host, port, *args, **kwargs)
        raise note(f"getaddrinfo {host}:{port}")

    def connect(self, address):
        if self.family in (socket.AF_INET, socket.AF_INET6):
            raise note(f"connect {address}")
        return real_connect(self, address)

    def connect_ex(self, address):
        if self.family in (socket.AF_INET, socket.AF_INET6):
            raise note(f"connect_ex {address}")
        return real_connect_ex(self, address)

    socket.getaddrinfo = getaddrinfo
    socket.socket.connect = connect
    socket.socket.connect_ex = connect_ex


def prepare_ultralytics_env(config_dir: Path) -> None:
    """Environment ultralytics reads at import: offline, no auto-install, a private config dir."""
    os.environ["YOLO_OFFLINE"] = "1"
    os.environ["YOLO_AUTOINSTALL"] = "false"
    os.environ["YOLO_CONFIG_DIR"] = str(config_dir)
    os.environ.setdefault("MPLBACKEND", "Agg")
    try:
        import matplotlib
    except ImportError as e:
        raise MissingPackage(f"matplotlib is not installed ({e}); it comes with ultralytics") from e
    dejavu = Path(matplotlib.get_data_path()) / "fonts/ttf/DejaVuSans.ttf"
    user_dir = config_dir / "Ultralytics"  # ultralytics' USER_CONFIG_DIR: $YOLO_CONFIG_DIR/Ultralytics
    user_dir.mkdir(parents=True, exist_ok=True)
    if dejavu.is_file():
        for name in ("Arial.ttf", "Arial.Unicode.ttf"):
            shutil.copyfile(dejavu, user_dir / name)


# ---------------------------------------------------------------------------------------------
# Inputs


def count_images(folder: Path) -> int:
    if not folder.is_dir():
        return 0
    return sum(1 for p in folder.rglob("*") if p.suffix.lower() in IMG_SUFFIXES)


def read_dataset(data_dir: Path, run_dir: Path) -> tuple[Path, dict, dict[str, int]]:
    """Check the dataset folder and write run/data.yaml with an absolute `path:`."""
    try:
        import yaml
    except ImportError as e:
        raise MissingPackage(f"PyYAML is not installed in {sys.executable} ({e}); it comes with ultralytics") from e

    if not data_dir.is_dir():
        raise UsageError(f"--data {data_dir}: no such folder (expected a `ksi data export --format yolo` output)")
    src = data_dir / "data.yaml"
    if not src.is_file():
        raise UsageError(f"--data {data_dir}: no data.yaml in it (expected a `ksi data export --format yolo` output)")
    try:
        data = yaml.safe_load(src.read_text())
    except yaml.YAMLError as e:
        raise UsageError(f"{src}: not valid YAML: {e}") from e
    if not isinstance(data, dict):
        raise UsageError(f"{src}: expected a mapping with train, val, names")
    for key in ("train", "val", "names"):
        if key not in data:
            raise UsageError(f"{src}: no `{key}:` entry")
    root = Path(data.get("path") or data_dir)
    if not root.is_absolute():
        root = (data_dir / root).resolve()
    counts = {}
    for split in ("train", "val"):
        rel = data[split]
        if not isinstance(rel, str):
            raise UsageError(f"{src}: `{split}:` must be one folder, got {rel!r}")
        n = count_images(root / rel)
        if n == 0:
            raise UsageError(f"{src}: split `{split}` ({root / rel}) has no images")
        counts[split] = n
    out = dict(data)
    out["path"] = str(root)
    run_dir.mkdir(parents=True, exist_ok=True)
    dst = run_dir / "data.yaml"
    dst.write_text(
        f"# {src} with an absolute path: for ultralytics (written by tools/train_yolo_seg.py)\n"
        + yaml.safe_dump(out, sort_keys=False)
    )
    names = data["names"]
    names = dict(enumerate(names)) if isinstance(names, list) else {int(k): v for k, v in names.items()}
    return dst, names, counts


def check_model_arg(model: str) -> str:
    p = Path(model)
    if p.is_file():
        return str(p.resolve())
    if p.suffix in (".yaml", ".yml") and len(p.parts) == 1:
        return model  # one of ultralytics' built-in model yamls, resolved by ultralytics
    if p.suffix in (".yaml", ".yml"):
        raise UsageError(f"--model {model}: no such file")
    raise UsageError(
        f"--model {model}: not a local file; only model yamls (e.g. yolov8n-seg.yaml, random init) or "
        "local .pt files are accepted, nothing is downloaded"
    )


INSTALL_HINT = "pip install -r tools/requirements-train.txt (see the docstring of tools/train_yolo_seg.py)"


def check_packages() -> None:
    """Fail before any work when a required package cannot be found (nothing is imported yet)."""
    import importlib.util

    for name in ("ultralytics", "torch", "onnx", "yaml", "matplotlib"):
        if importlib.util.find_spec(name) is None:
            raise MissingPackage(f"{name} is not installed in {sys.executable}: {INSTALL_HINT}")


def import_packages() -> dict:
    """Import what training and export need, with an install hint when something is missing."""
    mods = {}
    for name in ("torch", "ultralytics", "onnx"):
        try:
            mods[name] = __import__(name)
        except ImportError as e:
            raise MissingPackage(f"{name} cannot be imported in {sys.executable} ({e}): {INSTALL_HINT}") from e
    for name in ("onnxslim", "onnxruntime"):
        try:
            mods[name] = __import__(name)
        except ImportError:
            mods[name] = None
    return mods


# ---------------------------------------------------------------------------------------------
# Outputs


def write_json_atomic(path: Path, doc: dict) -> None:
    """Temp file in the same folder, fsync, rename, fsync the folder."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(doc, f, indent=2)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    dfd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dfd)
    finally:
        os.close(dfd)


def copy_atomic(src: Path, dst: Path) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{dst.name}.", suffix=".tmp", dir=dst.parent)
    os.close(fd)
    try:
        shutil.copyfile(src, tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, dst)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def cpu_seconds() -> float:
    """User + system time of this process (all threads) and of its reaped children."""
    s = resource.getrusage(resource.RUSAGE_SELF)
    c = resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def epoch_times(results_csv: Path) -> list[float]:
    """Wall seconds of each epoch from ultralytics' results.csv (its `time` column is cumulative)."""
    import csv

    if not results_csv.is_file():
        return []
    with open(results_csv) as f:
        rows = [{k.strip(): v for k, v in r.items()} for r in csv.DictReader(f)]
    if not rows or "time" not in rows[0]:
        return []
    cum = [float(r["time"]) for r in rows]
    return [round(b - a, 2) for a, b in zip([0.0] + cum[:-1], cum)]


def metrics_doc(metrics, names: dict[int, str]) -> dict:
    """Overall and per-class box / mask AP from ultralytics' SegmentMetrics."""
    idx = [int(i) for i in metrics.ap_class_index]
    nt_class = [int(n) for n in metrics.nt_per_class]
    nt_image = [int(n) for n in metrics.nt_per_image]
    box_ap, seg_ap = metrics.box.all_ap, metrics.seg.all_ap  # (classes with labels, 10 IoU thresholds)
    per_class = []
    for c, name in sorted(names.items()):
        row = {"class": name, "index": c, "images": nt_image[c], "instances": nt_class[c]}
        if c in idx:
            k = idx.index(c)
            row.update(
                mask_ap50_95=round(float(seg_ap[k].mean()), 5),
                mask_ap50=round(float(seg_ap[k, 0]), 5),
                box_ap50_95=round(float(box_ap[k].mean()), 5),
                box_ap50=round(float(box_ap[k, 0]), 5),
                mask_precision=round(float(metrics.seg.p[k]), 5),
                mask_recall=round(float(metrics.seg.r[k]), 5),
            )
        else:
            row.update(mask_ap50_95=None, mask_ap50=None, box_ap50_95=None, box_ap50=None)
        per_class.append(row)
    return {
        "box_map50_95": round(float(metrics.box.map), 5),
        "box_map50": round(float(metrics.box.map50), 5),
        "mask_map50_95": round(float(metrics.seg.map), 5),
        "mask_map50": round(float(metrics.seg.map50), 5),
        "classes_in_mean": [names[c] for c in idx],
        "per_class": per_class,
        "speed_ms_per_image": {k: round(float(v), 2) for k, v in metrics.speed.items()},
    }


def onnx_metadata(onnx_mod, path: Path) -> dict:
    import ast

    m = onnx_mod.load(str(path))
    meta = {p.key: p.value for p in m.metadata_props}
    doc = {
        "bytes": path.stat().st_size,
        "opset": max((o.version for o in m.opset_import if o.domain in ("", "ai.onnx")), default=None),
        "inputs": {i.name: [d.dim_value or d.dim_param for d in i.type.tensor_type.shape.dim] for i in m.graph.input},
        "outputs": {o.name: [d.dim_value or d.dim_param for d in o.type.tensor_type.shape.dim] for o in m.graph.output},
        "task": meta.get("task"),
    }
    for key in ("names", "imgsz"):
        try:
            doc[key] = ast.literal_eval(meta[key]) if key in meta else None
        except (ValueError, SyntaxError):
            doc[key] = meta[key]
    return doc


# ---------------------------------------------------------------------------------------------


def run(args: argparse.Namespace) -> int:
    check_packages()
    out = Path(args.out).resolve()
    run_dir = out / "run"
    if (out / "metrics.json").exists() or (out / "model.onnx").exists() or run_dir.exists():
        if not args.overwrite:
            raise UsageError(f"--out {out}: holds a previous run (model.onnx, metrics.json or run/); pass --overwrite")
        shutil.rmtree(run_dir, ignore_errors=True)
        for name in ("model.onnx", "metrics.json"):
            (out / name).unlink(missing_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    model_arg = check_model_arg(args.model)
    data_yaml, names, counts = read_dataset(Path(args.data).resolve(), run_dir)

    with tempfile.TemporaryDirectory(prefix="ksi-yolo-config-") as cfg:
        prepare_ultralytics_env(Path(cfg))
        if not args.allow_network:
            install_network_guard()
        mods = import_packages()
        torch, ultralytics, onnx_mod = mods["torch"], mods["ultralytics"], mods["onnx"]
        from ultralytics import YOLO
        from ultralytics.utils import SETTINGS

        if args.threads:
            import ultralytics.utils.torch_utils as torch_utils

            torch_utils.NUM_THREADS = args.threads  # select_device() sets torch's thread count from it
        SETTINGS.update({k: False for k in ("sync", "clearml", "comet", "dvc", "mlflow", "raytune", "tensorboard", "wandb")})
        simplify = mods["onnxslim"] is not None and mods["onnxruntime"] is not None
        if not simplify:
            print("train_yolo_seg: onnxslim or onnxruntime missing: the ONNX export is not simplified", file=sys.stderr)

        common = dict(imgsz=args.imgsz, batch=args.batch, workers=args.workers, device="cpu", plots=not args.no_plots)
        model = YOLO(model_arg, task="segment")
        wall0, cpu0 = time.perf_counter(), cpu_seconds()
        extra = {"time": args.hours} if args.hours else {}
        model.train(
            data=str(data_yaml),
            epochs=args.epochs,
            **extra,
            seed=args.seed,
            deterministic=True,
            pretrained=False,
            amp=False,
            project=str(run_dir),
            name="train",
            exist_ok=True,
            verbose=True,
            **common,
        )
        train_wall, train_cpu = time.perf_counter() - wall0, cpu_seconds() - cpu0
        trainer = model.trainer
        train_dir = Path(trainer.save_dir)
        best = train_dir / "weights/best.pt"
        if not best.is_file():
            best = train_dir / "weights/last.pt"
        if not best.is_file():
            raise RuntimeError(f"training finished without a checkpoint in {train_dir / 'weights'}")
        workers_used = getattr(getattr(trainer, "train_loader", None), "num_workers", None)

        wall1, cpu1 = time.perf_counter(), cpu_seconds()
        val = YOLO(str(best), task="segment").val(
            data=str(data_yaml), split="val", project=str(run_dir), name="val", exist_ok=True, **common
        )
        val_wall, val_cpu = time.perf_counter() - wall1, cpu_seconds() - cpu1

        exported = YOLO(str(best), task="segment").export(
            format="onnx", imgsz=args.imgsz, opset=args.opset, simplify=simplify, dynamic=False, device="cpu"
        )
        onnx_path = out / "model.onnx"
        copy_atomic(Path(exported), onnx_path)
        meta = onnx_metadata(onnx_mod, onnx_path)
        if meta.get("names") and {int(k): v for k, v in meta["names"].items()} != names:
            raise RuntimeError(f"{onnx_path}: metadata names {meta['names']} differ from data.yaml's {names}")

        per_epoch = epoch_times(train_dir / "results.csv")
        epochs_run = len(per_epoch) or args.epochs
        doc = {
            "tool": "tools/train_yolo_seg.py",
            "versions": {
                "python": sys.version.split()[0],
                "ultralytics": ultralytics.__version__,
                "torch": torch.__version__,
                "onnx": onnx_mod.__version__,
                "onnxslim": getattr(mods["onnxslim"], "__version__", None),
                "onnxruntime": getattr(mods["onnxruntime"], "__version__", None),
            },
            "settings": {
                "data": str(Path(args.data).resolve()),
                "model": args.model,
                "epochs": epochs_run,
                "epochs_requested": args.epochs,
                "hours": args.hours or None,
                "imgsz": args.imgsz,
                "batch": args.batch,
                "workers_requested": args.workers,
                "workers_used": workers_used,
                "seed": args.seed,
                "device": "cpu",
                "threads_requested": args.threads or None,
                "torch_threads": torch.get_num_threads(),
                "opset": args.opset,
                "simplify": simplify,
            },
            "dataset": {"train_images": counts["train"], "val_images": counts["val"], "names": names},
            "training": {
                "wall_s": round(train_wall, 1),
                "cpu_s": round(train_cpu, 1),
                "epoch_wall_s": per_epoch,
                "wall_s_per_epoch": round(train_wall / epochs_run, 1),
                "cpu_s_per_epoch": round(train_cpu / epochs_run, 1),
                "checkpoint": str(best.relative_to(out)),
                "note": "wall and CPU time of model.train(): every epoch's training and validation, plus the final validation of best.pt",
            },
            "validation": {
                "split": "val",
                "wall_s": round(val_wall, 1),
                "cpu_s": round(val_cpu, 1),
                "thresholds": "ultralytics' val defaults: conf 0.001, NMS IoU 0.7, AP over IoU 0.50:0.95",
                **metrics_doc(val, names),
            },
            "onnx": {"path": "model.onnx", **meta},
            "network_blocked": list(BLOCKED),
        }
        write_json_atomic(out / "metrics.json", doc)

    v = doc["validation"]
    print(f"\ntrain_yolo_seg: {epochs_run} epochs at imgsz {args.imgsz}: {train_wall:.0f} s wall, {train_cpu:.0f} s CPU")
    print(f"  val ({counts['val']} images): box mAP50-95 {v['box_map50_95']:.4f} mAP50 {v['box_map50']:.4f}, "
          f"mask mAP50-95 {v['mask_map50_95']:.4f} mAP50 {v['mask_map50']:.4f}")
    print(f"  {'class':<10} {'inst':>6} {'mask AP50-95':>12} {'mask AP50':>10}")
    for r in v["per_class"]:
        ap = "-" if r["mask_ap50_95"] is None else f"{r['mask_ap50_95']:.4f}"
        ap50 = "-" if r["mask_ap50"] is None else f"{r['mask_ap50']:.4f}"
        print(f"  {r['class']:<10} {r['instances']:>6} {ap:>12} {ap50:>10}")
    print(f"  wrote {out / 'model.onnx'} ({meta['bytes'] / 1e6:.1f} MB), {out / 'metrics.json'}, {run_dir}/")
    if BLOCKED:
        print(f"  {len(BLOCKED)} network access(es) blocked (listed in metrics.json)")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="YOLO-seg dataset folder (ksi data export --format yolo)")
    ap.add_argument("--model", default="yolov8n-seg.yaml", help="model yaml (random init) or a local .pt")
    ap.add_argument("--epochs", type=int, default=10)
    ap.add_argument(
        "--hours",
        type=float,
        default=0.0,
        help="training budget in hours (ultralytics' `time`: overrides --epochs, re-estimated after every epoch)",
    )
    ap.add_argument("--imgsz", type=int, default=320, help="training, validation and export size (multiple of 32)")
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2, help="data-loader workers (ultralytics uses 0 on the CPU)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--threads", type=int, default=0, help="torch CPU threads (default 0: ultralytics' own, cpu_count - 1 up to 8)"
    )
    ap.add_argument("--opset", type=int, default=17, help="ONNX opset of the export")
    ap.add_argument("--no-plots", action="store_true", help="skip ultralytics' plots (label, result, PR curves)")
    ap.add_argument("--allow-network", action="store_true", help="do not refuse Internet sockets")
    ap.add_argument("--out", required=True, help="output folder: model.onnx, metrics.json, run/")
    ap.add_argument("--overwrite", action="store_true", help="replace a previous run in --out")
    args = ap.parse_args()
    if args.epochs < 1 or args.batch < 1 or args.threads < 0 or args.hours < 0 or args.imgsz < 32 or args.imgsz % 32:
        ap.error("--epochs and --batch must be >= 1, --threads >= 0 and --imgsz a multiple of 32")
    try:
        return run(args)
    except UsageError as e:
        print(f"train_yolo_seg: error: {e}", file=sys.stderr)
        return 2
    except MissingPackage as e:
        print(f"train_yolo_seg: error: {e}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print("train_yolo_seg: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # training / validation / export failure: one line, the traceback above it
        traceback.print_exc()
        print(f"train_yolo_seg: error: {type(e).__name__}: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
