"""Page layout of the protocol: blocks flowed onto pages in two passes.

Pass 1 measures every block (QTextDocument laid out against the target device, so the metrics are
the ones that will be painted) and distributes the blocks onto pages; pass 2 paints the pages, which
is when "Page X of Y" is known. One routine serves QPdfWriter and QPrinter: everything is in device
units derived from the device's own resolution.

Rules: a block that does not fit on the rest of a page moves to the next one; a heading (and an
introduction) keeps with the start of what follows; a table too long for the space left is split
between rows and its header row is repeated under "(continued)"; a long text (remarks, a list of
excluded intervals) flows on to the next page, cut between two lines into two documents of their own.
Nothing is ever drawn past the body's edges: the body is clipped, and a table wider than the page is
re-laid out with words allowed to break anywhere.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from PySide6.QtCore import QPointF, QRectF, Qt
from PySide6.QtGui import (
    QColor,
    QFont,
    QFontDatabase,
    QFontMetricsF,
    QPagedPaintDevice,
    QPainter,
    QPen,
    QTextCursor,
    QTextDocument,
    QTextOption,
)

#: Characters the protocol prints; a font family is chosen that has all of them.
REQUIRED_GLYPHS = "σφ≤≥°²√±−·×\u0302\u0303\u0304′″\u202f"  # U+202F: the thousands separator
SANS_CANDIDATES = ("DejaVu Sans", "Noto Sans", "Liberation Sans", "Segoe UI", "Arial", "Helvetica")
NARROW_CANDIDATES = ("DejaVu Sans Condensed", "Liberation Sans Narrow", "Arial Narrow", "Noto Sans Condensed")
SYMBOL_CANDIDATES = (
    "DejaVu Serif",
    "Cambria Math",
    "Cambria",
    "Noto Serif",
    "Liberation Serif",
    "Times New Roman",
)
MONO_CANDIDATES = ("DejaVu Sans Mono", "Noto Sans Mono", "Liberation Mono", "Consolas", "Courier New")


def no_ligatures(font: QFont) -> QFont:
    """Without "fi"/"ffi" ligatures, so that text copied or searched in the PDF reads "confidence".

    QTextDocument passes the default font's features on to every span and table cell.
    """
    for tag in ("liga", "clig", "dlig"):
        font.setFeature(QFont.Tag(tag), 0)
    return font


def _has_glyphs(family: str, chars: str) -> bool:
    font = QFont(family)
    fm = QFontMetricsF(font)
    return all(fm.inFontUcs4(ord(c)) for c in chars)


def pick_family(candidates: Sequence[str], chars: str, fallback: QFontDatabase.SystemFont) -> str:
    """The first installed family with every glyph, else the first installed one, else the system's."""
    installed = set(QFontDatabase.families())
    present = [f for f in candidates if f in installed]
    for fam in present:
        if _has_glyphs(fam, chars):
            return fam
    if present:
        return present[0]
    return QFontDatabase.systemFont(fallback).family()


@dataclass
class Fonts:
    sans: str
    mono: str
    narrow: str  # for dense tables: a condensed face when there is one, else the sans
    symbol: str  # for x̄, D̃x, σ̂: a face that places the combining accents (DejaVu Sans misplaces σ̂)

    @classmethod
    def choose(cls) -> Fonts:
        sans = pick_family(SANS_CANDIDATES, REQUIRED_GLYPHS, QFontDatabase.SystemFont.GeneralFont)
        mono = pick_family(MONO_CANDIDATES, "0123456789abcdef", QFontDatabase.SystemFont.FixedFont)
        narrow = pick_family(NARROW_CANDIDATES, REQUIRED_GLYPHS, QFontDatabase.SystemFont.GeneralFont)
        if narrow not in NARROW_CANDIDATES or not _has_glyphs(narrow, REQUIRED_GLYPHS):
            narrow = sans
        symbol = pick_family(SYMBOL_CANDIDATES, REQUIRED_GLYPHS, QFontDatabase.SystemFont.GeneralFont)
        return cls(sans, mono, narrow, symbol)


