#!/usr/bin/env python3
"""A Python materialize pipeline, the other side of `coldforge bench materialize` (docs/performance.md,
"materialize"): the same plan shape, quality and container, written with OpenCV, NumPy, tarfile and
zstandard in two processes, as a user without coldforge would.

Usage:
    coldforge bench effects --export bench-fx                 # writes bench-fx/pano.png
    python3 bench/materialize_opencv.py bench-fx/pano.png --sources 64 --out /tmp/py-shards [--json]
    python3 bench/materialize_opencv.py bench-fx/pano.png --encode-only    # the JPEG encode bound

What it does, to match coldforge's work per image:
- sources: the panorama turned by k columns for source k (coldforge's shifted copies), decoded once per
  process;
- the paper plan's 352 variants with the same breakdown (docs/plans.md): global light (cv2.add /
  cv2.subtract), local light shapes (circle, square, trapezoid; a patch fading from its peak to 5 at its
  edge, wrapping across the seam), sharpen (cv2.filter2D 3x3), blur (cv2.blur 5x5), contrast about 64
  (cv2.LUT), equalization (cv2.equalizeHist per channel), saturation (an HSV round trip), rotation
  (np.roll), their combinations, each base recipe also followed by a rotation; parameters drawn from a
  seeded generator per (source, variant);
- one seeded shuffle of all (source, variant) samples, shards of 4096 consecutive positions;
- per sample: JPEG q95 4:2:0 (cv2.imencode), a JSON metadata member and a class member, the three tar
  members compressed as one zstd frame (level 3); a shard is the frames one after the other plus the
  tar end blocks; shards split over the processes.
Its images are not coldforge's bytes (OpenCV's effects and encoder differ); the work per image is the
same. `--encode-only` times cv2.imencode of the panorama alone on one thread: the bound that encoding
puts on images/s (that many processes each doing nothing else).

Needs: pip install opencv-python-headless numpy zstandard
"""
import argparse
import io
import json
import multiprocessing as mp
import random
import sys
import tarfile
import time
from pathlib import Path

import cv2
import numpy as np
import zstandard

VARIANTS_PER_DRAW = 4
SHAPES = ("circle", "square", "trapezoid")


def paper_recipes():
    """The 352 recipes: lists of (op, args) whose parameters are drawn when applied."""
    glob = [[("brightness", 35, 75)], [("brightness", -75, -35)]]
    local = [[("light", s, sign)] for s in SHAPES for sign in (1, -1)]
    single = [[("sharpen",)], [("blur",)], [("contrast", 0.5, 0.8)], [("contrast", 1.2, 1.5)],
              [("equalize",)], [("saturation", 0.3, 0.7)], [("saturation", 1.3, 2.0)]]
    glob_local = [g + l for g in glob for l in local]
    pairs = [[("light", "circle", a), ("light", other, b)]
             for other in ("square", "trapezoid", "circle") for a, b in ((1, 1), (1, -1), (-1, -1))]
    three = [[("light", "circle", 0)] * 3]
    base = glob + local + single + glob_local + pairs + three
    assert len(base) == 37
    out = [r for r in base for _ in range(VARIANTS_PER_DRAW)]
    out += [r + [("rotate",)] for r in base for _ in range(5)]
    out += [[("rotate",)]] * 19
    assert len(out) == 352
    return out


def light(img, shape, sign, rng):
    h, w = img.shape[:2]
    size = rng.randint(15, 40)
    peak = rng.choice((100, 160))
    cx, cy = rng.randrange(w), rng.randrange(h)
    sign = sign or rng.choice((1, -1))
    if shape == "trapezoid" and rng.random() < 0.5:
        flip = -1
    else:
        flip = 1
    y0, y1 = max(0, cy - size), min(h - 1, cy + size)
    dy = (np.arange(y0, y1 + 1) - cy)[:, None].astype(np.float32)
    dx = np.arange(-size, size + 1)[None, :].astype(np.float32)
    if shape == "circle":
        t = np.sqrt(dx * dx + dy * dy) / size
    elif shape == "square":
        t = np.maximum(np.abs(dx), np.abs(dy)) / size
    else:
        hw = (0.5 + 0.5 * (flip * dy + size) / (2 * size)) * size
        t = np.maximum(np.abs(dy) / size, np.abs(dx) / hw)
    delta = np.where(t <= 1.0, np.round(peak - (peak - 5) * t), 0).astype(np.int16) * sign
    cols = (cx + np.arange(-size, size + 1)) % w
    patch = img[y0:y1 + 1][:, cols].astype(np.int16) + delta[:, :, None]
    img[y0:y1 + 1, cols] = np.clip(patch, 0, 255).astype(np.uint8)
    return img


SHARPEN = np.array([[0, -1, 0], [-1, 5, -1], [0, -1, 0]], np.float32)


