#!/usr/bin/env python3
"""coldforge.PairLoader with cache="decoded": pairs/s of each of 7 epochs of 3,000 pairs (batch 16, 2
threads) as the cache fills, float32 and uint8 (docs/performance.md, "python").

Usage: python bench/loader_cache.py [SHARDS]   (default: the shards bench/pairs_torch.py makes)
"""
import sys
import time, coldforge
src=sys.argv[1] if len(sys.argv) > 1 else "/tmp/coldforge-bench-pairs/shards-zst"
for dtype in ["float32","uint8"]:
    l=coldforge.PairLoader(src, task="room", count=3000, size=(128,512), seed=1, batch_size=16, dtype=dtype, threads=2, cache="decoded", as_tensor=False)
    rates=[]
    for e in range(7):
        l.set_epoch(e); t=time.perf_counter(); n=sum(len(x[2]) for x in l); rates.append(n/(time.perf_counter()-t))
    print(dtype, [round(r) for r in rates], "last/first", round(rates[-1]/rates[0],2), l.cached())
