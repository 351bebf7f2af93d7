"""Figures as files: :func:`save_figure` (PNG, PDF or SVG, never replacing a file without
``overwrite``, never through a symbolic link, atomically; :func:`write_figure` into an output
folder's file), the file names of figures and whether a file was
written by armtrack (its metadata).

The figures themselves are drawn by :mod:`armtrack.plotting` (which re-exports these names);
this module needs no matplotlib import of its own.
"""

from __future__ import annotations

from pathlib import Path
from typing import IO, Any

from armtrack.errors import ConfigError
from armtrack.io.outputs import atomic_file

#: resolution of saved raster figures (dots per inch)
DPI = 150
#: figure file formats :func:`save_figure` writes (``--format`` on the command line)
FORMATS = ("png", "pdf", "svg")
#: the name :func:`save_figure` writes into a figure's ``Software``/``Creator`` metadata
SOFTWARE = "armtrack"
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def save_figure(fig: Any, path: str | Path, *, overwrite: bool = False) -> Path:
    """Save ``fig`` at ``path`` as PNG (150 dpi, Agg renderer), PDF or SVG, chosen by its suffix,
    atomically (a temporary file renamed once whole, see :func:`armtrack.io.outputs.atomic_file`).

    Missing parent folders are created. The file's metadata name armtrack (a PNG's
    ``Software`` text chunk, a PDF's or SVG's ``Creator``), see :func:`saved_by_armtrack`.

    Raises:
        OverwriteError: ``path`` exists and ``overwrite`` is false, or is a symbolic link.
        ConfigError: ``path`` does not end in ``.png``, ``.pdf`` or ``.svg``.
    """
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise ConfigError(
            f"save_figure writes {', '.join(FORMATS)} files; give a path ending in "
            f"{', '.join('.' + f for f in FORMATS)}, got {str(path)!r}"
        )
    path.parent.mkdir(parents=True, exist_ok=True)  # e.g. armtrack-out/ on a fresh clone
    with atomic_file(path, overwrite=overwrite) as fh:
        write_figure(fig, fh, fmt)
    return path


def write_figure(fig: Any, fh: IO[bytes], fmt: str) -> None:
    """Render ``fig`` into the binary file object ``fh`` as :func:`save_figure` does (``fmt``
    one of :data:`FORMATS`): an output folder's ``folder.file(name)`` for instance."""
    from armtrack._version import __version__

    stamp = f"{SOFTWARE} {__version__}"
    metadata = {"Software": stamp} if fmt == "png" else {"Creator": stamp}
    backend = "agg" if fmt == "png" else None
    # a figure laid out by its own engine (constrained layout, or margins fixed in inches) already
    # fits its canvas; the tight bounding box would draw it once more only to find the same margins
    tight = None if fig.get_layout_engine() is not None else "tight"
    fig.savefig(fh, format=fmt, dpi=DPI, backend=backend, bbox_inches=tight, metadata=metadata)


def figure_name(stem: str, fmt: str = "png") -> str:
    """``stem.fmt`` after checking ``fmt`` is one of :data:`FORMATS`.

    Raises:
        ConfigError: an unknown format.
    """
    fmt = str(fmt).lower().lstrip(".")
    if fmt not in FORMATS:
        raise ConfigError(f"figure format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    return f"{stem}.{fmt}"


def saved_by_armtrack(path: str | Path) -> bool:
    """Whether ``path`` is a figure written by :func:`save_figure` (its metadata name armtrack).

    For a PNG only the chunks before the image data are read; a missing or unreadable file is
    ``False``.
    """
    path = Path(path)
    try:
        if path.suffix.lower() == ".pdf":
            return f"/Creator ({SOFTWARE} ".encode() in path.read_bytes()
        if path.suffix.lower() == ".svg":
            head = path.read_bytes()[:4096]
            return b"<svg" in head and f"<dc:title>{SOFTWARE} ".encode() in head
        with path.open("rb") as fh:
            if fh.read(8) != _PNG_SIGNATURE:
                return False
            while True:
                head = fh.read(8)
                if len(head) < 8:
                    return False
                length, kind = int.from_bytes(head[:4], "big"), head[4:]
                if kind in (b"IDAT", b"IEND"):
                    return False
                data = fh.read(length + 4)[:length]  # the chunk and its CRC
                if kind == b"tEXt" and data.startswith(b"Software\x00" + SOFTWARE.encode()):
                    return True
    except OSError:
        return False


__all__ = ["DPI", "FORMATS", "SOFTWARE", "figure_name", "save_figure", "saved_by_armtrack", "write_figure"]
