"""Figures small enough to commit: a PNG as a 256-colour palette image.

Matplotlib writes full-colour RGBA PNGs; a line plot or heatmap holds few colours (a colormap has 256
entries), so its palette copy looks the same at a third to a quarter of the bytes (the revision-1
campaign's curves: 118 kB -> 37 kB; episode strips: 130 kB -> 34 kB). Used by exports
(eama/studies/export.py), by the report and cross-play as they save (save_figure), and for figures
committed by hand.
"""
from __future__ import annotations

import io
import shutil
from pathlib import Path


def palette_png_bytes(src: str | Path) -> bytes:
    """The PNG at `src` as a 256-colour palette PNG (smallest zlib settings); its own bytes when that is
    not smaller (an image already of few colours)."""
    return _palette(Path(src).read_bytes())


def _palette(raw: bytes) -> bytes:
    from PIL import Image

    with Image.open(io.BytesIO(raw)) as im:
        im.load()
        rgba = im.convert("RGBA")
    opaque = rgba.getchannel("A").getextrema() == (255, 255)  # matplotlib's figures: no transparency to keep
    buf = io.BytesIO()
    (rgba.convert("RGB") if opaque else rgba).quantize(256, method=Image.Quantize.FASTOCTREE).save(buf, "PNG", optimize=True)
    small = buf.getvalue()
    return small if len(small) < len(raw) else raw


def small_png(src: str | Path, dest: str | Path) -> Path:
    """Copy the PNG `src` to `dest` as palette_png_bytes gives it (deterministic: the same source, the same
    bytes); a file that is not a PNG is copied as it is (left as it is when `dest` is `src`)."""
    src, dest = Path(src), Path(dest)
    if src.suffix.lower() != ".png":
        if src.resolve() != dest.resolve():  # in place (a figure saved as .pdf or .svg): nothing to do
            shutil.copy2(src, dest)
        return dest
    data = palette_png_bytes(src)
    if src.resolve() == dest.resolve() and data == src.read_bytes():
        return dest
    return _write(data, dest)


def save_figure(fig, path: str | Path, **savefig_kwargs) -> Path:
    """`fig.savefig(path, ...)`, a PNG written as its palette copy (the bytes small_png would give, from
    memory: one write); any other format as matplotlib writes it."""
    path = Path(path)
    if path.suffix.lower() != ".png":
        fig.savefig(path, **savefig_kwargs)
        return path
    buf = io.BytesIO()
    fig.savefig(buf, format="png", **savefig_kwargs)
    return _write(_palette(buf.getvalue()), path)


def _write(data: bytes, dest: Path) -> Path:
    tmp = dest.with_name(f".{dest.name}.tmp")
    tmp.write_bytes(data)
    tmp.replace(dest)
    return dest


__all__ = ["palette_png_bytes", "save_figure", "small_png"]
