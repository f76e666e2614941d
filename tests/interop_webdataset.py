#!/usr/bin/env python3
"""Reads a coldforge shard folder with Python's webdataset through `pipe:zstd -dc`, as a trainer would.

Usage: python3 tests/interop_webdataset.py SHARD_DIR   (needs: pip install webdataset numpy pillow)
Checks every sample: its image decodes to H×W×3, its metadata names its key, and the count matches index.json.
"""
import io
import json
import sys
from pathlib import Path

import numpy as np
import webdataset as wds
from PIL import Image

d = Path(sys.argv[1])
index = json.loads((d / "index.json").read_text())
urls = [f"pipe:zstd -dc {d / s['name']}" for s in index["shards"]]
n = 0
for sample in wds.WebDataset(urls, shardshuffle=False):
    key = sample["__key__"]
    meta = json.loads(sample["json"])
    assert meta["key"] == key, (meta["key"], key)
    ext = index["config"]["codec"]
    data = sample[ext]
    arr = np.load(io.BytesIO(data)) if ext == "npy" else np.asarray(Image.open(io.BytesIO(data)))
    assert arr.ndim == 3 and arr.shape[2] == 3 and arr.dtype == np.uint8, arr.shape
    assert key in index["samples"]
    n += 1
assert n == index["total"], (n, index["total"])
print(f"read {n} samples from {len(urls)} shards with webdataset {wds.__version__ if hasattr(wds, '__version__') else ''}")
