#!/usr/bin/env python3
"""Pairs/s into a PyTorch training loop, side by side in one run (docs/performance.md, "python"):
webdataset + PIL through a DataLoader, coldforge.PairDataset through the same DataLoader, the native
coldforge.PairLoader (the library's threads, no worker processes), and the decode bound (one thread's
read + decode rate x threads / 2 images a pair), on the same JPEG shards.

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

- PairLoader: `coldforge.PairLoader(SHARDS, task=..., size=(H, W), batch_size=B, threads=WORKERS)`,
  iterated as a training loop would (its tensors dropped as they come).

Usage: python bench/pairs_torch.py [SHARDS] [--wds-shards DIR] [--pairs 3000] [--workers 2] [--batch 16]
       [--dtype float32|uint8|both] [--json]    (needs: pip install ./python torch webdataset pillow)
Without SHARDS it makes them first with the coldforge binary (COLDFORGE_BIN, default
target/release/coldforge): a synthetic building at scale 0.1, training set 1 unwrapped to 128 x 512,
the `small` plan's variants of it as JPEG shards in both containers, under /tmp/coldforge-bench-pairs.
"""
import argparse
import os
import subprocess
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


def make_shards(root):
    """A JPEG shard folder of 128 x 512 panoramas in each container, made by the coldforge binary."""
    binary = os.environ.get("COLDFORGE_BIN", str(Path(__file__).resolve().parents[1] / "target/release/coldforge"))
    zst, tar = root / "shards-zst", root / "shards-tar"
    if (zst / "index.json").exists() and (tar / "index.json").exists():
        return zst, tar
    root.mkdir(parents=True, exist_ok=True)
    steps = [
        ["synth", "--out", root / "b", "--scale", "0.1", "--seed", "2009", "--force"],
        ["ingest", root / "b", "--out", root / "m"],
        ["sets", "--manifests", root / "m", "--preset", "paper", "--out", root / "s"],
        ["unwrap", "--manifest", root / "s" / "training1.csv", "--calib", root / "b" / "synth.json",
         "--out", root / "p", "--size", "128x512", "--force"],
        ["materialize", "--plan", "small", "--set", root / "p" / "panoramas.csv", "--out", zst, "--seed", "1"],
        ["materialize", "--plan", "small", "--set", root / "p" / "panoramas.csv", "--out", tar, "--seed", "1",
         "--container", "tar"],
    ]
    for step in steps:
        print("  $ coldforge", " ".join(map(str, step)), file=sys.stderr)
        subprocess.run([binary, *map(str, step)], check=True, stdout=subprocess.DEVNULL)
    return zst, tar


def loader_rate(loader):
    started, n = time.perf_counter(), 0
    for a, b, label in loader:
        n += len(label)
    return n, time.perf_counter() - started


def decode_rate(shards, keys):
    """Images per second one thread reads and decodes (Images.load: the key table, the shard, the decode)."""
    images = coldforge.Images(shards)
    for k in keys[:20]:
        images.load(k)
    started = time.perf_counter()
    for k in keys:
        images.load(k)
    return len(keys) / (time.perf_counter() - started)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("shards", type=Path, nargs="?", help="a JPEG shard folder (either container); default: made here")
    p.add_argument("--wds-shards", type=Path, help="the folder webdataset reads (default: SHARDS)")
    p.add_argument("--pairs", type=int, default=3000)
    p.add_argument("--workers", type=int, default=2, help="DataLoader workers, and PairLoader threads")
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--dtype", choices=["float32", "uint8", "both"], default="both")
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    torch.set_num_threads(1)
    if a.shards is None:
        a.shards, made_tar = make_shards(Path("/tmp/coldforge-bench-pairs"))
        a.wds_shards = a.wds_shards or made_tar
    shards = coldforge.Shards(a.shards)
    keys = shards.keys()
    first = shards[keys[0]][0]
    h, w = first.shape[:2]
    wdir = a.wds_shards or a.shards
    windex = json.loads((wdir / "index.json").read_text())
    plain = windex["config"].get("container", "tar.zst") == "tar"
    urls = [str(wdir / s["name"]) if plain else f"pipe:zstd -dc {wdir / s['name']}" for s in windex["shards"]]

    dtypes = ["float32", "uint8"] if a.dtype == "both" else [a.dtype]
    items = []
    for dtype in dtypes:
        ours = coldforge.PairDataset(a.shards, task="room", count=a.pairs, size=(h, w), seed=1, as_tensor=True,
                                     dtype=dtype)
        theirs = WdsPairs(urls, a.pairs, dtype)
        ceiling = Fresh(a.pairs, (3, h, w), dtype)
        for name, ds, kw in [("webdataset + PIL", theirs, {}), ("coldforge.PairDataset", ours, {"shuffle": True}),
                             ("transport only (no reading)", ceiling, {})]:
            rate(ds, a.workers, a.batch, **kw)  # warm the page cache and the workers' imports
            n, seconds = rate(ds, a.workers, a.batch, **kw)
            items.append({"item": name, "dtype": dtype, "pairs": n, "seconds": seconds, "pairs_per_second": n / seconds})
        native = coldforge.PairLoader(a.shards, task="room", count=a.pairs, size=(h, w), seed=1, batch_size=a.batch,
                                      dtype=dtype, threads=a.workers)
        loader_rate(native)
        n, seconds = loader_rate(native)
        items.append({"item": "coldforge.PairLoader", "dtype": dtype, "pairs": n, "seconds": seconds,
                      "pairs_per_second": n / seconds})
    sample = random.Random(0).sample(keys, min(len(keys), 600))
    per_thread = decode_rate(a.shards, sample)
    bound = per_thread * a.workers / 2
    out = {"bench": "pairs into a training loop", "size": [h, w], "workers": a.workers, "batch": a.batch,
           "shards": str(a.shards), "wds_shards": str(wdir), "wds_container": "tar" if plain else "tar.zst",
           "torch": torch.__version__, "items": items,
           "decode": {"images_per_second_one_thread": per_thread, "threads": a.workers,
                      "bound_pairs_per_second": bound}}
    for dtype in dtypes:
        by = {it["item"]: it["pairs_per_second"] for it in items if it["dtype"] == dtype}
        base = by["webdataset + PIL"]
        out[f"ratios_{dtype}"] = {
            "pairdataset_to_webdataset": by["coldforge.PairDataset"] / base,
            "pairloader_to_webdataset": by["coldforge.PairLoader"] / base,
            "pairloader_to_decode_bound": by["coldforge.PairLoader"] / bound,
        }
    if a.json:
        json.dump(out, sys.stdout, indent=2)
        print()
    else:
        print(f"pairs into a training loop at {h}x{w}, {a.workers} workers / threads, batch {a.batch}:")
        for it in items:
            print(f"  {it['item']:<28} {it['dtype']:<8} {it['pairs']:>6} pairs in {it['seconds']:6.2f} s: "
                  f"{it['pairs_per_second']:8.1f} pairs/s")
        print(f"  decode bound: {per_thread:.0f} images/s a thread x {a.workers} / 2 = {bound:.0f} pairs/s")
        for dtype in dtypes:
            r = out[f"ratios_{dtype}"]
            print(f"  {dtype}: PairLoader / webdataset {r['pairloader_to_webdataset']:.2f}, "
                  f"PairDataset / webdataset {r['pairdataset_to_webdataset']:.2f}, "
                  f"PairLoader / decode bound {r['pairloader_to_decode_bound']:.2f}")


if __name__ == "__main__":
    main()
