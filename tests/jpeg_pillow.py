"""Pillow (libjpeg-turbo) beside coldforge's JPEG codec, as tests/jpeg_pillow.rs asks.

`jpeg_pillow.py DIR`: for each DIR/W_H_Q.rgb, DIR/W_H_Q.jpg at quality Q, 4:2:0, no optimized Huffman
tables, no progressive, the accurate integer DCT that libjpeg uses by default. The Rust test compares
coldforge's bytes with these.

`jpeg_pillow.py decode DIR`: for each DIR/NAME.rgb (W_H_SEED), files of every kind Pillow writes
(NAME-KIND.jpg: 4:4:4, 4:2:2, 4:2:0 at three qualities, optimized Huffman tables, restart markers, grey,
progressive); then every DIR/*.jpg (coldforge's own among them) decoded by Pillow to *.jpg.rgb. The Rust
test decodes the same files with coldforge's decoder and compares the pixels."""

import pathlib
import sys

from PIL import Image, features


def encode(folder: pathlib.Path) -> None:
    for raw in sorted(folder.glob("*.rgb")):
        w, h, q = (int(v) for v in raw.stem.split("_"))
        img = Image.frombytes("RGB", (w, h), raw.read_bytes())
        img.save(raw.with_suffix(".jpg"), "JPEG", quality=q, subsampling="4:2:0", optimize=False, progressive=False)


def decode(folder: pathlib.Path) -> None:
    for raw in sorted(folder.glob("*.rgb")):
        w, h, _ = (int(v) for v in raw.stem.split("_"))
        img = Image.frombytes("RGB", (w, h), raw.read_bytes())
        kinds = {
            f"s{sub}q{q}": dict(subsampling=sub, quality=q) for sub in (0, 1, 2) for q in (30, 75, 97)
        }
        kinds["optimized"] = dict(subsampling=2, quality=90, optimize=True)
        kinds["restart"] = dict(subsampling=2, quality=90, restart_marker_blocks=3)
        kinds["progressive"] = dict(subsampling=2, quality=90, progressive=True)
        for kind, options in kinds.items():
            img.save(folder / f"{raw.stem}-{kind}.jpg", "JPEG", **options)
        img.convert("L").save(folder / f"{raw.stem}-grey.jpg", "JPEG", quality=90)
    for jpeg in sorted(folder.glob("*.jpg")):
        decoded = Image.open(jpeg).convert("RGB")
        (folder / f"{jpeg.name}.rgb").write_bytes(decoded.tobytes())


def main() -> None:
    if sys.argv[1] == "decode":
        decode(pathlib.Path(sys.argv[2]))
    else:
        encode(pathlib.Path(sys.argv[1]))
    print("libjpeg_turbo", features.version("libjpeg_turbo"))


if __name__ == "__main__":
    main()
