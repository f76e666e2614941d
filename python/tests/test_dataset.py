"""PairDataset: the trainer's inputs, the sampler's pairs, and the same pairs through DataLoader workers
and DistributedSampler ranks."""

import numpy as np
import pytest

import coldforge

torch = pytest.importorskip("torch")


def multiset(loader):
    seen = []
    for a, b, label in loader:
        for i in range(a.shape[0]):
            seen.append((a[i].numpy().tobytes(), b[i].numpy().tobytes(), float(label[i])))
    return sorted(seen)


def test_items_are_the_sampler_pairs_as_trainer_inputs(building):
    ds = coldforge.PairDataset(building / "z", task="pose", seed=3, count=40, size=(16, 64))
    sampler = coldforge.PairSampler(building / "z", task="pose", seed=3, count=40)
    images = coldforge.Images(building / "z")
    pairs = list(sampler.epoch(0))
    assert len(ds) == 40
    for i in (0, 17, 39):
        a, b, label = ds[i]
        assert a.shape == b.shape == (3, 16, 64) and a.dtype == np.float32
        assert ds.pair(i) == pairs[i] and label == np.float32(pairs[i][2])
        np.testing.assert_array_equal(a, images.input(pairs[i][0], (16, 64)))
        assert 0.0 <= a.min() and a.max() <= 1.0
    ds.set_epoch(1)
    assert ds.pair(0) == list(sampler.epoch(1))[0]
    with pytest.raises(IndexError):
        ds[40]


def test_the_same_pairs_for_any_number_of_workers_and_ranks(building):
    kw = dict(task="room", seed=5, count=48, size=(16, 64), as_tensor=True)
    ds = coldforge.PairDataset(building / "t", **kw)
    loader = lambda d, **k: torch.utils.data.DataLoader(d, batch_size=8, **k)
    single = multiset(loader(ds))
    assert len(single) == 48
    assert multiset(loader(ds, num_workers=2)) == single
    ranks = []
    for rank in range(2):
        part = torch.utils.data.distributed.DistributedSampler(ds, num_replicas=2, rank=rank, shuffle=True, seed=1)
        ranks.append(multiset(loader(ds, sampler=part, num_workers=2)))
    assert len(ranks[0]) == len(ranks[1]) == 24
    assert sorted(ranks[0] + ranks[1]) == single


def test_on_the_fly_plan_variants_are_the_stored_pixels(building):
    ds = coldforge.PairDataset(building / "p" / "panoramas.csv", plan=str(building / "plan.json"),
                               count=10, size=(32, 128), seed=2)
    stored = coldforge.Images(building / "n")
    for i in range(0, 10, 3):
        a_key, _, _ = ds.pair(i)
        a, _, _ = ds[i]
        np.testing.assert_array_equal(a, stored.input(a_key, (32, 128)))


def test_transform_and_bad_sizes(building):
    ds = coldforge.PairDataset(building / "z", count=4, size=(16, 64), transform=lambda x: x[:, :8])
    a, b, _ = ds[0]
    assert a.shape == (3, 8, 64)
    with pytest.raises(ValueError, match="size"):
        coldforge.PairDataset(building / "z", size=(0, 64))


def test_the_pytorch_example_trains_simple2_from_the_shards(building, tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    example = Path(__file__).resolve().parents[2] / "examples" / "train_torch.py"
    out = tmp_path / "simple2.pt"
    r = subprocess.run([sys.executable, str(example), str(building / "z"), "--size", "16x64", "--epochs", "2",
                        "--pairs", "64", "--workers", "2", "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    losses = [float(line.split("loss ")[1].split()[0]) for line in r.stdout.splitlines() if line.startswith("epoch")]
    assert len(losses) == 2 and all(l == l and l > 0 for l in losses), r.stdout
    state = torch.load(out)
    assert state["0.weight"].shape == (3, 3, 3, 3)