def apply(img, recipe, rng):
    img = img.copy()
    for op in recipe:
        name = op[0]
        if name == "brightness":
            d = rng.randint(op[1], op[2])
            img = cv2.add(img, (d,) * 3 + (0,)) if d > 0 else cv2.subtract(img, (-d,) * 3 + (0,))
        elif name == "light":
            img = light(img, op[1], op[2], rng)
        elif name == "sharpen":
            img = cv2.filter2D(img, -1, SHARPEN)
        elif name == "blur":
            img = cv2.blur(img, (5, 5))
        elif name == "contrast":
            c = rng.uniform(op[1], op[2])
            lut = np.clip(np.round(64 + c * (np.arange(256) - 64)), 0, 255).astype(np.uint8)
            img = cv2.LUT(img, lut)
        elif name == "equalize":
            img = cv2.merge([cv2.equalizeHist(ch) for ch in cv2.split(img)])
        elif name == "saturation":
            s = rng.uniform(op[1], op[2])
            hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
            hsv[:, :, 1] = cv2.multiply(hsv[:, :, 1], s)
            img = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
        elif name == "rotate":
            deg = rng.uniform(10, 350)
            img = np.roll(img, int(round(deg / 360 * img.shape[1])), axis=1)
    return img


def member(name, data):
    info = tarfile.TarInfo(name)
    info.size = len(data)
    info.mtime = 0
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w", format=tarfile.USTAR_FORMAT) as t:
        t.addfile(info, io.BytesIO(data))
    # tarfile writes the two end blocks and pads to 10240 bytes; keep the member alone.
    blocks = 512 + (len(data) + 511) // 512 * 512
    return buf.getvalue()[:blocks]


STATE = {}


def init(pano_path, sources, quality, level, seed):
    cv2.setNumThreads(1)
    pano = cv2.cvtColor(cv2.imread(str(pano_path), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    w = pano.shape[1]
    STATE.update(
        sources=[np.roll(pano, k % w, axis=1) for k in range(sources)],
        recipes=paper_recipes(),
        params=[cv2.IMWRITE_JPEG_QUALITY, quality, cv2.IMWRITE_JPEG_SAMPLING_FACTOR,
                cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420],
        zstd=zstandard.ZstdCompressor(level=level),
        seed=seed,
    )


def write_shard(job):
    shard, positions, out = job
    s = STATE
    frames = []
    for i in positions:
        k, v = divmod(int(i), 352)
        rng = random.Random(f"{s['seed']}-{k}-{v}")
        img = apply(s["sources"][k], s["recipes"][v], rng)
        ok, jpg = cv2.imencode(".jpg", cv2.cvtColor(img, cv2.COLOR_RGB2BGR), s["params"])
        assert ok
        key = f"bench-{k:05d}-v{v:03d}"
        meta = json.dumps({"key": key, "source": f"bench-{k:05d}", "variant": v, "room": "bench"}).encode()
        frames.append(s["zstd"].compress(member(f"{key}.jpg", jpg.tobytes()) + member(f"{key}.json", meta)
                                         + member(f"{key}.cls", b"0")))
    frames.append(s["zstd"].compress(b"\0" * 1024))
    path = Path(out) / f"train-{shard:06d}.tar.zst"
    path.write_bytes(b"".join(frames))
    return path.stat().st_size


def encode_only(pano_path, quality, runs=200):
    cv2.setNumThreads(1)
    bgr = cv2.imread(str(pano_path), cv2.IMREAD_COLOR)
    params = [cv2.IMWRITE_JPEG_QUALITY, quality, cv2.IMWRITE_JPEG_SAMPLING_FACTOR,
              cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420]
    cv2.imencode(".jpg", bgr, params)
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        cv2.imencode(".jpg", bgr, params)
        times.append(time.perf_counter() - t)
    times.sort()
    return times[len(times) // 2]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("pano", type=Path)
    ap.add_argument("--sources", type=int, default=64)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--shard-size", type=int, default=4096)
    ap.add_argument("--quality", type=int, default=95)
    ap.add_argument("--zstd-level", type=int, default=3)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--encode-only", action="store_true")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    if not a.pano.is_file():
        sys.exit(f"{a.pano}: no such panorama (make one with `coldforge bench effects --export DIR`)")
    if a.encode_only:
        t = encode_only(a.pano, a.quality)
        report = {"bench": "encode-only", "opencv": cv2.__version__, "quality": a.quality,
                  "encode_ms": round(t * 1e3, 4), "processes": a.processes,
                  "bound_images_per_s": round(a.processes / t, 1)}
    else:
        if a.out is None:
            sys.exit("--out DIR is required (the shards are written there)")
        a.out.mkdir(parents=True, exist_ok=True)
        n = a.sources * 352
        order = np.random.default_rng(a.seed).permutation(n)
        jobs = [(s, order[s * a.shard_size:(s + 1) * a.shard_size], str(a.out))
                for s in range((n + a.shard_size - 1) // a.shard_size)]
        ctx = mp.get_context("fork")
        with ctx.Pool(a.processes, initializer=init,
                      initargs=(a.pano, a.sources, a.quality, a.zstd_level, a.seed)) as pool:
            pool.map(abs, [0] * a.processes)  # the pool is up (sources decoded) before the clock starts
            t = time.perf_counter()
            sizes = pool.map(write_shard, jobs, chunksize=1)
            seconds = time.perf_counter() - t
        report = {"bench": "materialize-python", "opencv": cv2.__version__, "sources": a.sources,
                  "images": n, "processes": a.processes, "quality": a.quality, "seconds": round(seconds, 2),
                  "images_per_s": round(n / seconds, 1), "bytes_per_image": round(sum(sizes) / n, 1)}
    if a.json:
        print(json.dumps(report))
    else:
        for k, v in report.items():
            print(f"{k}: {v}")


if __name__ == "__main__":
    main()
