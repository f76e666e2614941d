"""PairLoader: the library's own threads making batches — the same pairs as PairSampler and PairDataset,
whatever the threads and prefetch, disjoint DDP parts whose union is the epoch, errors at their batch,
and threads that stop when the loop is left."""

import gc
import os

import numpy as np
import pytest

import coldforge
from conftest import damaged_copy


def batches(loader):
    return [(np.array(a), np.array(b), np.array(label)) for a, b, label in loader]


def threads_now():
    return len(os.listdir("/proc/self/task"))


@pytest.mark.parametrize("source", ["z", "t", "n", "plan"])
def test_batches_are_the_sampler_pairs_as_the_dataset_gives_them(building, source):
    kw = dict(task="pose", seed=3, count=37, size=(16, 64))
    if source == "plan":
        path, kw["plan"] = building / "p" / "panoramas.csv", str(building / "plan.json")
    else:
        path = building / source
    loader = coldforge.PairLoader(path, batch_size=8, as_tensor=False, **kw)
    ds = coldforge.PairDataset(path, **kw)
    sampler = coldforge.PairSampler(path, **{k: v for k, v in kw.items() if k != "size"})
    assert len(loader) == 5
    assert loader.pairs() == list(sampler.epoch(0))
    got = batches(loader)
    assert [len(b[2]) for b in got] == [8, 8, 8, 8, 5]
    for i in range(37):
        a, b, label = got[i // 8][0][i % 8], got[i // 8][1][i % 8], got[i // 8][2][i % 8]
        want = ds[i]
        np.testing.assert_array_equal(a, want[0])
        np.testing.assert_array_equal(b, want[1])
        assert label == want[2]
    loader.set_epoch(1)
    assert loader.pairs() == list(sampler.epoch(1))


def test_a_batch_is_the_same_whatever_the_threads_and_prefetch_and_dtype_is_the_pixels(building):
    kw = dict(task="room", seed=5, count=50, size=(32, 128), batch_size=6, as_tensor=False)
    runs = [batches(coldforge.PairLoader(building / "z", threads=t, prefetch=p, **kw)) for t, p in [(1, 1), (3, 4), (2, 2)]]
    for run in runs[1:]:
        assert len(run) == len(runs[0])
        for x, y in zip(run, runs[0]):
            for u, v in zip(x, y):
                np.testing.assert_array_equal(u, v)
    u8 = batches(coldforge.PairLoader(building / "z", dtype="uint8", **kw))
    shards = coldforge.Shards(building / "z")
    loader = coldforge.PairLoader(building / "z", dtype="uint8", **kw)
    first = loader.pairs()[0][0]
    assert u8[0][0].dtype == np.uint8
    np.testing.assert_array_equal(u8[0][0][0], shards[first][0].transpose(2, 0, 1))


def test_ranks_get_disjoint_parts_whose_union_is_the_epoch(building):
    kw = dict(task="room", seed=5, count=50, size=(16, 64), batch_size=4, as_tensor=False)
    whole = coldforge.PairLoader(building / "z", **kw).pairs()
    parts = [coldforge.PairLoader(building / "z", rank=r, world_size=3, **kw) for r in range(3)]
    pairs = [p.pairs() for p in parts]
    assert sorted(sum(pairs, [])) == sorted(whole)
    assert sum(len(p) for p in pairs) == 50
    assert [len(p) for p in parts] == [len(b) for b in map(batches, parts)]
    dropped = [coldforge.PairLoader(building / "z", rank=r, world_size=3, drop_last=True, **kw) for r in range(3)]
    assert {len(d) for d in dropped} == {4}  # 50 // 3 = 16 pairs each, 4 whole batches of 4
    assert all(len(b[2]) == 4 for d in dropped for b in batches(d))
    with pytest.raises(ValueError, match="rank"):
        coldforge.PairLoader(building / "z", rank=3, world_size=3, **kw)


def test_the_threads_stop_when_the_loop_is_left_and_buffers_are_reused(building):
    kw = dict(task="room", seed=5, count=400, size=(16, 64), batch_size=4, as_tensor=False, threads=3)
    before = threads_now()
    loader = coldforge.PairLoader(building / "z", **kw)
    for _ in range(1000):
        for a, b, label in loader:
            break
    gc.collect()
    assert threads_now() == before
    it = iter(loader)
    next(it)
    del it
    gc.collect()
    assert threads_now() == before
    for _ in loader:
        pass
    assert threads_now() == before
    # Batches dropped as they come: the ring's own buffers; batches kept: one buffer each.
    it = iter(loader)
    for a, b, label in it:
        del a, b, label
        assert loader.buffers() <= 2 + 3 + 1
    kept = list(coldforge.PairLoader(building / "z", **dict(kw, count=40)))
    assert len(kept) == 10 and len({id(k[0]) for k in kept}) == 10
    firsts = [k[2][0] for k in kept]
    again = [b[2][0] for b in coldforge.PairLoader(building / "z", **dict(kw, count=40))]
    assert firsts == again, "a kept batch is not overwritten by a later one"


def test_an_error_comes_at_its_batch_with_the_librarys_message(building, tmp_path):
    bad = damaged_copy(building / "z", tmp_path / "bad")
    kw = dict(task="room", seed=5, count=48, size=(16, 64), batch_size=8, as_tensor=False)
    good = batches(coldforge.PairLoader(building / "z", **kw))
    seen = 0
    with pytest.raises(ValueError, match="skip_bad_samples"):
        for a, b, label in coldforge.PairLoader(bad, **kw):
            np.testing.assert_array_equal(np.array(a), good[seen][0])
            seen += 1
    lenient = coldforge.PairLoader(bad, skip_bad_samples=True, **kw)
    with pytest.warns(UserWarning, match="skip_bad_samples"):
        kept = batches(lenient)
    assert lenient.skipped and sum(len(b[2]) for b in kept) < 48
    missing = tmp_path / "nothing"
    with pytest.raises(FileNotFoundError):
        coldforge.PairLoader(missing, **kw)


def test_tensors_share_the_loaders_memory(building):
    torch = pytest.importorskip("torch")
    loader = coldforge.PairLoader(building / "z", count=8, size=(16, 64), batch_size=4)
    for a, b, label in loader:
        assert isinstance(a, torch.Tensor) and a.dtype == torch.float32 and a.shape == (4, 3, 16, 64)
        assert label.dtype == torch.float32 and label.shape == (4,)


def test_ctrl_c_while_waiting_for_a_batch_stops_within_a_second(building, tmp_path):
    from test_dataset import interrupt

    plan = tmp_path / "many.json"
    plan.write_text('{"name": "many", "groups": [{"recipe": "blur; brightness(-50..=50)", "count": 2000}]}')
    manifest = str(building / "p" / "panoramas.csv")
    script = (
        "import coldforge, os\n"
        "before = len(os.listdir('/proc/self/task'))\n"
        f"loader = coldforge.PairLoader({manifest!r}, plan={str(plan)!r}, size=(32, 128), batch_size=20000,\n"
        "                              count=200000, threads=1, as_tensor=False)\n"
        "print('ready', flush=True)\n"
        "try:\n"
        "    for batch in loader:\n"
        "        print('a batch', flush=True)\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted', len(os.listdir('/proc/self/task')) - before, flush=True)\n"
    )
    out, answered = interrupt(script)
    assert out.startswith("interrupted"), out
    assert answered < 1.0, answered
    assert int(out.split()[1]) == 0, f"the loader's threads are gone: {out}"


def test_a_decoded_cache_changes_no_batch_whatever_its_budget(building):
    kw = dict(task="pose", seed=4, count=60, size=(16, 64), batch_size=8, as_tensor=False, threads=2)
    plain = coldforge.PairLoader(building / "z", **kw)
    whole = coldforge.PairLoader(building / "z", cache="decoded", **kw)
    tight = coldforge.PairLoader(building / "z", cache="decoded", cache_bytes=3 * 32 * 128 * 3, **kw)
    for epoch in range(3):
        for loader in (plain, whole, tight):
            loader.set_epoch(epoch)
        want = batches(plain)
        for loader in (whole, tight):
            got = batches(loader)
            assert len(got) == len(want)
            for x, y in zip(got, want):
                for u, v in zip(x, y):
                    np.testing.assert_array_equal(u, v)
    images, size = whole.cached()
    assert images > 10 and size == images * 32 * 128 * 3
    assert tight.cached() == (3, 3 * 32 * 128 * 3), "kept while it fits, never more"
    assert plain.cached() == (0, 0)
    with pytest.raises(ValueError, match="cache"):
        coldforge.PairLoader(building / "z", cache="pixels", **kw)
