"""Shared pieces of the plot widgets (see :mod:`heading_gui.ui.plots` for the public API).

Palette, the time axis (elapsed h:mm:ss or UTC time of day), number and time formatting, the
display-only helpers that prepare arrays for drawing (line breaks at gaps and heading wraps,
capped highlight subsets) and the atomic PNG writer. Nothing here evaluates the method: every
limit, center and verdict drawn comes from the analysis' result objects.
"""

from __future__ import annotations

import math
import os
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pyqtgraph as pg
from PySide6 import QtGui

from ..analysis import units
from ..analysis.results import Verdict
from ..analysis.units import SYMBOL, wrap_jumps

TimeMode = Literal["elapsed", "clock"]
TIME_MODES: tuple[str, ...] = ("elapsed", "clock")


def _configure_pyqtgraph() -> None:
    """White background, black foreground, no antialiasing (fast on multi-million-sample curves).

    Applied once at import, and only while pyqtgraph still has its own defaults (black background,
    grey foreground): an application that configured pyqtgraph itself before importing the plots
    keeps its choice.
    """
    if pg.getConfigOption("background") == "k" and pg.getConfigOption("foreground") == "d":
        pg.setConfigOptions(antialias=False, background="w", foreground="k")


_configure_pyqtgraph()

#: Okabe-Ito colour-blind-safe palette (Okabe & Ito 2008), as hex strings.
OKABE_ITO: dict[str, str] = {
    "black": "#000000",
    "orange": "#E69F00",
    "sky_blue": "#56B4E9",
    "bluish_green": "#009E73",
    "yellow": "#F0E442",
    "blue": "#0072B2",
    "vermillion": "#D55E00",
    "reddish_purple": "#CC79A7",
    "grey": "#7F7F7F",
}

#: Roles -> colours, so every widget uses the same colour for the same meaning.
COLORS: dict[str, str] = {
    "trace": OKABE_ITO["blue"],
    "trace2": OKABE_ITO["orange"],
    "center": OKABE_ITO["black"],
    "band_star": OKABE_ITO["vermillion"],
    "band_star_star": OKABE_ITO["reddish_purple"],
    # Okabe-Ito's reddish purple is too light for 9 pt text on white; labels use a darker shade.
    "band_star_star_text": "#9A4A7C",
    "beyond_star": OKABE_ITO["vermillion"],
    "beyond_star_star": OKABE_ITO["reddish_purple"],
    "model": OKABE_ITO["vermillion"],
    "normal": OKABE_ITO["black"],
    "hist": OKABE_ITO["sky_blue"],
    "norm_line": OKABE_ITO["black"],
    "crosshair": "#555555",
}

VERDICT_COLORS: dict[Verdict, str] = {
    Verdict.GOOD: OKABE_ITO["bluish_green"],
    Verdict.UNDECIDED: OKABE_ITO["orange"],
    Verdict.BAD: OKABE_ITO["vermillion"],
}
#: Marker shapes per verdict, so the overview also reads in black and white.
VERDICT_SYMBOLS: dict[Verdict, str] = {Verdict.GOOD: "o", Verdict.UNDECIDED: "s", Verdict.BAD: "t"}

#: Most highlighted (out-of-band) samples drawn as symbols: beyond it the scatter costs more
#: to paint than the whole decimated curve.
MAX_HIGHLIGHT_POINTS = 20_000


def qcolor(hex_color: str, alpha: int = 255) -> QtGui.QColor:
    c = QtGui.QColor(hex_color)
    c.setAlpha(alpha)
    return c


def pen(role_or_hex: str, width: float = 1.0, style: str = "solid", alpha: int = 255) -> QtGui.QPen:
    """A cosmetic pen (width in pixels whatever the zoom), the cheap kind for long curves."""
    hex_color = COLORS.get(role_or_hex, role_or_hex)
    p = pg.mkPen(qcolor(hex_color, alpha), width=width)
    p.setCosmetic(True)
    styles = {
        "solid": pg.QtCore.Qt.PenStyle.SolidLine,
        "dash": pg.QtCore.Qt.PenStyle.DashLine,
        "dot": pg.QtCore.Qt.PenStyle.DotLine,
        "dashdot": pg.QtCore.Qt.PenStyle.DashDotLine,
    }
    p.setStyle(styles[style])
    return p


