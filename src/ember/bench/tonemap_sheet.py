"""Contact sheet of every tone-mapping operator on the demo scene and on the
Venice sunset environment map (../shared/assets), written to
docs/tonemappers.png (or --out)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from ..imageio import read_hdr
from ..reference.tonemap import OPERATORS
from . import results_dir

ROOT = results_dir().parents[1]
ENVMAP = (
    ROOT
    / ".."
    / "shared"
    / "assets"
    / "envmap_venice_sunset_1k"
    / "venice_sunset_1k.hdr"
)


def _label(img: np.ndarray, text: str) -> Image.Image:
    im = Image.fromarray(np.clip(np.round(img * 255), 0, 255).astype(np.uint8))
    d = ImageDraw.Draw(im)
    d.rectangle((0, 0, 8 * len(text) + 8, 15), fill=(0, 0, 0))
    d.text((4, 2), text, fill=(255, 255, 255))
    return im


def main(argv: list[str] | None = None) -> None:
    """``ember bench tonemap-sheet`` (or the script
    ``benchmarks/tonemap_contact_sheet.py``)."""
    import ember

    from ..options import ArgumentParser

    ap = ArgumentParser(prog="tonemap_sheet", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "tonemappers.png"))
    args = ap.parse_args(argv)
    from ..io import atomic_path, check_writable

    out = Path(args.out)
    # The sheet is this script's own output: replaced each run.
    check_writable(out, overwrite=True, what="sheet", suffixes=(".png",), flag="--out")
    w, h = 384, 216
    demo = ember.Renderer(w, h, ember.View(aovs=("hdr",))).render(ember.demo_scene())
    sources = [("demo", demo.hdr[..., :3], 0.0)]
    if ENVMAP.is_file():
        env = read_hdr(ENVMAP)[::2, ::2][:h, :]  # 512x256 -> crop to the row height
        env = np.ascontiguousarray(env[:, (env.shape[1] - w) // 2 :][:, :w])
        sources.append(("venice sunset", env, 0.0))
    else:
        print(f"{ENVMAP} not found: only the demo scene")
    rows = []
    for name, hdr, ev in sources:
        tiles = [
            _label(ember.post(hdr, tonemap=op, exposure=ev, bits=16), f"{name}: {op}")
            for op in OPERATORS
        ]
        rows.append(tiles)
    cols = len(OPERATORS)
    sheet = Image.new("RGB", (w * 3, h * len(rows) * ((cols + 2) // 3)))
    y = 0
    for tiles in rows:
        for i, t in enumerate(tiles):
            sheet.paste(t, ((i % 3) * w, y + (i // 3) * h))
        y += h * ((cols + 2) // 3)
    with atomic_path(out) as tmp:
        sheet.save(tmp, format="PNG")
    print(f"wrote {out}")
