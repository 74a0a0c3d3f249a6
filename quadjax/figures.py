"""PNG figures written as 256-colour palette images: a matplotlib line plot has a few dozen
colours plus their anti-aliasing, so the palette keeps it to the eye at about 40 % of the bytes
of matplotlib's RGBA PNG (docs/results/ holds over a hundred of them, and travels with the tree).
Every plot quadjax writes goes through ``save_png`` or, where the caller writes the file itself
(the sweep report's atomic write), ``png_bytes``.

    python -m quadjax.figures PNG ...      rewrites existing PNGs the same way, in place
"""

import argparse
import io
from pathlib import Path

from PIL import Image


def _palette(image: Image.Image) -> Image.Image:
    return image.convert("RGB").quantize(
        colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE
    )


def png_bytes(fig, dpi: int = 100) -> bytes:
    """``fig`` rendered at ``dpi`` as the bytes of an optimized palette PNG."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    buf.seek(0)
    out = io.BytesIO()
    _palette(Image.open(buf)).save(out, "PNG", optimize=True)
    return out.getvalue()


def save_png(fig, path, dpi: int = 100) -> Path:
    """``fig.savefig(path, dpi=dpi)``, written as an optimized palette PNG."""
    path = Path(path)
    path.write_bytes(png_bytes(fig, dpi))
    return path


def shrink(path) -> tuple[int, int]:
    """Rewrites the PNG at ``path`` as a palette PNG unless that is not smaller; (before, after)
    bytes."""
    path = Path(path)
    before = path.stat().st_size
    with Image.open(path) as image:
        if image.mode == "P":
            return before, before
        buf = io.BytesIO()
        _palette(image).save(buf, "PNG", optimize=True)
    if buf.tell() < before:
        path.write_bytes(buf.getvalue())
    return before, path.stat().st_size


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m quadjax.figures", description=__doc__)
    parser.add_argument("png", nargs="+", type=Path)
    args = parser.parse_args(argv)
    total = [0, 0]
    for png in args.png:
        before, after = shrink(png)
        total[0] += before
        total[1] += after
    print(f"{len(args.png)} PNGs: {total[0]:,} -> {total[1]:,} bytes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