def brush(role_or_hex: str, alpha: int = 255) -> QtGui.QBrush:
    return pg.mkBrush(qcolor(COLORS.get(role_or_hex, role_or_hex), alpha))


def add_legend(plot_item: pg.PlotItem, below: bool = False, **kwargs: Any) -> pg.LegendItem:
    """A legend for ``plot_item``: in the view's top left corner, or (``below``) in the PlotItem's
    own layout under the time axis, where a dense series that fills the whole view cannot run under
    it. Placed without pyqtgraph's anchor.

    PlotItem.addLegend(offset=...) anchors the legend with a geometryChanged slot that reads the
    ViewBox; when a plot widget is destroyed the ViewBox goes first and that slot raises
    "Internal C++ object (ViewBox) already deleted" (pyqtgraph/pyqtgraph#2770). A legend
    without offset has no such slot; at the top left it simply keeps a fixed position.
    """
    if below:
        legend = pg.LegendItem(offset=None, brush=pg.mkBrush(255, 255, 255, 0), pen=pg.mkPen(None), **kwargs)
        plot_item.layout.addItem(legend, 4, 1)
        plot_item.layout.setRowStretchFactor(4, 0)
    else:
        legend = pg.LegendItem(
            offset=None, brush=pg.mkBrush(255, 255, 255, 220), pen=pen("#999999"), **kwargs
        )
        legend.setParentItem(plot_item.vb)
        legend.setPos(8, 8)
    plot_item.legend = legend  # so items added with a name join it, as with addLegend
    return legend


def unit_symbol(unit: str) -> str:
    return SYMBOL.get(unit, unit)


def fmt_value(v: float, unit: str = "", digits: int = 4) -> str:
    """A value for labels: `digits` significant digits and the unit symbol (no space for °, ′, ″)."""
    if v is None or not math.isfinite(v):
        s = "—"
    elif v == 0:
        s = "0"
    else:
        s = f"{v:.{digits}g}"
    sym = unit_symbol(unit) if unit else ""
    if not sym:
        return s
    return f"{s}{sym}" if sym in ("°", "′", "″") else f"{s} {sym}"


def fmt_count(n: float) -> str:
    """Counts as everywhere else: the application's one thousands separator ("4 320 000")."""
    return units.fmt_count(n)


# --- time ---------------------------------------------------------------------------------------

#: Tick spacings a reader expects on a time axis (seconds): 1-2-5 below a second, then the clock's
#: own divisions (15 s, 30 s, 1 min, ... 6 h, 12 h, days).
_TIME_STEPS: tuple[float, ...] = (
    0.001,
    0.002,
    0.005,
    0.01,
    0.02,
    0.05,
    0.1,
    0.2,
    0.5,
    1,
    2,
    5,
    10,
    15,
    30,
    60,
    120,
    300,
    600,
    900,
    1800,
    3600,
    7200,
    10800,
    21600,
    43200,
    86400,
    2 * 86400,
    7 * 86400,
)


def _decimals_for(spacing: float) -> int:
    """Digits after the seconds' point so that neighbouring ticks never print alike."""
    if spacing >= 1 or spacing <= 0:
        return 0
    return min(6, math.ceil(-math.log10(spacing) - 1e-9))


def _split_seconds(total: float, decimals: int) -> tuple[int, int]:
    """(whole seconds, fraction in units of 10**-decimals), rounded once so 59.96 s never shows 60.0."""
    scale = 10**decimals
    q = round(total * scale)
    return q // scale, q % scale