class Context:
    """The device, its resolution, the page's body area and the text styles."""

    def __init__(
        self, device: QPagedPaintDevice, painter: QPainter, fonts: Fonts, base_pt: float = 8.5
    ) -> None:
        self.device = device
        self.painter = painter
        self.fonts = fonts
        self.dpi = float(device.logicalDpiY())
        self.base_pt = base_pt
        self.page_w = float(device.width())
        self.page_h = float(device.height())
        self.header_h = self.mm(13.0)
        self.footer_h = self.mm(8.0)
        self.body_top = self.header_h
        self.body_h = self.page_h - self.header_h - self.footer_h
        self.body_w = self.page_w
        self.css = self._css()

    def mm(self, v: float) -> float:
        return v * self.dpi / 25.4

    def pt(self, v: float) -> float:
        return v * self.dpi / 72.0

    @staticmethod
    def px(v_mm: float) -> str:
        """A length for HTML/CSS: QTextDocument takes "px" as 1/96 inch and scales it to the device."""
        return f"{v_mm * 96.0 / 25.4:.2f}"

    def font(self, size_pt: float, bold: bool = False, mono: bool = False) -> QFont:
        f = no_ligatures(QFont(self.fonts.mono if mono else self.fonts.sans))
        f.setPointSizeF(size_pt)
        f.setBold(bold)
        return f

    def _css(self) -> str:
        b = self.base_pt
        return (
            f"body {{ font-family: '{self.fonts.sans}'; font-size: {b}pt; }}"
            f"h1 {{ font-size: {b + 7.5}pt; font-weight: bold; margin-top: 0; "
            f"margin-bottom: {self.px(1.5)}; }}"
            f"h2 {{ font-size: {b + 3.5}pt; font-weight: bold; margin-top: 0; margin-bottom: {self.px(1.0)}; "
            "color: #1f3864; }"
            f"h3 {{ font-size: {b + 1.5}pt; font-weight: bold; margin-top: 0; "
            f"margin-bottom: {self.px(0.8)}; }}"
            f"h4 {{ font-size: {b + 0.5}pt; font-weight: bold; margin-top: 0; "
            f"margin-bottom: {self.px(0.6)}; }}"
            f"p {{ margin-top: 0; margin-bottom: {self.px(1.2)}; }}"
            f"th {{ background-color: #e6ebf2; font-weight: bold; text-align: left; }}"
            f".mono {{ font-family: '{self.fonts.mono}'; font-size: {b - 1.0}pt; }}"
            f".grid {{ font-family: '{self.fonts.narrow}'; font-size: {b}pt; }}"
            f".small {{ font-size: {b - 1.0}pt; color: #333333; }}"
            f".caption {{ font-size: {b - 1.0}pt; color: #333333; }}"
            ".good { color: #116b2b; font-weight: bold; }"
            ".undecided { color: #8a5a00; font-weight: bold; }"
            ".bad { color: #b00020; font-weight: bold; }"
            ".label { color: #333333; }"
        )

    def empty_document(self) -> QTextDocument:
        doc = QTextDocument()
        # Lay out against the target device so measured heights are the painted heights.
        doc.documentLayout().setPaintDevice(self.device)
        doc.setDocumentMargin(0)
        doc.setDefaultFont(self.font(self.base_pt))
        doc.setDefaultStyleSheet(self.css)
        return doc

    def document(self, html: str, width: float | None = None) -> QTextDocument:
        doc = self.empty_document()
        width = self.body_w if width is None else width
        doc.setHtml(html)
        doc.setTextWidth(width)
        if doc.size().width() > width * 1.001:
            # A word wider than its cell (a long path) pushed the table past the page's edge: let words
            # break anywhere rather than run off the page. Numbers are never split otherwise.
            opt = QTextOption()
            opt.setWrapMode(QTextOption.WrapMode.WrapAtWordBoundaryOrAnywhere)
            doc.setDefaultTextOption(opt)
            doc.setHtml(html)
            doc.setTextWidth(width)
        return doc

    def sub_document(self, doc: QTextDocument, start: int, end: int) -> QTextDocument:
        """The characters [start, end) of a document, formats kept, as a document of their own."""
        cursor = QTextCursor(doc)
        cursor.setPosition(start)
        cursor.setPosition(end, QTextCursor.MoveMode.KeepAnchor)
        part = self.empty_document()
        part.setDefaultTextOption(doc.defaultTextOption())
        QTextCursor(part).insertFragment(cursor.selection())
        part.setTextWidth(doc.textWidth())
        return part


