#!/usr/bin/env python3
"""The memory of coldforge.PairLoader's ring against its estimate (docs/performance.md, "python"): the
peak RSS growth (VmHWM) over one epoch, after the loader and its key table are open, beside the
estimate of prefetch + threads + 1 batch buffers (2 sides x batch x 3 x H x W values).

Usage: python bench/loader_memory.py SHARDS [--pairs 3000] [--batch 16] [--threads 2] [--prefetch 2]
       [--dtype float32|uint8]    (SHARDS: e.g. /tmp/coldforge-bench-pairs/shards-zst from
       bench/pairs_torch.py; run each dtype in a process of its own, as the peak only grows)
"""
import argparse

import coldforge


def peak_mib():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmHWM in /proc/self/status (Linux only)")


def main():
    p = argparse.ArgumentParser()
    p.add_argument("shards")
    p.add_argument("--pairs", type=int, default=3000)
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--prefetch", type=int, default=2)
    p.add_argument("--dtype", choices=["float32", "uint8"], default="float32")
    a = p.parse_args()
    shards = coldforge.Shards(a.shards)
    h, w = shards[shards.keys()[0]][0].shape[:2]
    loader = coldforge.PairLoader(a.shards, count=a.pairs, size=(h, w), seed=1, batch_size=a.batch,
                                  dtype=a.dtype, threads=a.threads, prefetch=a.prefetch, as_tensor=False)
    del shards
    before = peak_mib()
    pairs = sum(len(label) for _, _, label in loader)
    grown = peak_mib() - before
    width = 4 if a.dtype == "float32" else 1
    estimate = (a.prefetch + a.threads + 1) * 2 * a.batch * 3 * h * w * width / 2**20
    print(f"PairLoader {a.dtype} at {h}x{w}, batch {a.batch}, {a.threads} threads, prefetch {a.prefetch}: "
          f"{pairs} pairs; peak RSS grew {grown:.0f} MiB; estimate {estimate:.0f} MiB")


if __name__ == "__main__":
    main()