def format_elapsed(seconds: float, decimals: int = 0) -> str:
    """Elapsed seconds as hh:mm:ss[.f] ("01:00:00" for 3600; hours are not wrapped at 24)."""
    if not math.isfinite(seconds):
        return "—"
    sign = "\u2212" if seconds < 0 else ""  # the minus sign, as every negative number for people
    whole, frac = _split_seconds(abs(seconds), decimals)
    h, rem = divmod(whole, 3600)
    m, s = divmod(rem, 60)
    out = f"{sign}{h:02d}:{m:02d}:{s:02d}"
    return f"{out}.{frac:0{decimals}d}" if decimals else out


def format_clock(seconds: float, epoch0: float, decimals: int = 0, with_date: bool = False) -> str:
    """UTC time of day of elapsed `seconds` after the POSIX time `epoch0` (hh:mm:ss[.f])."""
    if not math.isfinite(seconds):
        return "—"
    whole, frac = _split_seconds(epoch0 + seconds, decimals)
    dt = datetime.fromtimestamp(whole, tz=UTC)
    out = dt.strftime("%Y-%m-%d %H:%M:%S" if with_date else "%H:%M:%S")
    return f"{out}.{frac:0{decimals}d}" if decimals else out


class TimeAxisItem(pg.AxisItem):
    """Bottom axis for elapsed seconds, labelled as elapsed hh:mm:ss or as UTC time of day.

    Ticks fall on the clock's own divisions (1, 2, 5, 10, 15, 30 s, 1, 2, 5, 10, 15, 30 min,
    1, 2, 3, 6, 12 h, ...); in clock mode they are aligned to round UTC times, not to round
    elapsed times, so a run starting at 08:00:07 still shows 08:10:00, 08:20:00, ...
    """

    def __init__(
        self, orientation: str = "bottom", origin: str = "the run's first sample", **kwargs: object
    ) -> None:
        super().__init__(orientation, **kwargs)
        self.origin = origin  # what elapsed time 0 is, for the label
        self._mode: TimeMode = "elapsed"
        self._epoch0: float | None = None
        self.enableAutoSIPrefix(False)

    @property
    def mode(self) -> TimeMode:
        """The mode in effect: "clock" only when an epoch is known."""
        return "clock" if (self._mode == "clock" and self._epoch0 is not None) else "elapsed"

    def set_time_mode(self, mode: TimeMode, epoch0: float | None) -> None:
        if mode not in TIME_MODES:
            raise ValueError(f"time mode must be 'elapsed' or 'clock', got {mode!r}")
        self._mode = mode
        self._epoch0 = epoch0
        self.picture = None  # drop pyqtgraph's cached tick picture
        self.update()

    def label_text(self) -> str:
        if self.mode == "clock":
            assert self._epoch0 is not None
            day = datetime.fromtimestamp(self._epoch0, tz=UTC).strftime("%Y-%m-%d")
            return f"time of day, UTC, from {day} [hh:mm:ss]"
        return f"time, elapsed from {self.origin} [h:mm:ss]"

    def format_time(self, seconds: float, decimals: int = 1, with_date: bool = False) -> str:
        if self.mode == "clock":
            assert self._epoch0 is not None
            return format_clock(seconds, self._epoch0, decimals, with_date)
        return format_elapsed(seconds, decimals)

    def tickSpacing(self, minVal: float, maxVal: float, size: float) -> list[tuple[float, float]]:
        span = abs(maxVal - minVal)
        if span == 0 or not math.isfinite(span):
            return []
        if span < 4 * _TIME_STEPS[0]:
            return super().tickSpacing(minVal, maxVal, size)
        # An "hh:mm:ss.ff" label is about 80 px wide at the default font; keep a gap between labels.
        max_major = max(2, int(size / 110))
        major = next((s for s in _TIME_STEPS if span / s <= max_major), None)
        if major is None:
            major = math.ceil(span / max_major / 86400) * 86400.0
        minor = next(
            (s for s in reversed(_TIME_STEPS) if s < major and _divides(s, major) and major / s >= 3),
            major / 2,
        )
        off_major = off_minor = 0.0
        if self.mode == "clock":
            assert self._epoch0 is not None
            off_major = (-self._epoch0) % major
            off_minor = (-self._epoch0) % minor
        return [(major, off_major), (minor, off_minor)]

    def tickStrings(self, values: list[float], scale: float, spacing: float) -> list[str]:
        d = _decimals_for(spacing)
        return [self.format_time(v, d) for v in values]


