#!/usr/bin/env python3
"""OpenCV's side of `coldforge bench unwrap`: cv2.remap (INTER_LINEAR) with the same map, one thread.

Usage:
    coldforge bench unwrap --export bench-out        # writes source.jpeg, calib.json, pano_bilinear.png
    python3 bench/unwrap_opencv.py bench-out [--runs 300] [--json]

Builds map_x / map_y from the calibration exactly as the geometry in shared/spec/cold.md (row 0 = outer
radius, column j at θ = θ0 − 2π·j/W, source = (cx + r·cos θ, cy + r·sin θ)), times cv2.imdecode of the JPEG
and cv2.remap, and compares OpenCV's panorama with coldforge's. Needs: pip install opencv-python-headless numpy
"""
import argparse
import json
import math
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
    calib = json.loads((a.dir / "calib.json").read_text())
    jpeg = np.frombuffer((a.dir / "source.jpeg").read_bytes(), dtype=np.uint8)
    src = cv2.imdecode(jpeg, cv2.IMREAD_COLOR)
    h, w = calib["height"], calib["width"]
    i = np.arange(h, dtype=np.float64)[:, None]
    j = np.arange(w, dtype=np.float64)[None, :]
    r = calib["r_outer"] - (calib["r_outer"] - calib["r_inner"]) * i / (h - 1)
    theta = math.radians(calib["theta0_deg"]) - 2 * math.pi * j / w
    map_x = (calib["cx"] + r * np.cos(theta)).astype(np.float32)
    map_y = (calib["cy"] + r * np.sin(theta)).astype(np.float32)
    remap = lambda: cv2.remap(src, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    items = []
    for name, fn in [("jpeg decode (cv2.imdecode)", lambda: cv2.imdecode(jpeg, cv2.IMREAD_COLOR)),
                     ("cv2.remap INTER_LINEAR, float32 maps", remap)]:
        med, mn = median_us(fn, a.runs)
        items.append({"item": name, "median_us": med, "min_us": mn, "runs": a.runs})
    # The same remap with maps converted to OpenCV's fixed-point form once (its fastest path).
    m1, m2 = cv2.convertMaps(map_x, map_y, cv2.CV_16SC2)
    med, mn = median_us(lambda: cv2.remap(src, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0), a.runs)
    items.append({"item": "cv2.remap INTER_LINEAR, CV_16SC2 maps", "median_us": med, "min_us": mn, "runs": a.runs})
    ours = cv2.imread(str(a.dir / "pano_bilinear.png"), cv2.IMREAD_COLOR)
    diff = np.abs(ours.astype(int) - remap().astype(int))
    agreement = {"mean_abs_diff": float(diff.mean()), "max_abs_diff": int(diff.max()), "share_within_1": float((diff <= 1).mean())}
    out = {"bench": "unwrap (OpenCV)", "opencv": cv2.__version__, "threads": 1, "items": items, "agreement_with_coldforge": agreement}
    if a.json:
        json.dump(out, sys.stdout, indent=2)
        print()
    else:
        print(f"OpenCV {cv2.__version__}, one thread, {a.runs} runs")
        for it in items:
            print(f"  {it['item']:<40} median {it['median_us']:>9.1f} µs   min {it['min_us']:>9.1f} µs")
        print(f"  agreement with coldforge's bilinear panorama: mean |diff| {agreement['mean_abs_diff']:.3f}, "
              f"max {agreement['max_abs_diff']}, {100 * agreement['share_within_1']:.2f} % within 1")


if __name__ == "__main__":
    main()
