"""Plain-tar shard folders read by Hugging Face `datasets`' webdataset loader: every sample, with the
image, metadata and room class that coldforge itself reads. (webdataset and wids are tested by the Rust
suite, tests/interop_webdataset.py.)"""

import json
import os
import subprocess
import sys

import coldforge

# Run in a child interpreter so that the offline switch and the cache folders are set before `datasets`
# is imported, and nothing is written to the user's own Hugging Face cache.
READER = """
import json, sys, datasets
folder, cache = sys.argv[1], sys.argv[2]
index = json.load(open(folder + "/index.json"))
files = [folder + "/" + s["name"] for s in index["shards"]]
ds = datasets.load_dataset("webdataset", data_files={"train": files}, split="train", cache_dir=cache)
decoded = ds[0]["jpg"]
ds = ds.cast_column("jpg", datasets.Image(decode=False))  # the stored bytes, to compare exactly
out = []
for row in ds:
    out.append({"key": row["__key__"], "jpg": row["jpg"]["bytes"].hex(), "room": row["json"]["room"],
                "recipe": row["json"]["recipe_text"], "cls": row["cls"], "columns": sorted(row)})
out[0]["size"] = list(decoded.size)
json.dump(out, sys.stdout)
"""


def test_hugging_face_datasets_reads_plain_tar_shards(building, tmp_path):
    env = dict(os.environ, HF_DATASETS_OFFLINE="1", HF_HUB_OFFLINE="1", HF_HOME=str(tmp_path / "hf"))
    r = subprocess.run([sys.executable, "-c", READER, str(building / "t"), str(tmp_path / "cache")],
                       capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)
    shards = coldforge.Shards(building / "t")
    classes = shards.config["classes"]
    assert sorted(row["key"] for row in rows) == sorted(shards.keys())
    assert rows[0]["size"] == [128, 32]  # decoded by default: a PIL image, (W, H)
    recipes = set()
    for row in rows:
        _, meta = shards[row["key"]]
        assert bytes.fromhex(row["jpg"]) == shards.raw(row["key"])
        assert row["room"] == meta["room"] and row["recipe"] == meta["recipe_text"]
        assert classes[row["cls"]] == meta["room"]
        assert {"jpg", "json", "cls"} <= set(row["columns"])
        recipes.add(meta["recipe_text"].split("(")[0])
    # The plan mixes brightness (an integer c) with contrast (a float c) in one dataset: the case a
    # reader that types each JSON field once could not merge before brightness's c was written as a float.
    assert {"brightness", "contrast"} <= recipes