def _divides(small: float, big: float) -> bool:
    r = big / small
    return abs(r - round(r)) < 1e-9


# --- display-only array helpers ---------------------------------------------------------------


def gap_connect(t: np.ndarray, gaps: tuple[tuple[float, float], ...]) -> np.ndarray | str:
    """A pyqtgraph `connect` array that breaks the line across the excluded intervals.

    False at index i means "do not join sample i to i+1". An array keeps the y data finite, so
    the curve can still skip pyqtgraph's finite check; with no gaps the cheap "all" is returned.
    """
    if not gaps or t.size < 2:
        return "all"
    connect = np.ones(t.size, dtype=bool)
    hit = False
    for a, b in gaps:
        i = int(np.searchsorted(t, a, side="left")) - 1  # last sample before the interval
        j = int(np.searchsorted(t, b, side="right"))  # first sample after it
        if i >= 0 and j < t.size:
            # Neither the last sample before nor any (unexpected) sample inside is joined onwards.
            connect[i : max(j, i + 1)] = False
            hit = True
    return connect if hit else "all"


def break_wraps(
    t: np.ndarray, heading: np.ndarray, gaps: tuple[tuple[float, float], ...] = ()
) -> tuple[np.ndarray, np.ndarray]:
    """Insert NaN where a 0-360° heading wraps (a jump > 180°) and across excluded intervals.

    NaN, not a connect array: pyqtgraph's peak decimation takes the min and max of each chunk,
    and a chunk holding a wrap would otherwise draw a 0-360° vertical stroke; NaN propagates
    through min/max, so the whole chunk is left out of the line instead.
    """
    if heading.size < 2:
        return t, heading
    idx = wrap_jumps(heading) + 1  # |step| > 180°, by blocks: no full-size diff
    if gaps:
        extra = []
        for a, b in gaps:
            i = int(np.searchsorted(t, a, side="left"))  # first sample at or after the start
            j = int(np.searchsorted(t, b, side="right"))  # first sample after the end
            if 0 < i and j < t.size:
                extra.append(j)
        if extra:
            idx = np.union1d(idx, np.asarray(extra, dtype=np.intp))
    if idx.size == 0:
        return t, heading
    # The NaN sits at the time of the sample after the break, so t stays non-decreasing (clipToView
    # bisects it).
    return np.insert(t, idx, t[idx]), np.insert(heading, idx, np.nan)


def even_subset(idx: np.ndarray, cap: int) -> np.ndarray:
    """At most `cap` of the indices, evenly spread over the run (so a capped scatter still shows
    where along the run the out-of-band samples are)."""
    if idx.size <= cap:
        return idx
    pick = np.linspace(0, idx.size - 1, cap).round().astype(np.intp)
    return idx[pick]


def is_non_decreasing(t: np.ndarray) -> bool:
    return bool(t.size < 2 or np.all(t[1:] >= t[:-1]))


# --- output -------------------------------------------------------------------------------------


def save_pixmap_atomic(pixmap: QtGui.QPixmap | QtGui.QImage, path: str | os.PathLike[str]) -> Path:
    """Write a PNG through the app's one atomic writer (temp file beside the target, then a rename),
    so a crash or a full disk never leaves a truncated picture under the final name, and the
    targets every writer refuses are refused here too."""
    from PySide6.QtCore import QBuffer, QByteArray, QIODevice

    from ..atomic import WriteError, write_bytes_atomic

    target = Path(path)
    data = QByteArray()
    buf = QBuffer(data)
    buf.open(QIODevice.OpenModeFlag.WriteOnly)
    ok = pixmap.save(buf, "PNG")
    buf.close()
    if not ok:
        raise WriteError(5, "the PNG could not be produced", str(target))  # 5: EIO
    write_bytes_atomic(target, bytes(data.data()))
    return target
