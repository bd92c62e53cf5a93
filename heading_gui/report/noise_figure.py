"""The protocol's figure of a run's noise by time scale (issue 25, item 4): the overlapping Allan
deviation of x with its intervals, slope guides for white, flicker and random walk, and the Schuler
period, as in the window's Noise tab.

The axes are logarithmic: the curves are drawn at log10 of τ and of the ADEV on linear axes, with
the ticks labelled in plain numbers (PlotCurveItem, which the protocol's renderer uses, has no log
mode of its own).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QRectF, Qt
from PySide6.QtGui import QPainter

from ..analysis.method import run_label
from ..analysis.noise import SCHULER_PERIOD_S, NoiseResult, noise_of
from ..analysis.units import SYMBOL, format_number

#: slope guides: name -> (exponent of τ, colour, line style); the window's (ui.noise_plot)
GUIDES: dict[str, tuple[float, str, Qt.PenStyle]] = {
    "white": (-0.5, "#009E73", Qt.PenStyle.DashLine),
    "flicker": (0.0, "#E69F00", Qt.PenStyle.DashLine),
    "random walk": (0.5, "#D55E00", Qt.PenStyle.DashLine),
}
ADEV_COLOR = "#0072B2"
SCHULER_COLOR = "#CC79A7"


def guide_anchor(adev: np.ndarray, slope: float) -> int:
    """Where a guide starts: white from the first τ (where white noise shows, if anywhere); flicker
    and random walk from the smallest ADEV among the first two thirds of the τ, towards the long τ
    where they would take over (never from the last τ, where a guide would have no length)."""
    return 0 if slope < 0 else int(np.argmin(adev[: max(1, 2 * len(adev) // 3)]))


def guide_line(
    t0: float, t1: float, y0: float, slope: float, y_lo: float, y_hi: float
) -> tuple[np.ndarray, np.ndarray]:
    """A line y = y0·(τ/t0)^slope from t0 towards t1, cut where it leaves [y_lo, y_hi] so that a
    guide never stretches the plot's range."""
    end = t1
    if slope > 0:
        end = min(t1, t0 * (y_hi / y0) ** (1 / slope))
    elif slope < 0:
        end = min(t1, t0 * (y_lo / y0) ** (1 / slope))
    xs = np.array([t0, max(end, t0)])
    return xs, y0 * (xs / t0) ** slope


def log_ticks(lo: float, hi: float) -> list[list[tuple[float, str]]]:
    """Ticks for a log10 axis from lo to hi: decades labelled as plain numbers (1 000, not 10³ run
    into the next), 2 and 5 labelled too when the range is under two decades, others unlabelled."""
    a, b = math.floor(math.log10(lo)), math.ceil(math.log10(hi))
    few = b - a <= 2
    major, minor = [], []
    for k in range(a, b + 1):
        for d in range(1, 10):
            v = d * 10.0**k
            if d == 1:
                major.append((math.log10(v), format_number(v, 3)))
            elif few and d in (2, 5):
                minor.append((math.log10(v), format_number(v, 3)))
            else:
                minor.append((math.log10(v), ""))
    return [major, minor]


