"""Encodes raw RGB images with Pillow (libjpeg-turbo) as tests/jpeg_pillow.rs asks: for each
DIR/W_H_Q.rgb, DIR/W_H_Q.jpg at quality Q, 4:2:0, no optimized Huffman tables, no progressive, the
accurate integer DCT that libjpeg uses by default. The Rust test compares coldforge's bytes with these."""

import pathlib
import sys

from PIL import Image, features


def main() -> None:
    folder = pathlib.Path(sys.argv[1])
    for raw in sorted(folder.glob("*.rgb")):
        w, h, q = (int(v) for v in raw.stem.split("_"))
        img = Image.frombytes("RGB", (w, h), raw.read_bytes())
        img.save(raw.with_suffix(".jpg"), "JPEG", quality=q, subsampling="4:2:0", optimize=False, progressive=False)
    print("libjpeg_turbo", features.version("libjpeg_turbo"))


if __name__ == "__main__":
    main()
