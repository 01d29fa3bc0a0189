"""A figure's files: the PNG (a palette of :data:`PALETTE_COLOURS`, committed and shown by
the pages), the PDF (print) and the SVG (papers), written by :func:`save` in the report's
style (:mod:`~resnet_mc.pipeline.report.figures`), each the same bytes when made again.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

import matplotlib
from matplotlib.figure import Figure
from PIL import Image, PngImagePlugin

from resnet_mc.pipeline.report.figures import DPI, RC

#: A PNG has at most this many colours (an adaptive palette): the figures are lines and
#: text on white, so a palette keeps them sharp at about a third of the bytes of RGBA, and
#: a committed report's figures stay small (docs/report.md, Committed files).
PALETTE_COLOURS = 256


#: The files :func:`save` writes, in this order: the PNG (committed, shown by the pages), the
#: PDF (print) and the SVG (papers).
FORMATS = ("png", "pdf", "svg")

#: An SVG is uncompressed text, about 16 bytes a point of a line that matplotlib cannot
#: simplify (noise), so a long run's curves could make a file of megabytes (the PDF
#: compresses them and keeps them vectors): an SVG that would be larger than this is saved
#: again with the lines and collections of each axes of more than :data:`RASTER_POINTS`
#: points drawn as an image at :data:`DPI` (the text, ticks, key and axes stay vectors).
SVG_LIMIT = 1_000_000
RASTER_POINTS = 5_000


def save(fig: Figure, folder: Path, stem: str, *,
         formats: Sequence[str] = FORMATS) -> list[Path]:
    """Write ``fig`` as ``stem.png`` (palette, optimised: :func:`write_png`), ``stem.pdf``
    and ``stem.svg`` in ``folder`` (or only the ``formats`` asked for, in the order of
    :data:`FORMATS`); return the paths, the PNG first. The figure is laid out once, for the
    first file: the others keep its layout. Each file is the same bytes when the same figure
    is saved again (no dates; the SVG's ids salted by ``svg.hashsalt``)."""
    unknown = sorted(set(formats) - set(FORMATS))
    if unknown:
        raise ValueError(f"save: unknown formats {unknown}; use some of {FORMATS}")
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    with matplotlib.rc_context(RC), _laid_out_once(fig):
        for suffix in (f for f in FORMATS if f in formats):
            path = folder / f"{stem}.{suffix}"
            if suffix == "png":
                write_png(fig, DPI, path)
            elif suffix == "svg":
                buffer = io.BytesIO()
                fig.savefig(buffer, format="svg", dpi=DPI, metadata=_metadata(".svg"))
                if buffer.tell() > SVG_LIMIT:  # the dense curves as an image
                    buffer = io.BytesIO()
                    with _rasterized(fig):
                        fig.savefig(buffer, format="svg", dpi=DPI, metadata=_metadata(".svg"))
                path.write_bytes(buffer.getvalue())
            else:
                fig.savefig(path, dpi=DPI, metadata=_metadata(f".{suffix}"))
            paths.append(path)
            fig.set_layout_engine("none")  # the next formats keep this one's layout
    return paths


@contextmanager
def _laid_out_once(fig: Figure):
    """While saved, ``fig`` may drop its layout engine after the first file (the constrained
    layout is the costliest part of drawing a figure again); it has it back afterwards."""
    engine = fig.get_layout_engine()
    try:
        yield
    finally:
        fig.set_layout_engine(engine)


@contextmanager
def _rasterized(fig: Figure):
    """While saved, the lines and collections of every axes holding more than
    :data:`RASTER_POINTS` points are drawn as an image at :data:`DPI`."""
    dense = []
    for ax in fig.axes:
        artists = [a for a in (*ax.get_lines(), *ax.collections) if not a.get_rasterized()]
        if sum(map(_points, artists)) > RASTER_POINTS:
            dense += artists
    for artist in dense:
        artist.set_rasterized(True)
    try:
        yield
    finally:
        for artist in dense:
            artist.set_rasterized(False)


def _points(artist) -> int:
    if hasattr(artist, "get_xydata"):
        return len(artist.get_xydata())
    paths = artist.get_paths() if hasattr(artist, "get_paths") else []
    return sum(len(p.vertices) for p in paths)


def write_png(fig: Figure, dpi: float, target: Path | BinaryIO) -> None:
    """Draw ``fig`` at ``dpi`` and write it to ``target`` as a palette PNG of
    :data:`PALETTE_COLOURS` colours (median cut, no dithering: the lines stay solid),
    optimised, with no date in it. It is drawn to raw RGBA pixels: a PNG of matplotlib's
    would be encoded only to be decoded again (0.1 s of a figure's 0.7 s)."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="raw", dpi=dpi)
    size = (int(fig.get_figwidth() * dpi), int(fig.get_figheight() * dpi))  # as Agg sizes it
    if buffer.tell() != 4 * size[0] * size[1]:
        raise RuntimeError(f"write_png: {buffer.tell()} bytes of RGBA for {size} pixels")
    with Image.frombuffer("RGBA", size, buffer.getbuffer(), "raw", "RGBA", 0, 1) as image:
        rgb = image.convert("RGB")  # the figure's background is opaque white
    # 0, 0: Image.Quantize.MEDIANCUT, Image.Dither.NONE (the enums are Pillow >= 9.1's)
    palette = rgb.quantize(PALETTE_COLOURS, method=0, dither=0)
    info = PngImagePlugin.PngInfo()
    for key, value in _metadata(".png").items():
        info.add_text(key, value)
    palette.save(target, format="PNG", optimize=True, pnginfo=info)


def _metadata(suffix: str) -> dict[str, str | None]:
    # No creation dates: the same report gives the same files.
    if suffix == ".pdf":
        return {"Creator": "resnet-mc", "Producer": None, "CreationDate": None}
    if suffix == ".svg":
        return {"Creator": "resnet-mc", "Date": None}
    return {"Software": "resnet-mc"}
