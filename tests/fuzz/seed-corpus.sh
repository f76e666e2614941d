#!/usr/bin/env bash
# Writes a seed corpus for every fuzz target from a tiny synthetic building: real file names, places.lst,
# manifests, calibration, plan, set definition, index.json, shards and images, as the product writes them.
# Usage: tests/fuzz/seed-corpus.sh CORPUS_DIR   (needs `cargo build --release` first, and python3 + Pillow)
set -euo pipefail
out=$(realpath -m "$1")
root=$(cd "$(dirname "$0")/../.." && pwd)
cf="$root/target/release/coldforge"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"
"$cf" -q synth --out b --frames 6 --seed 3
"$cf" -q ingest b --out m
"$cf" -q sets --manifests m --preset paper --out s
"$cf" -q calibrate b/cold-freiburg/part_a/seq2_cloudy3 --out calib.json --frames 6
"$cf" -q unwrap --manifest s/map.csv --calib calib.json --out p --size 16x64
for codec in png jpg npy; do
  "$cf" -q materialize --plan small --set p/panoramas.csv --out "sh-$codec" --codec "$codec" --shard-size 8 --seed 1
done
mkdir -p "$out"/{cold_name,places_lst,recipe,plan,calibration,manifest,set_definition,index_json,key_table,shard,image}
n=0
for f in $(ls b/cold-freiburg/part_a/seq2_cloudy3/omni_cam | head -3); do
  n=$((n + 1)); printf '%s' "$f" > "$out/cold_name/seed-$n"
done
printf 'seq2_cloudy3' > "$out/cold_name/seed-seq"
printf 't1152904768_x-0.5_y2_a3.14159.jpeg' > "$out/cold_name/seed-short"
head -c 600 b/cold-freiburg/part_a/seq2_cloudy3/localization/places.lst > "$out/places_lst/seed-1"
printf 'a.jpeg CR-A\r\nb.jpeg KT-A\n\nc.jpeg 1PO-A extra\na.jpeg KT-A\nd.jpeg cr-a\n' > "$out/places_lst/seed-2"
printf 'x.jpeg LAB-O\n' > "$out/places_lst/seed-3"
printf 'brightness(-50); light(shape=circle, cx=100, cy=60, size=40, peak=160, sign=-1); rotate(115)' > "$out/recipe/seed-1"
printf 'contrast(20); equalize; sharpen; blur; saturation(-30)' > "$out/recipe/seed-2"
printf 'light(shape=trapezoid, cx=3, cy=2, size=5, peak=120, sign=+1, flipped=true)' > "$out/recipe/seed-3"
printf '[{"effect":"brightness","c":10},{"effect":"rotate","deg":90}]' > "$out/recipe/seed-json"
python3 - "$out" <<'PY'
import json, sys
out = sys.argv[1]
cfg = json.load(open("sh-png/materialize.json"))
json.dump(cfg["plan"], open(f"{out}/plan/seed-small", "w"))
small = dict(cfg["plan"]); small["groups"] = small["groups"][:2]
json.dump(small, open(f"{out}/plan/seed-two", "w"))
ranges = {"name": "r", "groups": [
    {"recipe": "rotate(0..360); saturation(-50..=50)", "count": 3},
    {"recipe": "light(shape=circle|square, cx=any, cy=any, size=10..=30, peak=100|160, sign=+1|-1); contrast(1.1..1.4)", "count": 0},
]}
json.dump(ranges, open(f"{out}/plan/seed-ranges", "w"))
PY
cp "$root/src/sets/paper.json" "$out/set_definition/seed-paper"
printf '{"name":"t","sets":[{"name":"a","sequences":["seq1_cloudy1"],"every":2,"rooms":["CR-A"]},{"name":"u","union":["a"]}]}' > "$out/set_definition/seed-2"
printf '{"name":"t","building":{"lab":"x"},"sets":[{"name":"b","sequences":["seq9_sunny1"]}]}' > "$out/set_definition/seed-3"
cp calib.json "$out/calibration/seed-calib"
cp b/synth.json "$out/calibration/seed-synth"
printf '{"cx":20,"cy":20,"r_inner":4,"r_outer":18,"height":4,"width":16,"theta0_deg":0,"masks":[{"x":1,"y":0,"w":3,"h":9}]}' > "$out/calibration/seed-small"
head -4 m/frames.csv > "$out/manifest/seed-frames"
head -3 s/map.csv > "$out/manifest/seed-set"
head -3 p/panoramas.csv > "$out/manifest/seed-panoramas"
for codec in png jpg npy; do
  cp "sh-$codec/index.json" "$out/index_json/seed-$codec"
  cp "sh-$codec/index.keys" "$out/key_table/seed-$codec"
  head -c 100 "sh-$codec/index.keys" > "$out/key_table/seed-$codec-cut"
  python3 - "sh-$codec" "$out/shard/seed-$codec" <<'PY'
import json, struct, sys
folder, target = sys.argv[1], sys.argv[2]
index = json.load(open(f"{folder}/index.json"))
# The first sample of shard 0, as its sidecar lists it: [key, offset, length].
name = index["shards"][0]["name"]
sidecar = json.load(open(f"{folder}/{name.split('.')[0]}.idx.json"))
key, offset, length = sidecar["samples"][0]
data = open(f"{folder}/{name}", "rb").read()
# The harness reads the span in the first 4 bytes (offset, length: u16 little-endian) from the rest.
head = struct.pack("<HH", min(offset, 65535), min(length, 65535))
open(target, "wb").write(head + data[: max(offset + length, 4096)])
PY
done
python3 - "$out" <<'PY'
import sys
from PIL import Image
out = sys.argv[1]
img = Image.open(sorted(__import__("glob").glob("b/cold-freiburg/part_a/seq2_cloudy3/omni_cam/*.jpeg"))[0])
small = img.resize((40, 30))
small.save(f"{out}/image/seed-jpg", "JPEG", quality=80)
small.save(f"{out}/image/seed-png", "PNG")
small.convert("L").save(f"{out}/image/seed-grey-png", "PNG")
small.save(f"{out}/image/seed-progressive-jpg", "JPEG", quality=60, progressive=True)
PY
echo "seed corpus written to $out"