class Block:
    """Something placed on a page: measured, possibly split, then painted at a position."""

    keep_with_next: bool = False
    new_page: bool = False
    space_after_mm: float = 2.5

    def height(self, ctx: Context) -> float:
        raise NotImplementedError

    def min_height(self, ctx: Context) -> float:
        """The least of this block that must fit under a heading kept with it."""
        return self.height(ctx)

    def split(self, ctx: Context, avail: float) -> tuple[Block, Block] | None:
        """A first part no taller than avail and the rest, or None if it cannot be split there."""
        return None

    def paint(self, ctx: Context, top: float) -> None:
        raise NotImplementedError


def line_spans(doc: QTextDocument) -> list[tuple[float, float, int]]:
    """(top, bottom, first character) of every laid-out line of a document, table cells included."""
    layout = doc.documentLayout()
    spans = []
    block = doc.begin()
    while block.isValid():
        origin = layout.blockBoundingRect(block).topLeft()
        tl = block.layout()
        for i in range(tl.lineCount()):
            line = tl.lineAt(i)
            r = line.rect()
            spans.append((origin.y() + r.top(), origin.y() + r.bottom(), block.position() + line.textStart()))
        block = block.next()
    return spans


def safe_cut(
    spans: Sequence[tuple[float, float, int]], lo: float, hi: float, min_lines: int = 2
) -> tuple[float, int] | None:
    """Where to cut a document between lo and hi: (y, first character below the cut), at the lowest
    line boundary that crosses no line (of any table cell) and leaves min_lines lines on each side."""
    tops = sorted((t, pos) for t, b, pos in spans if t >= lo - 0.5)
    for k in range(len(tops) - min_lines, min_lines - 1, -1):
        y, pos = tops[k]
        if y > hi + 0.5:
            continue
        above = [b for t, b, _ in spans if t < y - 0.5]
        if any(b > y + 0.5 for b in above):
            continue  # a neighbouring cell's line straddles this boundary
        if above and max(above) <= hi + 0.5 and len([t for t, _ in tops if t < y - 0.5]) >= min_lines:
            return y, pos
    return None


class HtmlBlock(Block):
    """Rich text; a long one flows on over pages, cut between lines (never through one)."""

    def __init__(
        self,
        html: str,
        *,
        keep_with_next: bool = False,
        new_page: bool = False,
        space_after_mm: float = 2.5,
        splittable: bool = True,
    ) -> None:
        self.html = html
        self.keep_with_next = keep_with_next
        self.new_page = new_page
        self.space_after_mm = space_after_mm
        self.splittable = splittable
        self._doc: QTextDocument | None = None

    def doc(self, ctx: Context) -> QTextDocument:
        if self._doc is None:
            self._doc = ctx.document(self.html)
        return self._doc

    def height(self, ctx: Context) -> float:
        return float(self.doc(ctx).size().height())

    def min_height(self, ctx: Context) -> float:
        return min(self.height(ctx), ctx.pt(ctx.base_pt * 1.3 * 3))

    def split(self, ctx: Context, avail: float) -> tuple[Block, Block] | None:
        # (paginate never splits a block kept with the next one mid-page, only one taller than a page)
        if not self.splittable:
            return None
        doc = self.doc(ctx)
        cut = safe_cut(line_spans(doc), 0.0, avail)
        if cut is None:
            return None
        # Two documents of their own rather than one drawn twice through clip rectangles: QTextLayout
        # also paints the line just above a clip, which would leave hidden duplicate text in the PDF.
        end = doc.characterCount() - 1
        head = ctx.sub_document(doc, 0, cut[1])
        if head.size().height() > avail + 0.5:
            return None
        first = HtmlBlock("", space_after_mm=0.0)
        first._doc = head
        rest = HtmlBlock("", keep_with_next=False, space_after_mm=self.space_after_mm)
        rest._doc = ctx.sub_document(doc, cut[1], end)
        return first, rest

    def paint(self, ctx: Context, top: float) -> None:
        p = ctx.painter
        p.save()
        p.translate(0, top)
        self.doc(ctx).drawContents(p, QRectF(0, 0, ctx.body_w, self.height(ctx)))
        p.restore()


