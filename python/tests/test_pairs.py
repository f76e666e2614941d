"""PairSampler: exactly the pairs and labels `coldforge pairs` writes, for both tasks and sources."""

import csv

import pytest

import coldforge
from conftest import cf


def cli_pairs(building, source, task, seed, epochs, extra=()):
    out = building / f"pairs-{task}-{seed}.csv"
    cf("pairs", "--from", source, "--task", task, "--seed", seed, "--epochs", epochs,
       "--count", 120, *extra, "--out", out.name, cwd=building)
    with open(out) as f:
        rows = list(csv.DictReader(f))
    return {e: [(r["a_key"], r["b_key"], float(r["label"])) for r in rows if int(r["epoch"]) == e]
            for e in range(epochs)}


@pytest.mark.parametrize("source", ["s/training1.csv", "z", "t"])
@pytest.mark.parametrize("task", ["room", "pose"])
def test_sampler_equals_coldforge_pairs(building, source, task):
    want = cli_pairs(building, source, task, 7, 2, ["--same", "0.4"])
    sampler = coldforge.PairSampler(building / source, task=task, same=0.4, seed=7, count=120)
    assert len(sampler) == 120
    for epoch, pairs in want.items():
        assert list(sampler.epoch(epoch)) == pairs
    if task == "pose":
        assert sampler.k_b > 0 and "sets.json" in sampler.k_b_from or "materialize.json" in sampler.k_b_from


def test_kb_override_and_arrays(building):
    sampler = coldforge.PairSampler(building / "z", task="pose", seed=2, kb=40.0, count=50)
    assert sampler.k_b == 40.0 and sampler.k_b_from
    a, b, labels = sampler.epoch_arrays(0)
    first, second = sampler.keys(0), sampler.keys(1)
    assert [(first[i], second[j], l) for i, j, l in zip(a, b, labels)] == list(sampler.epoch(0))
    assert all(0.0 <= l <= 1.0 for l in labels)


def test_bad_arguments_raise(building, tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere"):
        coldforge.PairSampler(tmp_path / "nowhere.csv")
    with pytest.raises(ValueError, match='use "room" or "pose"'):
        coldforge.PairSampler(building / "z", task="size")
    with pytest.raises(ValueError, match="same"):
        coldforge.PairSampler(building / "z", same=1.5)
    with pytest.raises(ValueError, match="smaller than a distance within room"):
        coldforge.PairSampler(building / "z", task="pose", kb=0.5)
    bad = tmp_path / "bad.csv"
    bad.write_text("key,room\nx,\n")
    with pytest.raises(ValueError, match="bad.csv"):
        coldforge.PairSampler(bad)
