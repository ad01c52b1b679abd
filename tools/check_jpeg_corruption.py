#!/usr/bin/env python3
"""Cross-check of ksi-record's JPEG entropy check against OpenCV (libjpeg-turbo).

Issue 17 item 6: a frame whose entropy-coded data is scrambled must be reported, as libjpeg
reports it ("Corrupt JPEG data: ..."). This tool tells, per file, whether OpenCV's
`cv2.imdecode` reports corruption: libjpeg prints its warnings on the C-level stderr (fd 2),
not through Python, so fd 2 is redirected into a temporary file around each decode.

Usage:
  check_jpeg_corruption.py DIR [--json]
      every *.jpg / *.jpeg in DIR, one line per file: name, corrupt|clean, libjpeg's message
  check_jpeg_corruption.py --scramble CLEAN.jpg OUTDIR [--count 200]
      writes the scrambles ksi-record's tests use (64 bytes XORed at varying offsets of the
      entropy-coded data, xorshift32 seeded 0x12345678) as OUTDIR/scramble_NNN.jpg, then checks
      them as above

With --json the output is one JSON object per line: {"file", "corrupt", "decoded", "message"};
the Rust test `scrambles_reported_by_opencv_are_reported_by_the_check` (tests/jpeg_check.rs,
run when KSI_JPEG_PYTHON names a python with opencv-python-headless) reads it.

Needs: opencv-python-headless, numpy.
"""

import argparse
import json
import os
import sys
import tempfile


def opencv_verdict(data: bytes):
    """(decoded, message) of cv2.imdecode on `data`; `message` is what libjpeg wrote to fd 2."""
    import cv2
    import numpy as np

    buf = np.frombuffer(data, dtype=np.uint8)
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as capture:
        os.dup2(capture.fileno(), 2)
        try:
            img = cv2.imdecode(buf, cv2.IMREAD_COLOR)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        capture.seek(0)
        message = capture.read().decode("utf-8", "replace").strip()
    return img is not None, message


def is_corrupt(decoded: bool, message: str) -> bool:
    """libjpeg's corrupt-data warnings, its premature-EOF warning, or a failed decode."""
    return (not decoded) or "Corrupt JPEG data" in message or "Premature end of JPEG file" in message


def xorshift32(state: int) -> int:
    state ^= (state << 13) & 0xFFFFFFFF
    state ^= state >> 17
    state ^= (state << 5) & 0xFFFFFFFF
    return state


def scrambles(good: bytes, count: int):
    """The same scrambles as the Rust tests: 64 bytes XORed with (xorshift & 0xff) | 1."""
    state = 0x12345678
    n = len(good)
    for k in range(count):
        bad = bytearray(good)
        start = n // 4 + (k * 37) % (n // 2)
        for i in range(start, min(start + 64, n - 2)):
            state = xorshift32(state)
            bad[i] ^= (state & 0xFF) | 1
        yield bytes(bad)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir", nargs="?", help="folder of JPEGs to check")
    ap.add_argument("--scramble", nargs=2, metavar=("CLEAN", "OUTDIR"), help="write scrambles of CLEAN into OUTDIR, check them")
    ap.add_argument("--count", type=int, default=200)
    ap.add_argument("--json", action="store_true", help="one JSON object per file")
    args = ap.parse_args()
    if args.scramble:
        clean, folder = args.scramble
        os.makedirs(folder, exist_ok=True)
        with open(clean, "rb") as f:
            good = f.read()
        for k, bad in enumerate(scrambles(good, args.count)):
            with open(os.path.join(folder, f"scramble_{k:03}.jpg"), "wb") as f:
                f.write(bad)
    elif args.dir:
        folder = args.dir
    else:
        ap.error("give DIR or --scramble CLEAN OUTDIR")
    names = sorted(n for n in os.listdir(folder) if n.lower().endswith((".jpg", ".jpeg")))
    corrupt = 0
    for name in names:
        with open(os.path.join(folder, name), "rb") as f:
            decoded, message = opencv_verdict(f.read())
        bad = is_corrupt(decoded, message)
        corrupt += bad
        if args.json:
            print(json.dumps({"file": name, "corrupt": bad, "decoded": decoded, "message": message}))
        else:
            print(f"{name}\t{'corrupt' if bad else 'clean'}\t{message.splitlines()[0] if message else ''}")
    if not args.json:
        print(f"OpenCV reports {corrupt}/{len(names)} files corrupt")
    return 0


if __name__ == "__main__":
    sys.exit(main())
