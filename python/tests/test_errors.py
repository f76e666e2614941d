"""Python exceptions are the documented types and name the Python argument (case 14 of "Nothing silently
wrong"): KeyError for a key a source does not hold, TypeError / ValueError naming the argument for a bad
number, never a value quietly truncated or a CLI flag in a message."""

import numpy as np
import pytest

import coldforge


def test_an_unknown_key_is_a_keyerror_everywhere(building):
    for source in (building / "z", building / "p" / "panoramas.csv"):
        images = coldforge.Images(source)
        with pytest.raises(KeyError, match="nope"):
            images.load("nope")
        with pytest.raises(KeyError, match="nope"):
            images.input("nope", (16, 64))
        key = coldforge.PairSampler(source).keys()[0]
        with pytest.raises(KeyError, match="nope"):
            images.inputs([key, "nope"], (16, 64))
    planned = coldforge.Images(building / "p" / "panoramas.csv", plan=str(building / "plan.json"))
    with pytest.raises(KeyError):
        planned.load("nope-v000")


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda b: coldforge.PairSampler(b / "z", seed=-1), "seed"),
        (lambda b: coldforge.PairSampler(b / "z", count=-5), "count"),
        (lambda b: coldforge.PairSampler(b / "z", count=0), "count"),
        (lambda b: coldforge.PairSampler(b / "z").epoch(-1), "epoch"),
        (lambda b: coldforge.PairSampler(b / "z").epoch_arrays(-1), "epoch"),
        (lambda b: coldforge.PairDataset(b / "z", seed=-1), "seed"),
        (lambda b: coldforge.PairDataset(b / "z", epoch=-1), "epoch"),
        (lambda b: coldforge.PairDataset(b / "z").set_epoch(-1), "epoch"),
        (lambda b: coldforge.Plan("small").recipe("k", -1), "variant"),
        (lambda b: coldforge.Plan("small").recipe("k", 0, seed=-1), "seed"),
        (lambda b: coldforge.Images(b / "z", plan_seed=-1), "plan_seed"),
        (lambda b: coldforge.PairSampler(b / "z", same=1.5), "same"),
    ],
)
def test_a_bad_number_is_a_valueerror_naming_the_argument(building, call, name):
    with pytest.raises(ValueError, match=rf"^{name}="):
        call(building)


def test_a_fraction_where_a_whole_number_is_wanted_is_a_typeerror(building):
    with pytest.raises(TypeError, match=r"size\[0\]=32.7"):
        coldforge.PairDataset(building / "z", size=(32.7, 128))
    ds = coldforge.PairDataset(building / "z", count=8, size=(16, 64))
    with pytest.raises(TypeError, match="1.5"):
        ds[1.5]
    with pytest.raises(TypeError, match="epoch"):
        ds.set_epoch(1.0)
    with pytest.raises(TypeError, match="variant"):
        coldforge.Plan("small").recipe("k", 1.0)
    assert ds[np.int64(3)][2] == ds[3][2]


def test_messages_name_the_python_argument_not_a_flag(building):
    with pytest.raises(ValueError) as e:
        coldforge.PairSampler(building / "z", same=2.0)
    assert "--" not in str(e.value)


def test_a_plan_over_a_shard_folder_says_what_plan_is_for(building):
    with pytest.raises(ValueError, match="shard folder.*drop the plan"):
        coldforge.PairSampler(building / "z", plan="small")
    with pytest.raises(ValueError, match="shard folder.*drop the plan"):
        coldforge.Images(building / "z", plan="small")


def copy_folder(building, name, tmp_path):
    import shutil

    shutil.copytree(building / name, tmp_path / name)
    return tmp_path / name


def test_each_error_kind_is_its_exception(building, tmp_path):
    """The library's error kinds (docs/python.md, "Exceptions"): the binding raises by kind and checks
    nothing itself."""
    with pytest.raises(FileNotFoundError, match="nowhere"):
        coldforge.Images(building / "nowhere")
    with pytest.raises(FileNotFoundError, match="nowhere"):
        coldforge.PairSampler(building / "nowhere.csv")
    # A shard whose bytes were damaged after it was written: DamagedDataError (a ValueError).
    damaged = copy_folder(building, "t", tmp_path)
    shards = coldforge.Shards(damaged)
    key = shards.keys()[0]
    for shard in damaged.glob("*.tar"):  # every sample's JPEG start marker and header overwritten
        data = bytearray(shard.read_bytes())
        start = data.find(b"\xff\xd8\xff")
        while start >= 0:
            data[start : start + 64] = b"\x00" * 64
            start = data.find(b"\xff\xd8\xff", start + 64)
        shard.write_bytes(bytes(data))
    with pytest.raises(coldforge.DamagedDataError):
        coldforge.Images(damaged).load(key)
    assert issubclass(coldforge.DamagedDataError, ValueError)
    # A folder whose index another format version wrote: UnsupportedError (a ValueError).
    other = copy_folder(building, "z", tmp_path)
    index = other / "index.json"
    index.write_text(index.read_text().replace("coldforge-shards/2", "coldforge-shards/0"))
    with pytest.raises(coldforge.UnsupportedError, match="coldforge-shards/0"):
        coldforge.Shards(other)
    assert issubclass(coldforge.UnsupportedError, ValueError)
    # A folder an older coldforge wrote (coldforge-shards/1: no unwrapping recorded) is still read, on
    # purpose (src/formats.rs, SHARDS_OLDER).
    older = copy_folder(building, "n", tmp_path)
    for name in ("index.json", "materialize.json", "index.keys"):
        f = older / name
        f.write_bytes(f.read_bytes().replace(b"coldforge-shards/2", b"coldforge-shards/1"))
    shards = coldforge.Shards(older)
    image, _ = shards[shards.keys()[0]]
    assert image.shape[2] == 3
