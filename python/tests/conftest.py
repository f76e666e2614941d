"""Fixtures of the package's tests: a small synthetic building made at test time by the coldforge
binary (COLDFORGE_BIN, default target/release/coldforge of this checkout), its paper sets, panoramas at
32 x 128 and shard folders of a 5-variant plan in both containers and two codecs."""

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("COLDFORGE_BIN", ROOT / "target" / "release" / "coldforge"))

PLAN = """{"name": "mini", "groups": [
    {"recipe": "brightness(35..=75); rotate(10..350)", "count": 2},
    {"recipe": "light(shape=circle|square|trapezoid, cx=any, cy=any, size=15..=40, peak=100|160, sign=+1|-1)", "count": 2},
    {"recipe": "contrast(1.2..1.5); blur", "count": 1}
]}"""


def damaged_copy(shards, to):
    """A copy of the shard folder `shards` at `to` with bytes of its second shard flipped throughout."""
    import shutil

    shutil.copytree(shards, to)
    shard = to / "train-000001.tar.zst"
    raw = bytearray(shard.read_bytes())
    for i in range(700, len(raw) - 700, 997):
        raw[i] ^= 0x5A
    shard.write_bytes(bytes(raw))
    return to


def cf(*args, cwd):
    """Runs the coldforge binary in `cwd`; returns its stdout, failing the test with its stderr."""
    if not BIN.is_file():
        pytest.fail(f"{BIN} is missing: build it first (cargo build --release) or set COLDFORGE_BIN")
    r = subprocess.run([str(BIN), *map(str, args)], cwd=cwd, capture_output=True, text=True)
    assert r.returncode == 0, f"coldforge {' '.join(map(str, args))} failed:\n{r.stdout}{r.stderr}"
    return r.stdout


@pytest.fixture(scope="session")
def building(tmp_path_factory):
    """A folder with b/ (building), m/ (manifests), s/ (sets), p/ (panoramas 32x128), plan.json and
    the shard folders z/ (jpg, tar.zst), t/ (jpg, plain tar) and n/ (npy, tar.zst)."""
    d = tmp_path_factory.mktemp("building")
    cf("synth", "--out", "b", "--frames", "6", cwd=d)
    cf("ingest", "b", "--out", "m", cwd=d)
    cf("sets", "--manifests", "m", "--preset", "paper", "--out", "s", cwd=d)
    cf("unwrap", "--manifest", "s/training1.csv", "--calib", "b/synth.json", "--out", "p",
       "--size", "32x128", cwd=d)
    (d / "plan.json").write_text(PLAN)
    base = ["materialize", "--plan", "plan.json", "--set", "p/panoramas.csv", "--shard-size", "16"]
    cf(*base, "--out", "z", cwd=d)
    cf(*base, "--out", "t", "--container", "tar", cwd=d)
    cf(*base, "--out", "n", "--codec", "npy", cwd=d)
    return d
