"""Shards: the stored bytes by key, decoded images and metadata, verify, pickling, both containers."""

import io
import json
import pickle
import subprocess

import numpy as np
import pytest
from PIL import Image

import coldforge
from conftest import BIN, cf


@pytest.mark.parametrize("folder", ["z", "t", "n"])
def test_bytes_and_metadata_equal_coldforge_get(building, folder):
    shards = coldforge.Shards(building / folder)
    keys = shards.keys()
    index = json.loads((building / folder / "index.json").read_text())
    # Every key the shards' sidecars list (NAME-XXXXXX.idx.json: [key, offset, length] per sample).
    listed = [
        row[0]
        for sidecar in sorted((building / folder).glob("*.idx.json"))
        for row in json.loads(sidecar.read_text())["samples"]
    ]
    assert keys == sorted(listed)
    assert len(shards) == index["total"] == len(index["config"]["sources"]) * 5
    ext = index["config"]["codec"]
    for key in keys[::7]:
        out = building / f"get-{folder}.{ext}"
        cf("get", folder, key, "--out", out.name, cwd=building)
        assert shards.raw(key) == out.read_bytes()
        image, meta = shards[key]
        assert meta == json.loads((building / f"get-{folder}.json").read_text())
        assert meta["key"] == key and key in shards
        want = np.load(out) if ext == "npy" else np.asarray(Image.open(out).convert("RGB"))
        assert image.dtype == np.uint8 and image.shape == (32, 128, 3)
        np.testing.assert_array_equal(image, want)


def test_jpeg_samples_decode_to_pil_s_pixels(building):
    # The library's decoder gives libjpeg-turbo's pixels (PIL's, OpenCV's, torchvision's), so a model
    # sees in training what it sees when used: every sample, bit for bit.
    shards = coldforge.Shards(building / "z")
    assert shards.config["codec"] == "jpg"
    for key in shards.keys():
        image, _ = shards[key]
        want = np.asarray(Image.open(io.BytesIO(shards.raw(key))).convert("RGB"))
        np.testing.assert_array_equal(image, want, err_msg=key)


def test_both_containers_hold_the_same_images(building):
    z, t = coldforge.Shards(building / "z"), coldforge.Shards(building / "t")
    assert z.keys() == t.keys()
    assert t.config["container"] == "tar" and "container" not in z.config
    for key in z.keys()[::5]:
        assert z.raw(key) == t.raw(key)


def test_verify_finds_nothing_in_a_sound_folder_and_the_damage_in_another(building, tmp_path):
    import shutil

    assert coldforge.Shards(building / "t").verify() == []
    bad = tmp_path / "bad"
    shutil.copytree(building / "t", bad)
    shard = bad / "train-000001.tar"
    raw = bytearray(shard.read_bytes())
    raw[600] ^= 0x20
    shard.write_bytes(bytes(raw))
    problems = coldforge.Shards(bad).verify()
    assert problems and all(p["shard"] == "train-000001.tar" for p in problems), problems
    assert any("SHA-256" in p["problem"] for p in problems)


def test_pickles_as_its_path_and_reopens(building):
    shards = coldforge.Shards(building / "z")
    key = shards.keys()[3]
    again = pickle.loads(pickle.dumps(shards))
    assert again.path == shards.path
    np.testing.assert_array_equal(again[key][0], shards[key][0])
    assert len(pickle.dumps(shards)) < 300, "the pickle is the path, not the index"


def test_bad_input_raises_with_the_library_message(building, tmp_path):
    with pytest.raises(FileNotFoundError, match="index.json"):
        coldforge.Shards(tmp_path / "nowhere")
    shards = coldforge.Shards(building / "z")
    with pytest.raises(KeyError, match="no sample with key `nope`"):
        shards["nope"]
    with pytest.raises(KeyError):
        shards.raw("nope")
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "index.json").write_text("{not json")
    with pytest.raises(ValueError, match="not a shard index"):
        coldforge.Shards(tmp_path / "broken")


def test_a_folder_without_its_key_table_says_how_to_write_it(building, tmp_path):
    import shutil

    old = tmp_path / "old"
    shutil.copytree(building / "t", old)
    (old / "index.keys").unlink()
    with pytest.raises(Exception, match=r"index\.keys is missing.*materialize --merge"):
        coldforge.Shards(old).keys()
    with pytest.raises(KeyError, match="no sample with key `nope`"):
        coldforge.Shards(building / "t")["nope"]


def test_a_folder_without_its_config_fails_verify_and_a_damaged_key_table_is_not_a_missing_key(
    building, tmp_path
):
    import shutil

    # Without materialize.json, keys() and PairDataset cannot open the folder: verify says so.
    bare = tmp_path / "bare"
    shutil.copytree(building / "z", bare)
    (bare / "materialize.json").unlink()
    problems = coldforge.Shards(bare).verify()
    assert [p["shard"] for p in problems] == ["materialize.json"], problems
    cli = subprocess.run([str(BIN), "verify", str(bare)], capture_output=True, text=True)
    assert cli.returncode == 3 and "materialize.json" in cli.stdout + cli.stderr

    # 16 bytes of the key table's records flipped: the keys whose records moved are damage, never
    # "not in the folder".
    flipped = tmp_path / "flipped"
    shutil.copytree(building / "z", flipped)
    table = flipped / "index.keys"
    raw = bytearray(table.read_bytes())
    middle = len(raw) // 2
    for i in range(middle, middle + 16):
        raw[i] ^= 0xFF
    table.write_bytes(bytes(raw))
    shards = coldforge.Shards(flipped)
    keys = shards.keys()
    damaged = 0
    for key in keys:
        try:
            present = key in shards
        except ValueError as e:
            assert "index.keys" in str(e) and "damaged" in str(e) or "verify" in str(e), e
            with pytest.raises(ValueError):
                shards[key]
            damaged += 1
            continue
        assert present, key
    assert damaged >= 1
    assert "nope" not in shards
    with pytest.raises(KeyError):
        shards["nope"]
