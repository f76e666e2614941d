"""PairDataset: the trainer's inputs, the sampler's pairs, and the same pairs through DataLoader workers
and DistributedSampler ranks."""

import numpy as np
import pytest

import coldforge
from conftest import damaged_copy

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


def test_batches_are_the_items_and_uint8_is_the_pixels(building):
    ds = coldforge.PairDataset(building / "z", task="pose", seed=3, count=20, size=(16, 64))
    order = [3, 0, 3, 19, 7]
    for got, want in zip(ds.__getitems__(order), [ds[i] for i in order]):
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])
        assert got[2] == want[2]
    images = coldforge.Images(building / "z")
    shards = coldforge.Shards(building / "z")
    keys = shards.keys()[:3]
    keys = keys + [keys[0]]  # a repeated key is decoded once and written twice
    batch = images.inputs(keys, (16, 64))
    assert batch.shape == (4, 3, 16, 64) and batch.dtype == np.float32
    np.testing.assert_array_equal(batch, np.stack([images.input(k, (16, 64)) for k in keys]))
    # uint8 at the shards' own size (32 x 128): the pixels themselves, as planes.
    raw = images.inputs(keys, (32, 128), uint8=True)
    assert raw.dtype == np.uint8
    for k, got in zip(keys, raw):
        np.testing.assert_array_equal(got, shards[k][0].transpose(2, 0, 1))
    # Resized: the float average rounded, within half a level.
    small = images.inputs(keys, (16, 64), uint8=True).astype(np.float32)
    assert np.abs(small - batch * 255.0).max() <= 0.5 + 1e-3
    u8 = coldforge.PairDataset(building / "z", task="pose", seed=3, count=20, size=(32, 128), dtype="uint8")
    a, b, label = u8[3]
    assert a.dtype == np.uint8 and a.shape == (3, 32, 128)
    np.testing.assert_array_equal(a, shards[u8.pair(3)[0]][0].transpose(2, 0, 1))
    with pytest.raises(ValueError, match="dtype 'float16'"):
        coldforge.PairDataset(building / "z", dtype="float16")
    with pytest.raises(ValueError, match="imagenet"):
        coldforge.PairDataset(building / "z", dtype="uint8", imagenet=True)
    with pytest.raises(ValueError, match="imagenet"):
        images.inputs(keys, (16, 64), imagenet=True, uint8=True)
    with pytest.raises(KeyError, match="nope"):  # docs/python.md: an unknown key is a KeyError
        images.inputs([keys[0], "nope"], (16, 64))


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


@pytest.mark.parametrize("context", ["fork", "spawn"])
def test_set_epoch_reaches_persistent_workers(building, context):
    """With persistent_workers=True the workers keep the dataset they were given; set_epoch still reaches
    them (the epoch is in shared memory), so each epoch serves its own pairs."""
    kw = dict(task="room", seed=5, count=24, size=(16, 64), as_tensor=True)
    ds = coldforge.PairDataset(building / "z", **kw)
    loader = torch.utils.data.DataLoader(ds, batch_size=8, num_workers=2, persistent_workers=True,
                                         multiprocessing_context=context)
    expected = []
    for epoch in range(3):
        alone = coldforge.PairDataset(building / "z", epoch=epoch, **kw)
        expected.append(multiset(torch.utils.data.DataLoader(alone, batch_size=8)))
    assert expected[0] != expected[1] != expected[2]
    for epoch in range(3):
        ds.set_epoch(epoch)
        assert multiset(loader) == expected[epoch], f"epoch {epoch}"
    # Pickled outside a process start (to a file, say), it carries the epoch's number.
    import pickle
    again = pickle.loads(pickle.dumps(ds))
    assert again.epoch == 2 and again.pair(0) == ds.pair(0)
    again.set_epoch(0)
    assert ds.epoch == 2


def test_skip_bad_samples_leaves_damaged_pairs_out_as_the_cli_does(building, tmp_path):
    import warnings

    bad = damaged_copy(building / "z", tmp_path / "bad")
    kw = dict(task="room", seed=5, count=48, size=(16, 64))
    strict = coldforge.PairDataset(bad, **kw)
    with pytest.raises(ValueError):
        for start in range(0, 48, 8):
            strict.__getitems__(list(range(start, start + 8)))
    lenient = coldforge.PairDataset(bad, skip_bad_samples=True, **kw)
    whole = coldforge.PairDataset(building / "z", **kw)
    got = 0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for start in range(0, 48, 8):
            try:
                items = lenient.__getitems__(list(range(start, start + 8)))
            except ValueError as e:
                assert "every pair of the batch" in str(e)
                continue
            got += len(items)
    assert lenient.skipped and got < 48
    assert any("skip_bad_samples" in str(w.message) for w in caught)
    skipped = {k for k, _ in lenient.skipped}
    # Every pair kept is one of the sound folder's, with the same pixels.
    for i in range(48):
        a_key, b_key, _ = whole.pair(i)
        if a_key not in skipped and b_key not in skipped:
            a, b, _ = lenient[i]
            np.testing.assert_array_equal(a, whole[i][0])


def interrupt(script, after=0.5):
    """Runs `script` in a Python of its own, sends it SIGINT `after` seconds past its "ready" line, and
    returns its next line and how long after the signal it came."""
    import signal
    import subprocess
    import sys
    import time

    p = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "ready"
    time.sleep(after)
    sent = time.monotonic()
    p.send_signal(signal.SIGINT)
    out = p.stdout.readline().strip()
    answered = time.monotonic() - sent
    p.wait(timeout=60)
    return out, answered


def test_long_calls_answer_ctrl_c_within_a_second(building):
    script = (
        "import coldforge, sys\n"
        f"s = coldforge.PairSampler({str(building / 'z')!r}, count=60_000_000)\n"
        "print('ready', flush=True)\n"
        "try:\n"
        "    s.epoch_arrays(0)\n"
        "    print('finished', flush=True)\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted', flush=True)\n"
    )
    out, answered = interrupt(script)
    assert out == "interrupted", out
    assert answered < 1.0, answered


def test_a_long_batch_of_inputs_answers_ctrl_c_within_a_second(building, tmp_path):
    plan = tmp_path / "many.json"
    plan.write_text('{"name": "many", "groups": [{"recipe": "brightness(-50..=50)", "count": 2000}]}')
    manifest = str(building / "p" / "panoramas.csv")
    script = (
        "import coldforge, time\n"
        f"im = coldforge.Images({manifest!r}, plan={str(plan)!r})\n"
        f"keys = coldforge.PairSampler({manifest!r}, plan={str(plan)!r}).keys()\n"
        "print('ready', flush=True)\n"
        "t = time.monotonic()\n"
        "try:\n"
        "    im.inputs(keys, (8, 32), uint8=True)\n"
        "    print('finished', time.monotonic() - t, flush=True)\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted', flush=True)\n"
    )
    out, answered = interrupt(script, after=0.3)
    assert out == "interrupted", f"{out} (the batch ended before the signal: make it longer)"
    assert answered < 1.0, answered
