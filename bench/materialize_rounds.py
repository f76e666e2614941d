#!/usr/bin/env python3
"""Adjacent rounds of `coldforge bench materialize` and the encode-only bound, for ratios that a noisy
machine does not decide (docs/performance.md, "materialize"): each round runs every given coldforge
binary once, one after the other, then `bench/materialize_opencv.py --encode-only`, so the figures of a
round share the machine's state; the summary gives each binary's images/s, the bound over it and its
ratio to the first binary, as medians and ranges over the rounds.

Usage:
    coldforge bench effects --export bench-fx                 # writes bench-fx/pano.png
    python3 bench/materialize_rounds.py bench-fx/pano.png target/release/coldforge [OTHER-BINARY ...]
        [--rounds 12] [--sources 64] [--codec jpg] [--out /tmp/rounds]

The shards go to OUT/run (emptied before each run and removed at the end). Needs what
materialize_opencv.py needs (opencv-python-headless, numpy, zstandard) in this interpreter.
"""
import argparse
import json
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def materialize(binary, sources, codec, out):
    """One `bench materialize` run of `binary`: its images/s."""
    shutil.rmtree(out, ignore_errors=True)
    cmd = [str(binary), "--json", "bench", "materialize", "--sources", str(sources), "--codec", codec,
           "--out", str(out)]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed (exit {run.returncode}):\n{run.stderr.strip()}")
    return json.loads(run.stdout)["images_per_second"]


def bound(pano):
    """The encode-only bound of materialize_opencv.py: images/s."""
    cmd = [sys.executable, str(HERE / "materialize_opencv.py"), str(pano), "--encode-only", "--json"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed (exit {run.returncode}):\n{run.stderr.strip()}")
    return json.loads(run.stdout)["bound_images_per_s"]


def spread(values):
    """'median (min–max)' of `values`."""
    return f"{statistics.median(values):.3f} ({min(values):.3f}–{max(values):.3f})"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("pano", type=Path, help="the panorama (coldforge bench effects --export DIR)")
    ap.add_argument("binaries", type=Path, nargs="+", help="coldforge binaries to compare")
    ap.add_argument("--rounds", type=int, default=12)
    ap.add_argument("--sources", type=int, default=64)
    ap.add_argument("--codec", default="jpg", choices=["jpg", "png", "npy"])
    ap.add_argument("--out", type=Path, default=Path("/tmp/coldforge-rounds"))
    a = ap.parse_args()
    if not a.pano.is_file():
        sys.exit(f"{a.pano}: no such panorama (make one with `coldforge bench effects --export DIR`)")
    for b in a.binaries:
        if not b.is_file():
            sys.exit(f"{b}: no such binary (build one with `cargo build --release --locked`)")
    if a.rounds < 1:
        sys.exit("--rounds must be at least 1")
    out = a.out / "run"
    rows = []
    names = [f"#{i + 1}" for i in range(len(a.binaries))]
    print("round  " + "  ".join(f"{n:>8}" for n in names) + "     bound  " +
          "  ".join(f"bound/{n}" for n in names), flush=True)
    for r in range(a.rounds):
        ips = [materialize(b, a.sources, a.codec, out) for b in a.binaries]
        bd = bound(a.pano)
        rows.append((ips, bd))
        print(f"{r + 1:>5}  " + "  ".join(f"{v:>8.0f}" for v in ips) + f"  {bd:>8.0f}  " +
              "  ".join(f"{bd / v:>8.3f}" for v in ips), flush=True)
    shutil.rmtree(a.out, ignore_errors=True)
    print(f"\n{a.rounds} rounds, --sources {a.sources} --codec {a.codec}; median (range):")
    for i, (n, b) in enumerate(zip(names, a.binaries)):
        line = f"{n} {b}: {statistics.median([ips[i] for ips, _ in rows]):.0f} images/s, bound / it " + \
            spread([bd / ips[i] for ips, bd in rows])
        if i > 0:
            line += f", it / #1 {spread([ips[i] / ips[0] for ips, _ in rows])}"
        print(line)
    print(f"bound: {statistics.median([bd for _, bd in rows]):.0f} images/s")


if __name__ == "__main__":
    main()
