"""The whole report as one PDF: the document's blocks laid out on A4 pages (``plot`` extra)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

from .._extras import require
from .report_document import _Document

_PAGE: Final = (8.27, 11.69)  # A4, inches
_MARGIN: Final = 0.7
_LINE: Final = 0.165  # inches per line of 8.5 pt text


class _PdfWriter:
    """Lays the report's blocks out on A4 pages of a matplotlib PdfPages file."""

    def __init__(self, pages: Any, figure_module: Any) -> None:
        self.pages = pages
        self.figure_module = figure_module
        self.figure: Any = None
        self.y = 0.0

    def _new_page(self) -> None:
        self.finish()
        self.figure = self.figure_module.Figure(figsize=_PAGE)
        self.y = _PAGE[1] - _MARGIN

    def finish(self) -> None:
        if self.figure is not None:
            self.pages.savefig(self.figure)
            self.figure = None

    def _room(self, height: float) -> None:
        if self.figure is None or self.y - height < _MARGIN:
            self._new_page()

    def text(self, line: str, *, size: float = 8.5, weight: str = "normal", mono: bool = False,
             indent: float = 0.0) -> None:  # fmt: skip
        height = _LINE * size / 8.5
        self._room(height)
        self.figure.text(
            (_MARGIN + indent) / _PAGE[0],
            self.y / _PAGE[1],
            line,
            fontsize=size,
            weight=weight,
            family="monospace" if mono else "sans-serif",
            va="top",
        )
        self.y -= height

    def gap(self, lines: float = 0.5) -> None:
        self.y -= lines * _LINE

    def image(self, path: Path) -> None:
        matplotlib_image = require("matplotlib.image", "plot")
        pixels = matplotlib_image.imread(str(path))
        ratio = pixels.shape[0] / pixels.shape[1]
        width = _PAGE[0] - 2 * _MARGIN
        height = min(width * ratio, 0.42 * (_PAGE[1] - 2 * _MARGIN))  # a third of a page or so
        width = height / ratio
        self._room(height)
        axes = self.figure.add_axes(
            (
                _MARGIN / _PAGE[0],
                (self.y - height) / _PAGE[1],
                width / _PAGE[0],
                height / _PAGE[1],
            )
        )
        axes.imshow(pixels)
        axes.set_axis_off()
        self.y -= height + _LINE


def _table_lines(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    widths = [min(w, 40) for w in widths]

    def line(cells: Sequence[str]) -> str:
        parts = []
        for i, cell in enumerate(cells):
            text = str(cell)[: widths[i]]
            parts.append(text.ljust(widths[i]) if i == 0 else text.rjust(widths[i]))
        return "  ".join(parts)

    return [line(header), "-" * len(line(header)), *(line(r) for r in rows)]


def _write_pdf(doc: _Document, path: Path, images: dict[Path, Path]) -> Path:
    """The whole report (text, tables, figures) as one PDF: ``images`` maps a figure to its PNG."""
    import textwrap

    backend_pdf = require("matplotlib.backends.backend_pdf", "plot")
    figure_module = require("matplotlib.figure", "plot")
    matplotlib = require("matplotlib", "plot")
    with (
        matplotlib.rc_context({"pdf.fonttype": 42}),
        backend_pdf.PdfPages(path, metadata={"CreationDate": None}) as pages,
    ):
        writer = _PdfWriter(pages, figure_module)
        for kind, value in doc.blocks:
            if kind == "h":
                level, title = value
                writer.gap(1.0 if level < 3 else 0.5)
                writer.text(title, size={1: 15.0, 2: 12.0}.get(level, 10.0), weight="bold")
                writer.gap(0.3)
            elif kind == "p":
                for line in textwrap.wrap(value, 110):
                    writer.text(line)
                writer.gap()
            elif kind == "ul":
                for item in value:
                    for i, line in enumerate(textwrap.wrap(item, 104)):
                        writer.text(("- " if i == 0 else "  ") + line, indent=0.1)
                writer.gap()
            elif kind == "table":
                header, rows = value
                lines = _table_lines(header, rows)
                small = max(len(line) for line in lines) > 105
                for line in lines:
                    writer.text(line, size=6.5 if small else 7.5, mono=True)
                writer.gap()
            elif kind in ("img", "pdfimg"):
                shown = images.get(value[0], value[0])
                if shown.suffix == ".png":
                    writer.image(shown)
                    for line in textwrap.wrap(value[1], 120):
                        writer.text(line, size=7.5, weight="bold")
                    writer.gap()
        writer.finish()
    return path