class _DocSlice(Block):
    """The part [y0, y1) of a laid-out table, for a table row taller than a page (last resort)."""

    def __init__(self, doc: QTextDocument, y0: float, y1: float, space_after_mm: float) -> None:
        self.doc, self.y0, self.y1 = doc, y0, y1
        self.space_after_mm = space_after_mm

    def height(self, ctx: Context) -> float:
        return self.y1 - self.y0

    def split(self, ctx: Context, avail: float) -> tuple[Block, Block] | None:
        cut = safe_cut(line_spans(self.doc), self.y0, self.y0 + avail)
        if cut is None or not self.y0 < cut[0] < self.y1:
            return None
        return _DocSlice(self.doc, self.y0, cut[0], 0.0), _DocSlice(
            self.doc, cut[0], self.y1, self.space_after_mm
        )

    def paint(self, ctx: Context, top: float) -> None:
        p = ctx.painter
        p.save()
        p.translate(0, top - self.y0)
        clip = QRectF(0, self.y0, ctx.body_w, self.y1 - self.y0)
        p.setClipRect(clip, Qt.ClipOperation.IntersectClip)
        self.doc.drawContents(p, clip)
        p.restore()


class TableBlock(Block):
    """An HTML table that splits between rows; the header rows are repeated on every part."""

    def __init__(
        self,
        head_rows: Sequence[str],
        rows: Sequence[str],
        *,
        table_attrs: str,
        colgroup: str = "",
        caption: str = "",
        continued: bool = False,
        keep_with_next: bool = False,
        space_after_mm: float = 2.5,
        min_rows: int = 2,
    ) -> None:
        self.head_rows = list(head_rows)
        self.rows = list(rows)
        self.table_attrs = table_attrs
        self.colgroup = colgroup
        self.caption = caption
        self.continued = continued
        self.keep_with_next = keep_with_next
        self.space_after_mm = space_after_mm
        self.min_rows = min_rows
        self._heights: dict[int, float] = {}
        self._docs: dict[int, QTextDocument] = {}

    def html(self, k: int | None = None) -> str:
        rows = self.rows if k is None else self.rows[:k]
        cap = self.caption
        if cap and self.continued:
            cap = cap.replace("</p>", " <i>(continued)</i></p>", 1)
        return (
            f"{cap}<table {self.table_attrs}>{self.colgroup}"
            + "".join(self.head_rows)
            + "".join(rows)
            + "</table>"
        )

    def _doc(self, ctx: Context, k: int) -> QTextDocument:
        if k not in self._docs:
            self._docs[k] = ctx.document(self.html(k))
            self._heights[k] = float(self._docs[k].size().height())
        return self._docs[k]

    def _height_k(self, ctx: Context, k: int) -> float:
        self._doc(ctx, k)
        return self._heights[k]

    def height(self, ctx: Context) -> float:
        return self._height_k(ctx, len(self.rows))

    def min_height(self, ctx: Context) -> float:
        return self._height_k(ctx, min(len(self.rows), self.min_rows))

    def split(self, ctx: Context, avail: float) -> tuple[Block, Block] | None:
        n = len(self.rows)
        k_idx = -1
        ks = range(self.min_rows, n - self.min_rows + 1)
        if n >= 2 * self.min_rows:
            # Largest k with height(k) <= avail; heights grow with k, so bisect over k.
            k_idx = bisect.bisect_right(ks, avail, key=lambda k: self._height_k(ctx, k)) - 1
        if k_idx < 0:
            if avail < ctx.body_h * 0.999:
                return None  # try again at the top of the next page
            # Not even one row fits on a whole page (a cell with pages of text): cut between lines.
            whole = _DocSlice(self._doc(ctx, n), 0.0, self.height(ctx), self.space_after_mm)
            return whole.split(ctx, avail)
        k = ks[k_idx]
        first = TableBlock(
            self.head_rows,
            self.rows[:k],
            table_attrs=self.table_attrs,
            colgroup=self.colgroup,
            caption=self.caption,
            continued=self.continued,
            space_after_mm=0.0,
            min_rows=self.min_rows,
        )
        first._docs[k] = self._docs[k]
        first._heights[k] = self._heights[k]
        rest = TableBlock(
            self.head_rows,
            self.rows[k:],
            table_attrs=self.table_attrs,
            colgroup=self.colgroup,
            caption=self.caption,
            continued=True,
            keep_with_next=self.keep_with_next,
            space_after_mm=self.space_after_mm,
            min_rows=self.min_rows,
        )
        return first, rest

    def paint(self, ctx: Context, top: float) -> None:
        n = len(self.rows)
        doc = self._doc(ctx, n)
        p = ctx.painter
        p.save()
        p.translate(0, top)
        doc.drawContents(p, QRectF(0, 0, ctx.body_w, self._heights[n]))
        p.restore()


