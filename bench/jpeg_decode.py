#!/usr/bin/env python3
"""JPEG decoding on one thread, side by side on the same shard samples (docs/performance.md, "JPEG
decode"): Pillow (libjpeg-turbo with its SIMD, what torchvision and most scripts use) against
coldforge's decoder through `coldforge.Shards[key]` (the sample read from its shard, decoded, returned
as a NumPy array), and whether the two give the same pixels.

Pillow decodes bytes already in memory (`Shards.raw`, read before timing) to a NumPy array; coldforge's
time also holds the sample's read from its shard, so the comparison leans toward Pillow.

Usage: python bench/jpeg_decode.py [SHARDS] [--samples 500] [--runs 5] [--json]
Without SHARDS it uses the folder bench/pairs_torch.py makes (/tmp/coldforge-bench-pairs/shards-zst),
making it first the same way if it is not there.
"""
import argparse
import io
import json
import os
import sys
from pathlib import Path

import numpy as np
from PIL import Image, features

import coldforge

sys.path.insert(0, str(Path(__file__).resolve().parent))
from timing import median_us  # noqa: E402


def default_shards() -> Path:
    folder = Path("/tmp/coldforge-bench-pairs/shards-zst")
    if not (folder / "index.json").exists():
        import pairs_torch

        pairs_torch.make_shards(Path("/tmp/coldforge-bench-pairs"))
    return folder


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("shards", nargs="?", type=Path)
    ap.add_argument("--samples", type=int, default=500)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    folder = a.shards or default_shards()
    shards = coldforge.Shards(folder)
    keys = shards.keys()
    keys = keys[:: max(1, len(keys) // a.samples)][: a.samples]
    raw = [shards.raw(k) for k in keys]

    def pil():
        return [np.asarray(Image.open(io.BytesIO(b)).convert("RGB")) for b in raw]

    def ours():
        return [shards[k][0] for k in keys]

    identical = sum(np.array_equal(p, o) for p, o in zip(pil(), ours()))
    pil_us = median_us(pil, a.runs)[0] / len(keys)
    ours_us = median_us(ours, a.runs)[0] / len(keys)
    report = {
        "shards": str(folder),
        "samples": len(keys),
        "size": list(shards[keys[0]][0].shape[:2]),
        "libjpeg_turbo": features.version("libjpeg_turbo"),
        "pillow_us_per_image": pil_us,
        "coldforge_us_per_image": ours_us,
        "coldforge_speed_vs_pillow": pil_us / ours_us,
        "identical_samples": identical,
        "threads": 1,
        "cpu": next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?"),
    }
    if a.json:
        print(json.dumps(report, indent=2))
        return
    print(f"jpeg_decode: {len(keys)} samples of {folder} ({report['size'][0]}×{report['size'][1]}), one thread, {report['cpu']}")
    print(f"  Pillow (libjpeg-turbo {report['libjpeg_turbo']})  {pil_us:8.1f} µs/image")
    print(f"  coldforge (Shards[key], read + decode)  {ours_us:8.1f} µs/image  ({pil_us / ours_us:.2f}× Pillow's speed)")
    print(f"  identical pixels: {identical} of {len(keys)} samples")


if __name__ == "__main__":
    main()
