"""Contact sheet of the demo scene with 256 point lights through each rendering
path, labelled, three across: ``docs/paths_demo_256_lights.png`` in the README.

    python benchmarks/paths_contact_sheet.py [--out FILE] [--size WxH]
"""

from __future__ import annotations

import argparse

from PIL import Image, ImageDraw

import ember
from ember.io import check_writable
from ember.options import parse_size
from ember.view import PATHS


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/paths_demo_256_lights.png")
    ap.add_argument("--size", default="426x240", help="one tile, WIDTHxHEIGHT")
    args = ap.parse_args()
    w, h = parse_size(args.size)
    # The sheet is this script's own output: replaced each run.
    out = check_writable(args.out, overwrite=True, what="sheet", suffixes=(".png",))
    scene = ember.demo_scene(point_lights=256)
    sheet = Image.new("RGB", (w * 3, h * ((len(PATHS) + 2) // 3)))
    for i, path in enumerate(PATHS):
        frame = ember.Renderer(w, h, view=ember.View(path=path)).render(scene)
        tile = Image.fromarray(frame.image[..., :3])
        draw = ImageDraw.Draw(tile)
        draw.rectangle((0, 0, 150, 15), fill=(0, 0, 0))
        draw.text((4, 2), path, fill=(255, 255, 255))
        sheet.paste(tile, ((i % 3) * w, (i // 3) * h))
        print(f"{path}: done")
    sheet.save(out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