def render_noise(renderer: Any, painter: QPainter, target: QRectF, nr: NoiseResult) -> None:
    """Draw one run's ADEV into the protocol's painter with the protocol's PlotRenderer."""
    w_px, h_px = renderer._scene_size(target)
    pw = renderer._widget("noise", w_px, h_px)
    plot = pw.getPlotItem()
    plot.clear()
    style = {"font-size": "10px", "color": "#000000"}
    plot.setLabel("left", f"Allan deviation of x ({SYMBOL.get(nr.unit, nr.unit)})", **style)
    plot.setLabel("bottom", "averaging time τ (s)", **style)
    taus = np.asarray(nr.taus, dtype=float)
    adev = np.asarray(nr.adev, dtype=float)
    lo, hi = np.asarray(nr.adev_lo, dtype=float), np.asarray(nr.adev_hi, dtype=float)
    lt = np.log10(taus)
    y_lo, y_hi = float(np.min(lo)) / 2, float(np.max(hi)) * 2
    for s, color, pstyle in GUIDES.values():
        k = guide_anchor(adev, s)
        gx, gy = guide_line(taus[k], taus[-1], adev[k], s, y_lo, y_hi)
        plot.addItem(pg.PlotCurveItem(np.log10(gx), np.log10(gy), pen=renderer._pen(color, 0.3, pstyle)))
    bars_x = np.repeat(lt, 2)
    bars_y = np.log10(np.column_stack([lo, hi]).ravel())
    plot.addItem(pg.PlotCurveItem(bars_x, bars_y, connect="pairs", pen=renderer._pen(ADEV_COLOR, 0.2)))
    plot.addItem(pg.PlotCurveItem(lt, np.log10(adev), pen=renderer._pen(ADEV_COLOR, 0.4)))
    ly_lo, ly_hi = math.log10(float(np.min(lo))), math.log10(float(np.max(hi)))
    pad_y = 0.06 * max(ly_hi - ly_lo, 0.5)
    pad_x = 0.03 * max(lt[-1] - lt[0], 0.5)
    if taus[0] <= SCHULER_PERIOD_S <= taus[-1]:
        xs = math.log10(SCHULER_PERIOD_S)
        dotted = renderer._pen(SCHULER_COLOR, 0.4, Qt.PenStyle.DotLine)
        plot.addItem(pg.PlotCurveItem([xs, xs], [ly_lo - pad_y, ly_hi + pad_y], pen=dotted))
    plot.getAxis("bottom").setTicks(log_ticks(taus[0], taus[-1]))
    plot.getAxis("left").setTicks(log_ticks(float(np.min(lo)), float(np.max(hi))))
    plot.setXRange(lt[0] - pad_x, lt[-1] + pad_x, padding=0)
    plot.setYRange(ly_lo - pad_y, ly_hi + pad_y, padding=0)
    renderer._render(pw, painter, target)


def noise_figure(builder: Any, run: Any) -> None:
    """The figure and its caption in a run's section of the protocol (content.Builder), or one line
    saying why there is none."""
    from .content import esc
    from .layout import DrawBlock, HtmlBlock

    nr = noise_of(run)
    if nr is None or builder.renderer is None:
        done = getattr(run, "noise", None)
        why = esc(getattr(done, "reason", "not computed")) if done is not None else "not computed"
        builder.para(f"Noise by time scale (Allan deviation): {why}.", "small")
        return
    builder.figures += 1
    fig = builder.figures
    renderer = builder.renderer

    def draw(ctx: Any, rect: QRectF, d: NoiseResult = nr) -> None:
        render_noise(renderer, ctx.painter, rect, d)

    longest = format_number(nr.taus[-1], 3)
    schuler = (
        "purple dotted: the Schuler period, 84.4 min"
        if nr.taus[0] <= SCHULER_PERIOD_S <= nr.taus[-1]
        else f"the Schuler period (84.4 min) lies beyond this run's longest τ ({longest} s)"
    )
    meaning = (
        f"{esc(nr.noise_type)} noise dominates at the run's own time scale: σ̂<sub>TS</sub> depends on the "
        "run's length, and runs of different lengths cannot be compared by σ alone"
        if nr.length_dependent
        else "white noise at the run's own time scale: σ̂<sub>TS</sub> does not depend on the run's length"
    )
    version = nr.method.split(":", 1)[0]  # "allantools 2024.06"
    caption = (
        f'<p class="caption"><b>Figure {fig}.</b> Noise of x by time scale, {esc(run_label(run.name))}: '
        f"overlapping Allan deviation of x (blue; {100 * nr.ci:.1f} % intervals, Greenhall's edf), "
        "log–log. Dashed guides: white τ<sup>−1/2</sup> (green), flicker τ<sup>0</sup> (orange), random "
        f"walk τ<sup>+1/2</sup> (vermillion); {schuler}. Dominant noise {esc(nr.noise_type)} (α = "
        f"{format_number(nr.alpha, 2)}, lag-1 autocorrelation identification up to τ = "
        f"{format_number(nr.alpha_tau, 3)} s): {meaning}. By {esc(version)} (oadev, autocorr_noise_id, "
        "edf_greenhall, confidence_interval; README, Noise by time scale).</p>"
    )
    builder.add(DrawBlock(44.0, draw, keep_with_next=True, space_after_mm=1.0))
    builder.add(HtmlBlock(caption, space_after_mm=2.5))