class DrawBlock(Block):
    """A fixed-height block painted by a function (plots, signature lines)."""

    def __init__(
        self,
        height_mm: float,
        draw: Callable[[Context, QRectF], None],
        *,
        keep_with_next: bool = False,
        new_page: bool = False,
        space_after_mm: float = 2.0,
    ) -> None:
        self.height_mm = height_mm
        self.draw = draw
        self.keep_with_next = keep_with_next
        self.new_page = new_page
        self.space_after_mm = space_after_mm

    def height(self, ctx: Context) -> float:
        return ctx.mm(self.height_mm)

    def paint(self, ctx: Context, top: float) -> None:
        self.draw(ctx, QRectF(0, top, ctx.body_w, self.height(ctx)))


@dataclass
class Page:
    items: list[tuple[Block, float]] = field(default_factory=list)


def paginate(ctx: Context, blocks: Sequence[Block]) -> list[Page]:
    pages = [Page()]
    y = 0.0
    queue = list(blocks)
    i = 0

    def new_page() -> None:
        nonlocal y
        if pages[-1].items:
            pages.append(Page())
        y = 0.0

    while i < len(queue):
        b = queue[i]
        if b.new_page:
            new_page()
        h = b.height(ctx)
        avail = ctx.body_h - y
        need = h
        if b.keep_with_next:
            # A heading (or a chain of blocks kept together) goes with the start of what follows.
            j = i
            while j + 1 < len(queue) and queue[j].keep_with_next:
                need += ctx.mm(queue[j].space_after_mm)
                j += 1
                need += queue[j].height(ctx) if queue[j].keep_with_next else queue[j].min_height(ctx)
        if need <= avail or (y == 0 and h <= ctx.body_h):
            pages[-1].items.append((b, y))
            y += h + ctx.mm(b.space_after_mm)
            i += 1
            continue
        if not b.keep_with_next:
            parts = b.split(ctx, avail) if y > 0 else None
            if parts is not None:
                first, rest = parts
                pages[-1].items.append((first, y))
                queue[i : i + 1] = [rest]
                new_page()
                continue
        if y > 0:
            new_page()
            continue
        # Taller than a whole page on its own: cut it page by page.
        parts = b.split(ctx, ctx.body_h)
        if parts is not None:
            first, rest = parts
            pages[-1].items.append((first, 0.0))
            queue[i : i + 1] = [rest]
            new_page()
            continue
        # A drawn block taller than a page: paint it anyway (clipped by the page) rather than loop.
        pages[-1].items.append((b, 0.0))
        new_page()
        i += 1
    if not pages[-1].items and len(pages) > 1:
        pages.pop()
    return pages


