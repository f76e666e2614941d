#!/usr/bin/env python3
"""Reads a coldforge shard folder with Python's webdataset, as a trainer would: a `.tar.zst` folder through
`pipe:zstd -dc`, a plain-tar folder (`materialize --container tar`) straight from its files and also with
wids through its `shardindex.json`.

Usage: python3 tests/interop_webdataset.py SHARD_DIR   (needs: pip install webdataset wids numpy pillow)
Checks every sample: its image decodes to H×W×3, its metadata names its key, its `.cls` member is its
room's position in index.json's classes, and the count matches index.json.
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
config = index["config"]
ext = config["codec"]
classes = config.get("classes", [])
plain = config.get("container", "tar.zst") == "tar"
# Every key, as the shards' sidecars (NAME-XXXXXX.idx.json: [key, offset, length] rows) list them.
keys = {row[0] for sc in d.glob("*.idx.json") for row in json.loads(sc.read_text())["samples"]}
assert len(keys) == index["total"], (len(keys), index["total"])


def check(key, meta_bytes, image_bytes, cls):
    meta = json.loads(meta_bytes)
    assert meta["key"] == key, (meta["key"], key)
    data = image_bytes
    arr = np.load(io.BytesIO(data)) if ext == "npy" else np.asarray(Image.open(io.BytesIO(data)))
    assert arr.ndim == 3 and arr.shape[2] == 3 and arr.dtype == np.uint8, arr.shape
    assert key in keys
    if classes:
        assert int(cls) == classes.index(meta["room"]), (key, cls, meta["room"])


if plain:
    urls = [str(d / s["name"]) for s in index["shards"]]
else:
    urls = [f"pipe:zstd -dc {d / s['name']}" for s in index["shards"]]
n = 0
for sample in wds.WebDataset(urls, shardshuffle=False):
    check(sample["__key__"], sample["json"], sample[ext], sample.get("cls"))
    n += 1
assert n == index["total"], (n, index["total"])
print(f"read {n} samples from {len(urls)} shards with webdataset")

if plain:
    import wids

    ds = wids.ShardListDataset(str(d / "shardindex.json"), transformations=[])
    assert len(ds) == index["total"], (len(ds), index["total"])
    seen = set()
    for i in range(len(ds)):
        sample = ds[i]
        key = sample["__key__"]
        streams = {k: (v.read() if hasattr(v, "read") else v) for k, v in sample.items()}
        check(key, streams[".json"], streams["." + ext], streams.get(".cls"))
        seen.add(key)
    assert seen == keys, "wids gives every key once"
    print(f"wids read {len(seen)} samples by index")
