#!/usr/bin/env python3
"""coldforge.Recipe called from Python against `coldforge bench effects` (the same effects in Rust) and,
when OpenCV is installed, against bench/effects_opencv.py, all on the same 128x512 panorama in one run
(docs/performance.md, "python").

For each recipe of `bench effects`: the median of RUNS calls of `recipe(image)` from Python (a new array
each call: the conversion of the NumPy array in and of the result out is part of it), the Rust median of
the same effect, and their difference — the cost of the call from Python. The call overhead alone is
also timed: `Recipe("brightness(0)")` on a 1x1 image.

Usage: python bench/effects_python.py [--coldforge target/release/coldforge] [--runs 300] [--json]
       (needs: pip install ./python; OpenCV optional: pip install opencv-python-headless)
"""
import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

import coldforge

sys.path.insert(0, str(Path(__file__).parent))
from timing import median_us  # noqa: E402


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--coldforge", default="target/release/coldforge")
    p.add_argument("--runs", type=int, default=300)
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    with tempfile.TemporaryDirectory() as d:
        rust = json.loads(subprocess.run([a.coldforge, "--json", "bench", "effects", "--runs", str(a.runs),
                                          "--export", d], check=True, capture_output=True, text=True).stdout)
        image = np.asarray(Image.open(Path(d) / "pano.png").convert("RGB"))
        opencv = None
        try:
            import cv2  # noqa: F401

            out = subprocess.run([sys.executable, str(Path(__file__).parent / "effects_opencv.py"), d,
                                  "--runs", str(a.runs), "--json"], capture_output=True, text=True)
            opencv = json.loads(out.stdout) if out.returncode == 0 else None
        except ImportError:
            pass
    one = np.zeros((1, 1, 3), np.uint8)
    noop = coldforge.Recipe("brightness(0)")
    overhead, _ = median_us(lambda: noop(one), a.runs)
    items = []
    for r in rust["items"]:
        text = r["item"]
        if text.startswith("("):
            continue
        recipe = coldforge.Recipe(text)
        med, mn = median_us(lambda: recipe(image), a.runs)
        items.append({"item": text, "python_median_us": med, "python_min_us": mn, "rust_median_us": r["median_us"],
                      "difference_us": med - r["median_us"]})
    out = {"bench": "effects from Python", "size": list(image.shape[:2]), "runs": a.runs, "threads": 1,
           "call_overhead_us": overhead, "items": items, "opencv": opencv}
    if a.json:
        json.dump(out, sys.stdout, indent=2)
        print()
        return
    print(f"coldforge.Recipe from Python, {image.shape[0]}x{image.shape[1]}, {a.runs} runs; "
          f"the call on a 1x1 image: {overhead:.1f} µs")
    for it in items:
        print(f"  {it['item']:<66} python {it['python_median_us']:8.1f} µs   rust {it['rust_median_us']:8.1f} µs"
              f"   difference {it['difference_us']:7.1f} µs")
    if opencv:
        print(f"OpenCV {opencv['opencv']}:")
        for it in opencv["items"]:
            print(f"  {it['item']:<66} median {it['median_us']:8.1f} µs")


if __name__ == "__main__":
    main()