@dataclass
class Frame:
    """What the header and the footer of every page say."""

    header_left: str
    header_sub: str
    header_right_sub: str
    footer_left: str
    footer_right: str


def page_label(number: int, total: int) -> str:
    return f"Page {number} of {total}"


def paint_frame(ctx: Context, frame: Frame, number: int, total: int) -> None:
    p = ctx.painter
    p.save()
    w = ctx.page_w
    gap = ctx.mm(3)
    f1 = ctx.font(9.0, bold=True)
    f2 = ctx.font(7.5)
    fm1, fm2 = QFontMetricsF(f1, ctx.device), QFontMetricsF(f2, ctx.device)
    right1 = page_label(number, total)
    r1w = fm1.horizontalAdvance(right1)
    r2w = fm2.horizontalAdvance(frame.header_right_sub)
    p.setPen(QColor("#000000"))
    p.setFont(f1)
    y1 = fm1.ascent()
    # Long titles are elided rather than run into the page number.
    p.drawText(QPointF(0, y1), fm1.elidedText(frame.header_left, Qt.TextElideMode.ElideRight, w - r1w - gap))
    p.drawText(QPointF(w - r1w, y1), right1)
    p.setFont(f2)
    y2 = y1 + fm1.descent() + ctx.mm(0.8) + fm2.ascent()
    p.drawText(QPointF(0, y2), fm2.elidedText(frame.header_sub, Qt.TextElideMode.ElideRight, w - r2w - gap))
    p.drawText(QPointF(w - r2w, y2), frame.header_right_sub)
    rule = QPen(QColor("#1f3864"))
    rule.setWidthF(ctx.mm(0.3))
    p.setPen(rule)
    y_rule = y2 + fm2.descent() + ctx.mm(1.2)
    p.drawLine(QPointF(0, y_rule), QPointF(w, y_rule))
    # Footer: a thin rule and the traceability line.
    thin = QPen(QColor("#808080"))
    thin.setWidthF(ctx.mm(0.15))
    p.setPen(thin)
    yf = ctx.page_h - ctx.footer_h + ctx.mm(2.5)
    p.drawLine(QPointF(0, yf), QPointF(w, yf))
    f3 = ctx.font(6.5)
    fm3 = QFontMetricsF(f3, ctx.device)
    p.setFont(f3)
    p.setPen(QColor("#404040"))
    yt = yf + ctx.mm(1.0) + fm3.ascent()
    fr_w = fm3.horizontalAdvance(frame.footer_right)
    p.drawText(QPointF(0, yt), fm3.elidedText(frame.footer_left, Qt.TextElideMode.ElideRight, w - fr_w - gap))
    p.drawText(QPointF(w - fr_w, yt), frame.footer_right)
    p.restore()


def paint_pages(ctx: Context, pages: Sequence[Page], frame: Frame) -> None:
    total = len(pages)
    p = ctx.painter
    for number, page in enumerate(pages, start=1):
        if number > 1 and not ctx.device.newPage():
            raise OSError("the output device refused a new page")
        paint_frame(ctx, frame, number, total)
        p.save()
        p.translate(0, ctx.body_top)
        # Nothing in the body may draw over the header or the footer.
        p.setClipRect(QRectF(0, 0, ctx.body_w, ctx.body_h))
        for block, top in page.items:
            block.paint(ctx, top)
        p.restore()
