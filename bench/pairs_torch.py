#!/usr/bin/env python3
"""Pairs/s into a PyTorch DataLoader: coldforge.PairDataset against webdataset + PIL with pairing in
Python, on the same JPEG shards, in one run (docs/performance.md, "python").

Both sides give the same thing per pair: two float32 3 x H x W arrays in [0, 1] at the shards' size (with
`--dtype uint8`: two uint8 3 x H x W arrays, the pixels, for conversion where the batch is used) and a
float label, batched by a DataLoader with the same workers and batch size. The same DataLoader over a
dataset that only returns fresh tensors of that shape (no reading or decoding) is timed too: the ceiling
that moving the batches between processes sets for any reader.
- coldforge: `coldforge.PairDataset(SHARDS, task=..., size=(H, W))` (map-style; decoding, resize and
  pairing in the library, the GIL released).
- webdataset: `wds.WebDataset(urls)` over the same shards (plain tar read directly, `.tar.zst` through
  `pipe:zstd -dc`), each sample's JPEG decoded with PIL and converted with NumPy, then paired in Python the
  simple way a script would: each image with a random image kept in a buffer of the last 256, labelled
  by whether their rooms match (the room task), as an IterableDataset split over workers by shard.

Usage: python bench/pairs_torch.py SHARDS [--wds-shards DIR] [--pairs 2000] [--workers 2] [--batch 16]
       [--dtype float32|uint8] [--json]    (needs: pip install ./python torch webdataset pillow)
"""
import argparse
import io
import json
import random
import sys
import time
from pathlib import Path

import numpy as np
import torch
import webdataset as wds
from PIL import Image

import coldforge


class WdsPairs(torch.utils.data.IterableDataset):
    def __init__(self, urls, count, dtype="float32"):
        self.urls, self.count, self.dtype = urls, count, dtype

    def __iter__(self):
        info = torch.utils.data.get_worker_info()
        share = self.count if info is None else self.count // info.num_workers
        rng = random.Random(0 if info is None else info.id)
        buffer, made = [], 0
        while made < share:
            ds = wds.WebDataset(self.urls, shardshuffle=False)  # split over workers by shard
            for sample in ds:
                img = np.asarray(Image.open(io.BytesIO(sample["jpg"])).convert("RGB"))
                if self.dtype == "uint8":
                    x = np.ascontiguousarray(img.transpose(2, 0, 1))
                else:
                    x = np.ascontiguousarray(img.astype(np.float32).transpose(2, 0, 1)) / 255.0
                room = json.loads(sample["json"])["room"]
                if buffer:
                    y, other = rng.choice(buffer)
                    yield x, y, np.float32(room != other)
                    made += 1
                    if made >= share:
                        return
                buffer.append((x, room))
                if len(buffer) > 256:
                    buffer.pop(rng.randrange(len(buffer)))


class Fresh(torch.utils.data.Dataset):
    """Only the transport: each pair two new tensors of the images' shape and dtype."""

    def __init__(self, count, shape, dtype):
        self.count, self.shape, self.dtype = count, shape, getattr(torch, dtype)

    def __len__(self):
        return self.count

    def __getitem__(self, i):
        return torch.empty(self.shape, dtype=self.dtype), torch.empty(self.shape, dtype=self.dtype), torch.tensor(1.0)


def rate(dataset, workers, batch, **kw):
    loader = torch.utils.data.DataLoader(dataset, batch_size=batch, num_workers=workers, **kw)
    started, n = time.perf_counter(), 0
    for a, b, label in loader:
        n += len(label)
    return n, time.perf_counter() - started


def main():
    p = argparse.ArgumentParser()
    p.add_argument("shards", type=Path, help="a JPEG shard folder (either container)")
    p.add_argument("--wds-shards", type=Path, help="the folder webdataset reads (default: SHARDS)")
    p.add_argument("--pairs", type=int, default=2000)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--dtype", choices=["float32", "uint8"], default="float32")
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    torch.set_num_threads(1)
    shards = coldforge.Shards(a.shards)
    first = shards[shards.keys()[0]][0]
    h, w = first.shape[:2]
    wdir = a.wds_shards or a.shards
    windex = json.loads((wdir / "index.json").read_text())
    plain = windex["config"].get("container", "tar.zst") == "tar"
    urls = [str(wdir / s["name"]) if plain else f"pipe:zstd -dc {wdir / s['name']}" for s in windex["shards"]]

    ours = coldforge.PairDataset(a.shards, task="room", count=a.pairs, size=(h, w), seed=1, as_tensor=True,
                                 dtype=a.dtype)
    theirs = WdsPairs(urls, a.pairs, a.dtype)
    ceiling = Fresh(a.pairs, (3, h, w), a.dtype)
    items = []
    for name, ds, kw in [("coldforge.PairDataset", ours, {"shuffle": True}), ("webdataset + PIL", theirs, {}),
                         ("transport only (no reading)", ceiling, {})]:
        rate(ds, a.workers, a.batch, **kw)  # warm the page cache and the workers' imports
        n, seconds = rate(ds, a.workers, a.batch, **kw)
        items.append({"item": name, "pairs": n, "seconds": seconds, "pairs_per_second": n / seconds})
    out = {"bench": "pairs into a DataLoader", "size": [h, w], "dtype": a.dtype, "workers": a.workers, "batch": a.batch,
           "shards": str(a.shards), "wds_shards": str(wdir), "wds_container": "tar" if plain else "tar.zst",
           "torch": torch.__version__, "items": items,
           "ratio": items[0]["pairs_per_second"] / items[1]["pairs_per_second"]}
    if a.json:
        json.dump(out, sys.stdout, indent=2)
        print()
    else:
        print(f"pairs into a DataLoader at {h}x{w} {a.dtype}, {a.workers} workers, batch {a.batch}:")
        for it in items:
            print(f"  {it['item']:<28} {it['pairs']:>6} pairs in {it['seconds']:6.2f} s: {it['pairs_per_second']:8.1f} pairs/s")
        print(f"  ratio (coldforge / webdataset): {out['ratio']:.2f}; the transport alone: "
              f"{items[2]['pairs_per_second'] / items[1]['pairs_per_second']:.2f}")


if __name__ == "__main__":
    main()
