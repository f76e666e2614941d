#!/usr/bin/env python3
"""OpenCV's side of `coldforge bench effects`: the OpenCV/NumPy equivalent of each effect, one thread.

Usage:
    coldforge bench effects --export bench-fx          # writes bench-fx/pano.png
    python3 bench/effects_opencv.py bench-fx [--runs 300] [--json]

Equivalents (as the effects issue names them): cv2.add with a scalar (brightness), cv2.LUT (contrast),
cv2.equalizeHist per channel with split/merge (equalize), cv2.filter2D with the 3×3 kernel (sharpen),
cv2.blur 5×5 (blur), an HSV round trip scaling S (saturation), np.roll (rotation). OpenCV's borders are
not circular (it has no wrap mode for these filters); the work per pixel is the same. Needs:
pip install opencv-python-headless numpy
"""
import argparse
import itertools
import json
import sys
from pathlib import Path

import cv2
import numpy as np
from timing import median_us


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir", type=Path)
    ap.add_argument("--runs", type=int, default=300)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    cv2.setNumThreads(1)
    img = cv2.cvtColor(cv2.imread(str(a.dir / "pano.png"), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    lut = np.clip(np.floor(64.0 + 1.35 * (np.arange(256) - 64.0) + 0.5), 0, 255).astype(np.uint8)
    bgr = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
    turned = [np.ascontiguousarray(np.roll(bgr, (k * 7919) % bgr.shape[1], axis=1)) for k in range(64)]
    copies = itertools.cycle(turned[1:] + turned[:1])
    sharpen = np.array([[0, -1, 0], [-1, 5, -1], [0, -1, 0]], dtype=np.float32)

    def equalize():
        return cv2.merge([cv2.equalizeHist(c) for c in cv2.split(img)])

    def saturation():
        hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
        hsv[:, :, 1] = cv2.multiply(hsv[:, :, 1], 1.7)
        return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)

    cases = [
        ("brightness(50): cv2.add", lambda: cv2.add(img, (50, 50, 50, 0))),
        ("brightness(-50): cv2.subtract", lambda: cv2.subtract(img, (50, 50, 50, 0))),
        ("contrast(1.35): cv2.LUT", lambda: cv2.LUT(img, lut)),
        ("equalize: cv2.equalizeHist per channel", equalize),
        ("sharpen: cv2.filter2D 3x3", lambda: cv2.filter2D(img, -1, sharpen)),
        ("blur: cv2.blur 5x5", lambda: cv2.blur(img, (5, 5))),
        ("saturation(1.7): HSV round trip", saturation),
        ("rotate(115): np.roll", lambda: np.roll(img, 164, axis=1)),
        # The encode alone (the BGR copy cv2.imencode wants is made once, outside the timing), as
        # bench/materialize_opencv.py --encode-only times it.
        ("jpeg(q95): cv2.imencode, 4:2:0", lambda: cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, 95])),
        # The same encode of 64 copies turned by different numbers of columns, in turn (coldforge's last
        # item): an image not coded just before, as in a shard.
        ("jpeg(q95) of 64 turned copies in turn: cv2.imencode", lambda: cv2.imencode(".jpg", next(copies), [cv2.IMWRITE_JPEG_QUALITY, 95])),
    ]
    items = []
    for name, fn in cases:
        med, mn = median_us(fn, a.runs)
        items.append({"item": name, "median_us": med, "min_us": mn, "runs": a.runs})
    out = {"bench": "effects (OpenCV)", "opencv": cv2.__version__, "numpy": np.__version__, "threads": 1, "size": list(img.shape[:2]), "items": items}
    if a.json:
        json.dump(out, sys.stdout, indent=2)
        print()
    else:
        print(f"OpenCV {cv2.__version__}, one thread, {img.shape[0]}x{img.shape[1]}, {a.runs} runs")
        for it in items:
            print(f"  {it['item']:<42} median {it['median_us']:>8.1f} µs   min {it['min_us']:>8.1f} µs")


if __name__ == "__main__":
    main()
