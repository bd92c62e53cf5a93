"""What the protocol says, as layout blocks: every number comes from the result objects.

Numbers in the tables are printed with ``fmt(value, DIGITS)`` (six significant digits), the same
function the rest of the application uses, so a test can format the results the same way and find
them in the PDF. Text from the project (titles, names, remarks) is always HTML-escaped.
"""

from __future__ import annotations

import html
import math
import numbers
import platform
import re
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from PySide6.QtCore import QLineF, QPointF, QRectF, Qt
from PySide6.QtGui import QColor, QFontMetricsF, QPen

from .._version import __version__
from ..analysis.method import fmt as _fmt
from ..analysis.method import run_label, run_title
from ..analysis.results import RunResult, TrialResult, Verdict
from ..analysis.risk import percent, risk_sentence, trial_risk_sentence
from ..analysis.settings import DECISION_RULES, VARIANTS
from ..analysis.units import SYMBOL, format_dof, group_digits, minus_signs, plural
from .layout import Block, Context, DrawBlock, Frame, HtmlBlock, TableBlock
from .plots import (
    MAX_POINTS,
    SENSOR_COLOR_NAMES,
    OCPlotData,
    OverviewPlotData,
    PlotRenderer,
    RunPlotData,
    oc_plot_data,
    overview_plot_data,
    run_plot_data,
)
from .protocol import NO_REASON, run_coverage

#: Significant digits of every number in the protocol's tables.
DIGITS = 6
#: Longer lists (excluded intervals) leave the table for a paragraph that may flow over pages.
MAX_LISTED_IN_TABLE = 8

PAPER = (
    "V. A. Granovskii and M. D. Kudryavtsev, “Intercomparisons of Inertial Heading Sensors: Reference "
    "Sensor with Zero Systematic Error”, Concern CSRI Elektropribor, St. Petersburg"
)
UNIT_NAMES = {"deg": "degrees", "arcmin": "arc minutes", "arcsec": "arc seconds", "mrad": "milliradians"}


def fmt(v: float, digits: int = 4) -> str:
    """analysis.method.fmt for the printed page: negative numbers with the minus sign U+2212."""
    return _fmt(v, digits).replace("-", "\u2212")


def runs_label(names: Sequence[str]) -> str:
    """ "run 2", "runs 2, 3", or the names alone when they say "run" themselves ("run2, run3")."""
    if all(n.lower().startswith("run") for n in names):
        return ", ".join(names)
    return f"run{'s' if len(names) > 1 else ''} {', '.join(names)}"


def esc(text: Any) -> str:
    return html.escape(str(text), quote=True)


def num(v: float | int | None) -> str:
    """A table number: fmt() at DIGITS significant digits; integers as they are."""
    if v is None:
        return "—"
    if isinstance(v, numbers.Integral):  # counts: every digit (fmt would give 4.23e+06), grouped
        return group_digits(int(v))
    if isinstance(v, float) and not math.isfinite(v):
        return "—"
    return fmt(float(v), DIGITS)


def unit_of(units: str) -> str:
    return SYMBOL[units]


def unit2_of(units: str) -> str:
    return "mrad²" if units == "mrad" else f"{SYMBOL[units]}²"


def verdict_html(v: Verdict) -> str:
    return f'<span class="{v.value}">{v.label}</span>'


VERDICT_COLORS = {Verdict.GOOD: "#116b2b", Verdict.UNDECIDED: "#8a5a00", Verdict.BAD: "#b00020"}


def verdict_plain(v: Verdict) -> str:
    """The verdict in its colour but regular weight (dense tables)."""
    return f'<span style="color: {VERDICT_COLORS[v]};">{v.label}</span>'


def strip_verdict(reason: str, v: Verdict) -> str:
    """The analysis' reason without its leading "GOOD — " (the verdict is printed just before it)."""
    for sep in (" — ", " - "):
        if reason.startswith(v.label + sep):
            return reason[len(v.label) + len(sep) :]
    return reason


def strip_run(reason: str, name: str) -> str:
    """The reason without its leading "run3: " where the run was just named ("Verdict of run3")."""
    for who in (run_label(name), name):
        if reason.startswith(who + ": "):
            rest = reason[len(who) + 2 :]
            return rest[:1].upper() + rest[1:]
    return reason


def or_dash(text: str | None) -> str:
    return esc(text) if text else "—"


@dataclass(frozen=True)
class ProtocolText:
    """The protocol's own fields (see protocol.ProtocolInfo), resolved against the project."""

    protocol_number: str
    operator: str
    organisation: str
    remarks: str
    trial_remarks: str
    date_of_issue: str
    checked_by: str
    approved_by: str
    generated_utc: str
    conditions: str = ""
    sigma_ref_basis: str = ""


class Builder:
    """Builds the blocks of one protocol for one device (measures depend on the device)."""

    def __init__(
        self,
        ctx: Context,
        trial: TrialResult,
        project: Any,
        text: ProtocolText,
        renderer: PlotRenderer | None,
    ) -> None:
        self.ctx = ctx
        self.trial = trial
        self.project = project
        self.meta = getattr(project, "meta", None)
        self.text = text
        self.renderer = renderer
        self.s = trial.settings
        # Raises ReportError when the result lacks a run the project includes (see run_coverage).
        self.coverage = run_coverage(trial, project)
        self.u = unit_of(self.s.units)
        self.u2 = unit2_of(self.s.units)
        self.blocks: list[Block] = []
        self.figures = 0
        self.oc_figures: dict[str, int] = {}  # run name -> number of its operating-characteristic figure
        # Where the sections are, for the text that points at them (the multi-sensor protocol, see
        # parts.py, numbers its sections otherwise).
        self.checks_ref = "section 4"
        self.results_ref = "section 7"
        self.runs_ref = "section 3"
        # The accented symbols in a face that places combining accents right (see layout.Fonts).
        face = ctx.fonts.symbol

        def sym(t: str) -> str:
            return f"<span style=\"font-family: '{face}';\">{t}</span>"

        self.D_X = sym("D&#x0303;") + "<sub>x</sub>"
        self.X_BAR = sym("x&#x0304;")
        self.SIGMA_HAT = sym("σ&#x0302;")
        self.S_TS = self.SIGMA_HAT + "<sub>TS</sub>"
        self.S_MAX = sym("σ") + "<sub>max</sub>"
        self.S_REF_MAX = sym("σ") + "<sub>ref,max</sub>"
        self.S_REF = sym("σ") + "<sub>ref</sub>"

    # -- helpers -----------------------------------------------------------------------------------

    def table_attrs(self) -> str:
        c = self.ctx
        return (
            f'width="100%" cellspacing="0" cellpadding="{c.px(0.8)}" border="{c.px(0.12)}" '
            'style="border-collapse: collapse; border-color: #9aa5b1; border-style: solid;"'
        )

    def rich(self, text: str) -> str:
        """Escaped text from the analysis with its accented symbols set in the symbol face (and its
        negative numbers with the minus sign)."""
        out = esc(minus_signs(text))
        for plain, html_sym in (
            ("D\u0303x", self.D_X),
            ("σ\u0302_TS", self.S_TS),
            ("σ\u0302", self.SIGMA_HAT),
            ("x\u0304", self.X_BAR),
        ):
            out = out.replace(plain, html_sym)
        return out

    def q(self, v: float | None) -> str:
        """A value with its unit: 0.1° (no space before °, ′, ″), 0.1 mrad."""
        return f"{num(v)}{'' if self.s.units != 'mrad' else ' '}{esc(self.u)}"

    def q2(self, v: float | None) -> str:
        return f"{num(v)}{'' if self.s.units != 'mrad' else ' '}{esc(self.u2)}"

    def add(self, block: Block) -> None:
        self.blocks.append(block)

    def heading(self, level: int, text_html: str, *, new_page: bool = False) -> None:
        self.add(
            HtmlBlock(
                f"<h{level}>{text_html}</h{level}>",
                keep_with_next=True,
                new_page=new_page,
                space_after_mm=0.6,
            )
        )

    def para(
        self, text_html: str, cls: str = "", space_after_mm: float = 2.0, keep_with_next: bool = False
    ) -> None:
        attr = f' class="{cls}"' if cls else ""
        self.add(
            HtmlBlock(
                f"<p{attr}>{text_html}</p>", space_after_mm=space_after_mm, keep_with_next=keep_with_next
            )
        )

    def caption_html(self, text_html: str) -> str:
        return f'<p style="margin-bottom: {self.ctx.px(0.6)};"><b>{text_html}</b></p>'

    def kv_table(
        self,
        pairs: Sequence[tuple[str, str]],
        *,
        caption: str = "",
        columns: int = 2,
        label_pct: int = 0,
        min_rows: int = 2,
    ) -> None:
        """Label/value pairs, `columns` pairs per row (labels shaded)."""
        lp = label_pct or (22 if columns == 1 else 17)
        vp = (100 - columns * lp) // columns
        cg = "<colgroup>" + "".join(f'<col width="{lp}%"/><col width="{vp}%"/>' for _ in range(columns))
        cg += "</colgroup>"
        rows = []
        for i in range(0, len(pairs), columns):
            chunk = list(pairs[i : i + columns])
            while len(chunk) < columns:
                chunk.append(("", ""))
            cells = "".join(
                f'<td width="{lp}%" bgcolor="#f1f4f8" class="label">{k}</td><td width="{vp}%">{v}</td>'
                for k, v in chunk
            )
            rows.append(f"<tr>{cells}</tr>")
        self.add(
            TableBlock(
                [],
                rows,
                table_attrs=self.table_attrs(),
                caption=self.caption_html(caption) if caption else "",
                min_rows=min_rows,
            )
        )

    def grid_table(
        self,
        header: Sequence[str],
        rows: Sequence[Sequence[str]],
        *,
        caption: str = "",
        widths: Sequence[int] | None = None,
        align: str = "",
        min_rows: int = 2,
        space_after_mm: float = 2.5,
    ) -> None:
        """A table with a shaded header row, in the narrow face.

        align: one letter per column (l, c, r; default l for the first column, r for the others).
        """
        names = {"l": "left", "c": "center", "r": "right"}

        def cell(tag: str, i: int, content: str) -> str:
            w = f' width="{widths[i]}%"' if widths else ""
            a = align[i] if i < len(align) else ("l" if i == 0 else "r")
            return f'<{tag}{w} align="{names[a]}">{content}</{tag}>'

        head = "<tr>" + "".join(cell("th", i, h) for i, h in enumerate(header)) + "</tr>"
        body = ["<tr>" + "".join(cell("td", i, c) for i, c in enumerate(r)) + "</tr>" for r in rows]
        self.add(
            TableBlock(
                [head],
                body,
                table_attrs=self.table_attrs() + ' class="grid"',
                caption=self.caption_html(caption) if caption else "",
                min_rows=min_rows,
                space_after_mm=space_after_mm,
            )
        )

    def m(self, attr: str) -> str:
        return or_dash(getattr(self.meta, attr, "") if self.meta is not None else "")

    # -- sections ----------------------------------------------------------------------------------

    def build(self) -> list[Block]:
        self.title()
        self.method()
        for k, run in enumerate(self.trial.runs, start=1):
            self.run_section(k, run)
        self.overview_section(f"3.{len(self.trial.runs) + 1}")
        # The conclusion last, with the signatures under it; it flows on after the reproducibility
        # table rather than leaving that table alone on a page (the noise figures made it so).
        self.diagnostics()
        self.warnings()
        self.reproducibility()
        self.trial_results(new_page=False)
        self.signatures()
        return self.blocks

    def title(self, heading: str = "1&nbsp;&nbsp;Trial") -> None:
        t = self.text
        number = esc(t.protocol_number) if t.protocol_number else "(not assigned)"
        self.add(
            HtmlBlock(
                f"<h1>Test protocol No. {number}</h1>"
                '<p class="small">Intercomparison of a tested heading sensor (TS) with a reference sensor '
                "(RS) with zero systematic error; the decision whether the TS meets its norm.</p>",
                space_after_mm=1.5,
            )
        )
        self.heading(2, heading)
        meta = self.meta
        lat = getattr(meta, "latitude", None) if meta is not None else None
        if lat is None:
            lat = self.s.latitude  # the one the X·sec φ norms use, when only the settings have it
        dates = " – ".join(x for x in (getattr(meta, "date_start", ""), getattr(meta, "date_end", "")) if x)
        if meta is not None and meta.date_start and meta.date_start == meta.date_end:
            dates = meta.date_start
        pairs = [
            ("Trial", self.m("title")),
            ("Ship / platform", self.m("ship")),
            ("Dates", or_dash(dates)),
            ("Place", self.m("place")),
            ("Conditions", or_dash(t.conditions)),
            ("Latitude φ", f"{fmt(lat, 6)}°" if lat is not None else "—"),
            ("Runs", self._runs_count()),
            ("Tested sensor (TS)", self.m("ts_type")),
            ("TS serial No.", self.m("ts_serial")),
            ("Reference sensor (RS)", self.m("rs_type")),
            ("RS serial No.", self.m("rs_serial")),
            ("Operator", or_dash(t.operator)),
            ("Organisation", or_dash(t.organisation)),
            ("Protocol No.", number),
            ("Date of issue", or_dash(t.date_of_issue)),
        ]
        path = getattr(self.project, "path", None)
        pairs.append(("Trial project", esc(Path(path).name) if path is not None else "— (not saved)"))
        pairs.append(("Units", f"{esc(UNIT_NAMES.get(self.s.units, self.s.units))} ({esc(self.u)})"))
        self.kv_table(pairs, columns=2, label_pct=16)
        if t.trial_remarks:
            self.para(f"<b>Trial remarks.</b> {esc(t.trial_remarks)}")
        if t.remarks:
            self.para(f"<b>Protocol remarks.</b> {esc(t.remarks)}")
        self.verdict_box()

    def _runs_count(self) -> str:
        c = self.coverage
        if not c.partial:
            return f"{len(self.trial.runs)}"
        return f"<b>{c.analysed} of {c.total}</b> ({len(c.left_out)} left out by the user, see the verdict)"

    def coverage_html(self) -> str:
        """Page 1, by the verdict: the worst case is over fewer runs than the trial has (else "")."""
        c = self.coverage
        if not c.partial:
            return ""
        items = ", ".join(
            f"<b>{esc(name)}</b> ({f'reason: {esc(reason)}' if reason else esc(NO_REASON)})"
            for name, reason in c.left_out
        )
        text = f"<b>The trial's verdict covers {c.analysed} of {c.total} runs.</b>"
        if items:
            text += f" Left out by the user: {items}."
        return text

    def verdict_box(self, title: str = "Overall verdict", space_after_mm: float = 3.0) -> None:
        """The verdict of self.trial (the worst run's) in a box in its colour: page 1 and section 7;
        title names what it is the verdict of."""
        w = self.trial.worst
        bg = {Verdict.GOOD: "#e3f3e7", Verdict.UNDECIDED: "#fbf0d9", Verdict.BAD: "#f9e0e3"}[w.verdict]
        runs = ", ".join(f"{esc(r.name)}: {verdict_html(r.verdict)}" for r in self.trial.runs)
        covers = self.coverage_html()
        covers = (
            f'<br/><span style="color: #7a2e00;">{covers}</span>' if covers else ""
        )  # dark orange: read as a caution in print, still black enough on a monochrome printer
        self.add(
            HtmlBlock(
                f'<table width="100%" cellspacing="0" cellpadding="{self.ctx.px(2.0)}" '
                f'border="{self.ctx.px(0.25)}" '
                f'style="border-collapse: collapse; border-color: #555555; border-style: solid;">'
                f'<tr><td bgcolor="{bg}"><span style="font-size: {self.ctx.base_pt + 3}pt;">'
                f"<b>{title}: "
                f"{verdict_html(w.verdict)}</b></span><br/>"
                f"{self.rich(strip_verdict(w.reason, w.verdict))}<br/>"
                f'<span class="small">Runs: {runs}. Details in {self.results_ref}.</span>{covers}<br/>'
                f'<span class="small">{self.worst_risk_line()}</span></td></tr></table>',
                space_after_mm=space_after_mm,
                splittable=False,
            )
        )

    def method(self) -> None:
        s, e = self.s, self.s.effective()
        r0 = self.trial.runs[0]
        c6, cl = r0.criterion6, r0.confidence_limits
        self.heading(2, "2&nbsp;&nbsp;Method and settings")
        self.para(
            f"Method of {esc(PAPER)}. For every sample the difference x<sub>i</sub> = φ<sub>i</sub> − "
            f"φ<sub>ref,i</sub> of the TS and RS headings is formed; each run gives the mean {self.X_BAR} "
            f"and the sample variance {self.D_X} (4). Criterion (5) compares {self.D_X} with {self.S_MAX}² + "
            f"{self.S_REF_MAX}² (BAD above) and with {self.S_MAX}² + M²{self.S_REF_MAX}² (GOOD at or "
            "below; in between is the dead zone). Criterion (6) counts the samples beyond the band (*) "
            "c ± L* (n⁺) and beyond the band (**) c ± L** (n⁺⁺): BAD if n⁺ &gt; n(1 − P), GOOD if "
            "n⁺⁺ ≤ n(1 − P). A run is BAD if either criterion says BAD, GOOD if both say GOOD, and "
            "UNDECIDED otherwise; the trial's verdict is the worst run's (worst case). The paper's "
            f"limits (7) of the TS total error, c ± K<sub>TS</sub>·{self.S_TS} with {self.S_TS} = "
            f"√({self.D_X} − {self.S_REF}²), are plug-in values, not confidence limits, reported "
            f"and not deciding. The assumption checks ({self.checks_ref}) are reported and never "
            "change a verdict."
        )
        if s.secant_norms:
            norm_ts = (
                f"X·sec φ with X = {self.q(s.norms.sigma_max)} and φ = {fmt(s.latitude, 6)}°: "
                f"{self.q(e.sigma_max)} (sec φ = {num(e.secant)})"
            )
        else:
            norm_ts = f"{self.q(e.sigma_max)} (not scaled with latitude)"
        ref_note = f" (= {self.S_REF_MAX}, assumption (c))" if s.norms.sigma_ref is None else " (given)"
        origin = getattr(self.meta, "sigma_ref_origin", "") if self.meta is not None else ""
        if s.norms.sigma_ref is not None and origin:
            ref_note = f" (given: from {esc(origin)})"
        variant = f"{esc(s.variant)}: {esc(VARIANTS[s.variant])}"
        centre = {
            "A": "c = 0",
            "B": f"c = pooled mean of all runs = {self.q(self.trial.pooled_mean)}",
            "C": f"c = {self.X_BAR} of each run",
        }[s.variant]
        detrend = "none" if s.detrend == "none" else esc(s.detrend)
        trim = f"first {fmt(s.trim_start, 6)} s of every run dropped" if s.trim_start > 0 else "none"
        pairs = [
            ("Variant", variant),
            ("Centre c of the bands", centre),
            ("Error models", f"TS {esc(s.ts_model)}, RS {esc(s.rs_model)}"),
            ("Confidence probability P", num(s.p)),
            ("Dead-zone coefficient M", num(s.m)),
            (f"TS norm {self.S_MAX}", norm_ts),
            (f"RS norm {self.S_REF_MAX}", self.q(e.sigma_ref_max)),
            (f"RS {self.S_REF} used for {self.S_TS}", f"{self.q(e.sigma_ref)}{ref_note}"),
            *(
                [(f"Basis of {self.S_REF}", esc(self.text.sigma_ref_basis))]
                if self.text.sigma_ref_basis
                else []
            ),
            (
                "Criterion (5): GOOD if",
                f"{self.D_X} ≤ {self.S_MAX}² + M²·{self.S_REF_MAX}² = {self.q2(r0.criterion5.limit_good)}",
            ),
            (
                "Criterion (5): BAD if",
                f"{self.D_X} &gt; {self.S_MAX}² + {self.S_REF_MAX}² = {self.q2(r0.criterion5.limit_bad)}",
            ),
            (
                "Band (*)",
                f"K* = {num(c6.k_star)}, L* = K*·√({self.S_MAX}² + {self.S_REF_MAX}²) = "
                f"{self.q(c6.limit_star)}",
            ),
            (
                "Band (**)",
                f"K** = {num(c6.k_star_star)}, L** = K**·√({self.S_MAX}² + M²·{self.S_REF_MAX}²) = "
                f"{self.q(c6.limit_star_star)}",
            ),
            ("Confidence factor (7)", f"K<sub>TS</sub> = {num(cl.k)} (TS {esc(s.ts_model)} model at P)"),
            ("Decision rule", self.rule_short()),
            ("Stabilization trim", trim),
            ("Drift removal", detrend),
            ("Settings SHA-256", f'<span class="mono">{self.s.digest()}</span>'),
        ]
        self.kv_table(pairs, columns=1, label_pct=27)

    # -- one run -----------------------------------------------------------------------------------

    def _files(self, run: RunResult) -> list[tuple[str, str, str]]:
        """(shown path, sha256, details) of each input: the loader's record, else the project's."""
        src = run.source or {}
        files = [f for f in src.get("files") or [] if isinstance(f, dict)]
        imports = {
            str(f.get("path")): f
            for f in ((src.get("import") or {}).get("files") or [])
            if isinstance(f, dict)
        }
        if files:
            return [
                (
                    self._shown_path(str(f.get("path", ""))),
                    str(f.get("sha256", "")),
                    _file_details(imports.get(str(f.get("path")))),
                )
                for f in files
            ]
        for entry in getattr(self.project, "runs", []):
            if entry.name == run.name:
                return [
                    (self._shown_path(str(self.project.resolve(f))), h, "")
                    for f, h in zip(entry.files, entry.sha256, strict=False)
                ]
        return []

    def _shown_path(self, path: str) -> str:
        """Relative to the project's folder when inside it: the folder is moved as a whole."""
        folder = getattr(self.project, "folder", None) if getattr(self.project, "path", None) else None
        if folder is not None and path:
            try:
                return Path(path).resolve().relative_to(Path(folder).resolve()).as_posix()
            except ValueError:
                pass
        return path

    def run_section(self, k: int, run: RunResult) -> None:
        """Section 3.k of the one-sensor protocol: the run's data and results, its figure, its risk."""
        self.run_results(f"3.{k}", run)
        self.run_figures(run)
        self.risk_section(k, run)

    def run_results(self, number: str, run: RunResult, *, level: int = 2, new_page: bool = True) -> None:
        """One run's inputs, preprocessing, the tables of criteria (5), (6) and (7), its verdict."""
        u, u2 = esc(self.u), esc(self.u2)
        self.heading(
            level,
            f"{number}&nbsp;&nbsp;{esc(run_title(run.name))} — {verdict_html(run.verdict)}",
            new_page=new_page,
        )
        files = self._files(run)
        if files:
            rows = [
                f'<tr><td width="5%" align="right">{i}</td><td width="95%"><b>{esc(Path(p).name)}</b>'
                f"{'' if Path(p).name == p else f' <span class=small>({esc(p)})</span>'}"
                f"{f' <span class=small>— {details}</span>' if details else ''}<br/>"
                f'<span class="mono">SHA-256 {esc(h)}</span></td></tr>'
                for i, (p, h, details) in enumerate(files, start=1)
            ]
            head = '<tr><th width="5%">No.</th><th width="95%">Input file and its SHA-256</th></tr>'
            self.add(TableBlock([head], rows, table_attrs=self.table_attrs(), min_rows=1))
        else:
            self.para("Input files: not recorded (the run was not loaded from files).", "small")
        pre = run.preprocessing
        span = pre.t_end - pre.t_start
        when = (
            f"{fmt(pre.t_start, 6)} s to {fmt(pre.t_end, 6)} s from the run's first sample "
            f"({_duration(span)})"
        )
        window = (run.source or {}).get("window")
        off = float(run.series.t0) if run.series is not None else 0.0
        if isinstance(window, dict) and off != 0.0:
            # A run cut from longer records: its times as the window's Time line shows them too
            when += (
                f"; {fmt(off + pre.t_start, 6)} s to {fmt(off + pre.t_end, 6)} s from the first common "
                "sample of the records, as on the window's Time line"
            )
        epoch0 = run.series.epoch0 if run.series is not None else None
        if epoch0 is not None:
            a = datetime.fromtimestamp(epoch0 + pre.t_start, tz=UTC)
            b = datetime.fromtimestamp(epoch0 + pre.t_end, tz=UTC)
            when += f"; {a:%Y-%m-%d %H:%M:%S} to {b:%Y-%m-%d %H:%M:%S} UTC"
        samples = (
            f"{num(pre.n_raw)} read; {num(pre.n_trimmed)} dropped by the trim, {num(pre.n_excluded)} in "
            f"excluded intervals, {num(pre.n_nonfinite)} non-finite; <b>n = {num(run.n)}</b> used"
        )
        # The analysis records one "excluded ..." step per interval (with its count): those go with the
        # intervals; a long list leaves the table (a table row must fit on one page).
        excl_steps = [_interval_step(x) for x in pre.steps if x.startswith("excluded ")]
        steps = "; ".join(esc(x) for x in pre.steps if not x.startswith("excluded ")) or "none"
        if not pre.excluded:
            excl = "none"
            long_excl = ""
        else:
            listed = excl_steps or [f"{fmt(a, 6)}–{fmt(b, 6)} s" for a, b in pre.excluded]
            if len(listed) <= MAX_LISTED_IN_TABLE:
                excl, long_excl = "; ".join(listed), ""
            else:
                excl = (
                    f"{plural(len(pre.excluded), 'interval')}, {plural(pre.n_excluded, 'sample')} "
                    "(listed below)"
                )
                long_excl = (
                    f'<p class="small"><b>Excluded intervals of {esc(run_label(run.name))}</b> (time from '
                    f"the run's first sample): " + "; ".join(listed) + ".</p>"
                )
        if pre.detrend == "none":
            drift = "none"
        else:
            params = ", ".join(f"{esc(kk)} = {num(vv)}" for kk, vv in pre.detrend_params.items())
            drift = f"{esc(pre.detrend)} removed (peak-to-peak {self.q(pre.detrend_removed_ptp)})" + (
                f"; {params}" if params else ""
            )
        pairs = [
            ("Time span used", when),
            ("Samples", samples),
            ("Excluded intervals", excl),
            ("Drift removal", drift),
            ("Preprocessing steps", steps),
            ("Alignment", self._alignment(run)),
        ]
        if run.pairing is not None:
            pairs.append(("Pairing", self.rich(run.pairing.summary(self.s.units))))
        imp = self._import_summary(run)
        if imp:
            pairs.append(("Import", imp))
        self.kv_table(pairs, columns=1, caption="Data and preprocessing", label_pct=20)
        if long_excl:
            self.add(HtmlBlock(long_excl))

        c5, c6, cl = run.criterion5, run.criterion6, run.confidence_limits
        self.grid_table(
            ["n", f"{self.X_BAR} ({u})", f"{self.D_X} ({u2})", f"√{self.D_X} ({u})", f"{self.S_TS} ({u})"],
            [[num(run.n), num(run.mean), num(run.variance), num(run.std), num(run.sigma_ts)]],
            caption="Moments (4)",
            widths=[20, 20, 20, 20, 20],
            align="ccccc",
            space_after_mm=1.8,
        )
        self.grid_table(
            [
                f"{self.D_X} ({u2})",
                f"GOOD limit {self.S_MAX}² + M²{self.S_REF_MAX}² ({u2})",
                f"BAD limit {self.S_MAX}² + {self.S_REF_MAX}² ({u2})",
                "Verdict (5)",
            ],
            [[num(c5.variance), num(c5.limit_good), num(c5.limit_bad), verdict_html(c5.verdict)]],
            caption="Criterion (5): variance",
            widths=[20, 30, 30, 20],
            align="cccc",
            space_after_mm=1.8,
        )
        self.grid_table(
            [
                f"c ({u})",
                "K*",
                f"L* ({u})",
                "n⁺",
                "K**",
                f"L** ({u})",
                "n⁺⁺",
                "allowed n(1&nbsp;−&nbsp;P)",
                "Verdict (6)",
            ],
            [
                [
                    num(c6.center),
                    num(c6.k_star),
                    num(c6.limit_star),
                    num(c6.n_plus),
                    num(c6.k_star_star),
                    num(c6.limit_star_star),
                    num(c6.n_plus_plus),
                    num(c6.allowed),
                    verdict_html(c6.verdict),
                ]
            ],
            caption="Criterion (6): counts beyond the bands (*) and (**)",
            widths=[12, 10, 11, 9, 10, 11, 9, 14, 14],
            align="ccccccccc",
            space_after_mm=1.8,
        )
        self.grid_table(
            [
                f"c ({u})",
                "K<sub>TS</sub>",
                f"{self.S_TS} ({u})",
                f"lower c − K<sub>TS</sub>{self.S_TS} ({u})",
                f"upper c + K<sub>TS</sub>{self.S_TS} ({u})",
            ],
            [[num(cl.center), num(cl.k), num(cl.sigma_ts), num(cl.low), num(cl.up)]],
            caption="The paper's limits (7) of the TS total error (plug-in values, not confidence limits)",
            widths=[18, 14, 18, 25, 25],
            align="ccccc",
            space_after_mm=1.8,
        )
        self.para(
            f"<b>Verdict of {esc(run_label(run.name))}: {verdict_html(run.verdict)}.</b> "
            f"{self.rich(strip_run(strip_verdict(run.reason, run.verdict), run.name))}",
            space_after_mm=2.5,
        )

    def run_figures(self, run: RunResult) -> None:
        """One run's figure (differences and histogram) and its warnings (not the risk's)."""
        self.plots(run)
        from .noise_figure import noise_figure

        noise_figure(self, run)  # the Allan deviation of x (issue 25)
        risk_warnings = set(run.risk.warnings) if run.risk is not None else set()
        for w in run.warnings:
            if w not in risk_warnings:  # those are listed in the run's decision risk
                self.para(f"<b>Warning:</b> {self.rich(w)}", "small", space_after_mm=1.0)

    def _alignment(self, run: RunResult) -> str:
        al = (run.source or {}).get("alignment")
        if not isinstance(al, dict) or al.get("lag_s") is None:
            return "no TS–RS time offset estimated (the samples are taken as synchronous, assumption (b))"
        if al.get("lag_observable") is False:
            note = f" ({esc(al['lag_note'])})" if al.get("lag_note") else ""
            text = f"the TS–RS time offset is not observable in this run{note}"
        else:
            lag = float(al["lag_s"])
            applied = "applied (TS shifted by it)" if al.get("lag_applied") else "not applied (reported only)"
            text = f"estimated TS–RS time offset {num(lag)} s, {applied}"
            # The loader estimates the offset on the headings, in degrees, whatever the result unit.
            if al.get("std_at_lag") is not None and al.get("std_at_zero") is not None:
                text += (
                    f"; std of x {num(float(al['std_at_lag']))}° at that offset, "
                    f"{num(float(al['std_at_zero']))}° at zero"
                )
        epochs = al.get("epochs")
        if epochs in ("ts", "rs"):
            other = "RS" if epochs == "ts" else "TS"
            text += f"; common epochs: the {str(epochs).upper()}'s ({other} interpolated where needed)"
        return text

    def _import_summary(self, run: RunResult) -> str:
        rep = (run.source or {}).get("import")
        if not isinstance(rep, dict):
            return ""
        parts = []
        if "lines_read" in rep and not rep.get("files"):  # else listed with each file above
            parts.append(f"{_count(rep['lines_read'])} lines read, {_count(rep.get('lines_used', '—'))} used")
        rejected = rep.get("rejected") or {}
        if isinstance(rejected, dict) and rejected:
            parts.append(
                "dropped: "
                + ", ".join(
                    f"{_count(v.get('count') if isinstance(v, dict) else v)} {esc(kind)}"
                    for kind, v in rejected.items()
                )
            )
        gaps = rep.get("gaps") or []
        if gaps:
            parts.append(f"{plural(len(gaps), 'gap')} in the time stamps")
        for w in rep.get("warnings") or []:
            parts.append(f"warning: {self.rich(w)}")
        return "; ".join(parts)

    # -- decision rule and risk (issue 11) -----------------------------------------------------------

    def rule_short(self) -> str:
        """The rule in force in one line (section 2; the whole wording is in section 7)."""
        if self.s.decision_rule == "risk-guarded":
            return (
                "<b>risk-guarded</b>: (5) and (6) combined per run, then a GOOD or BAD stands only if "
                f"its risk is at most the acceptable risk {esc(percent(self.s.risk_limit))}, else "
                "UNDECIDED; worst run "
                "for the trial"
            )
        risk = (
            f"decision risk reported, never deciding (acceptable risk {esc(percent(self.s.risk_limit))})"
            if self.s.risk
            else "decision risk not computed"
        )
        return f"<b>the paper's</b>: (5) and (6) combined per run; worst run for the trial; {risk}"

    def rule_html(self) -> str:
        """The decision rule in force, in words (ISO/IEC 17025 7.8.6: the protocol states it)."""
        lim = esc(percent(self.s.risk_limit))
        good = f"{self.S_MAX}² + M²{self.S_REF_MAX}²"
        bad = f"{self.S_MAX}² + {self.S_REF_MAX}²"
        paper = (
            "BAD if (5) or (6) says BAD, GOOD if both say GOOD, else UNDECIDED (so is a "
            f"{self.D_X} in the dead zone between the GOOD limit {good} and the BAD limit {bad}); the "
            "trial takes the worst run"
        )
        if self.s.decision_rule == "risk-guarded":
            return (
                f"<b>risk-guarded</b> ({esc(DECISION_RULES['risk-guarded'])}): first the paper's rule, "
                f"{paper}; then a GOOD stands only if P(D<sub>x</sub> &gt; {good}) ≤ {lim}, the acceptable "
                f"decision risk (consumer's risk), and a BAD only if P(D<sub>x</sub> ≤ {bad}) ≤ {lim} "
                "(producer's risk), else the run is UNDECIDED, its reason saying which. Each run also "
                "states the paper's own verdict."
            )
        reported = (
            "the decision risk is reported beside each verdict and does not change it"
            if self.s.risk
            else "the decision risk is not computed (switched off in the settings)"
        )
        return f"<b>the paper's</b>, criteria (5) and (6) alone: {paper}; {reported}."

    def worst_risk_line(self) -> str:
        """Page 1, in the verdict box: the worst case's verdict risk and the rule, in one line."""
        w, tr = self.trial.worst, self.trial.trial_risk
        if tr is not None:
            # the trial's own figure, naming the run it comes from (issue 24, item 5)
            return f"<b>Decision risk of the trial.</b> {self.rich(trial_risk_sentence(self.trial))}"
        sentence = self.rich(risk_sentence(w, self.s))
        return (
            f"<b>Decision risk, worst case ({esc(run_label(w.risk_run))}).</b> {sentence}"
            if w.risk_run
            else sentence
        )

    def risk_pairs(self, run: RunResult) -> list[tuple[str, str]]:
        """The numbers of one run's decision risk, label and value."""
        r = run.risk
        p = num(self.s.p)

        def prob(v: float) -> str:
            return f"{num(v)} ({esc(percent(v))})"

        if run.verdict is Verdict.GOOD:
            meaning = (
                "consumer's specific risk (JCGM 106): the probability that the TS, judged GOOD, "
                "in fact exceeds the GOOD limit"
            )
        elif run.verdict is Verdict.BAD:
            meaning = (
                "producer's specific risk (JCGM 106): the probability that the TS, judged BAD, is "
                "in fact within the BAD limit"
            )
        else:
            meaning = ""
        vr = (
            "none (UNDECIDED claims neither conformity nor nonconformity)"
            if r.verdict_risk is None
            else f"{prob(r.verdict_risk)}: {meaning}"
        )
        lags = f"{num(r.acf_lags)} lag{'s' if r.acf_lags != 1 else ''}"
        rough = "" if r.acf_converged else "; the autocorrelation did not die out: rough"
        lo, hi = r.variance_ci
        return [
            (
                f"Bias of {self.D_X}, b = E[{self.D_X}]/D<sub>x</sub>",
                f"{r.bias_factor:.4g} (exact quadratic form of {self.D_X} with the estimated "
                f"autocorrelation, the mean{' and the drift' if self.s.detrend != 'none' else ''} removed: "
                f"{r.bias_exact:.4g}; × the bootstrap's scale s); every χ² figure below uses "
                f"{self.D_X}/b",
            ),
            (
                f"Degrees of freedom ν<sub>eff</sub> of {self.D_X}",
                f"{format_dof(r.nu_eff)} (ν̂ = {format_dof(r.nu_hat)} = tr(AR)²/tr((AR)²) from n = "
                f"{num(run.n)} samples, autocorrelation summed over {lags}{rough}; ν<sub>eff</sub> = "
                "ν̂²/(ν̂ + κ), κ and s calibrated by a parametric bootstrap of Gaussian series with that "
                "autocorrelation, so that a risk reported as ≤ α comes true at most α of the time)",
            ),
            (
                "Confidence interval of D<sub>x</sub>",
                f"[{self.q2(lo)}, {self.q2(hi)}] at P = {p} (two-sided, χ²<sub>ν</sub> with ν = "
                f"ν<sub>eff</sub>, from {self.D_X}/b)",
            ),
            (
                "Upper bound of σ<sub>TS</sub>",
                f"{self.q(r.sigma_ts_upper)} at P = {p} (one-sided, √(ν{self.D_X}/(b·χ²<sub>ν;1−P</sub>) − "
                f"{self.S_REF}²) "
                + (
                    f"with the known {self.S_REF} = {self.q(r.sigma_ref_bound)})"
                    if r.sigma_ref_known
                    else f"with {self.S_REF} = M·{self.S_REF_MAX} = {self.q(r.sigma_ref_bound)}, the "
                    "smallest the RS norm allows: the largest bound)"
                ),
            ),
            (
                f"P(D<sub>x</sub> &gt; GOOD limit {self.q2(r.limit_good)})",
                prob(r.p_above_good_limit),
            ),
            (f"P(D<sub>x</sub> ≤ BAD limit {self.q2(r.limit_bad)})", prob(r.p_below_bad_limit)),
            (f"Verdict risk ({verdict_plain(run.verdict)})", vr),
        ]

    def count6_table(self, run: RunResult, caption: str) -> None:
        c = run.risk.count6
        reps = run.risk.oc.combined.replicas
        self.grid_table(
            [
                "expected n⁺",
                "SD of n⁺",
                "expected n⁺⁺",
                "SD of n⁺⁺",
                "allowed n(1&nbsp;−&nbsp;P)",
                "P(n⁺⁺ &gt; allowed)",
            ],
            [
                [
                    num(c.n_plus_expected),
                    num(c.n_plus_sd),
                    num(c.n_plus_plus_expected),
                    num(c.n_plus_plus_sd),
                    num(run.criterion6.allowed),
                    f"{num(c.p_exceed_allowed)} ({esc(percent(c.p_exceed_allowed))})",
                ]
            ],
            caption=f"{caption} (Monte Carlo, {num(reps)} replicas)",
            widths=[15, 15, 15, 15, 17, 23],
            align="cccccc",
            space_after_mm=1.8,
        )

    def risk_section(self, k: int, run: RunResult, number: str = "") -> None:
        """Per run: the rule in force, the numbers of the decision risk, its warnings and the OC."""
        self.heading(
            3, f"{number or f'3.{k}.1'}&nbsp;&nbsp;{esc(run_title(run.name))}: decision rule and risk"
        )
        lim = esc(percent(self.s.risk_limit))
        if self.s.decision_rule == "risk-guarded":
            rule = (
                "risk-guarded — a GOOD or BAD of criteria (5) and (6) stands only if its risk below is at "
                f"most the acceptable risk {lim}, else the run is UNDECIDED."
            )
            paper = run.paper_verdict or run.verdict
            rule += (
                f" The paper's criteria say {verdict_html(paper)}; under this rule the verdict is "
                f"{verdict_html(run.verdict)}."
            )
        else:
            rule = (
                f"the paper's — criteria (5) and (6) decide, a {self.D_X} in the dead zone between the "
                "limits gives UNDECIDED"
            )
            rule += (
                "; the risk below is reported and does not change the verdict."
                if run.risk is not None
                else "."
            )
        if run.risk is None:
            why = (
                f"is not available: {esc(run.risk_reason)}; no probability is claimed for it"
                if run.risk_reason
                else "was not computed: it is switched off in the settings"
            )
            self.para(
                f"<b>Decision rule:</b> {rule} The decision risk of this verdict {why}.", space_after_mm=2.5
            )
            return
        self.para(f"<b>Decision rule:</b> {rule}", keep_with_next=True, space_after_mm=1.0)
        self.para(self.rich(run.risk.sentence), keep_with_next=True, space_after_mm=1.5)
        pairs = self.risk_pairs(run)
        # Whole, with the rule above it: six numbers read together (min_rows: never split)
        self.kv_table(
            pairs, columns=1, caption="Decision risk of the verdict", label_pct=34, min_rows=len(pairs)
        )
        self.count6_table(
            run, "Criterion (6) under the run's autocorrelation, for a TS exactly at σ<sub>max</sub>"
        )
        for w in run.risk.warnings:
            self.para(f"<b>Warning:</b> {self.rich(w)}", "small", space_after_mm=1.0)
        self.oc_figure(run)

    def oc_figure(self, run: RunResult) -> None:
        data = oc_plot_data(run.risk, self.s)
        if data is None or self.renderer is None:
            return
        self.figures += 1
        fig = self.oc_figures[run.name] = self.figures
        renderer = self.renderer

        def draw(ctx: Context, rect: QRectF, d: OCPlotData = data) -> None:
            renderer.render_oc(ctx.painter, rect, d)

        oc = run.risk.oc
        est = f"{num(data.estimate)}" + (
            " (beyond the plotted range: drawn at its edge)"
            if not data.ratio[0] <= data.estimate <= data.ratio[-1]
            else ""
        )
        note = f"; {self.rich(oc.note)}" if oc.note else ""
        caption = (
            f'<p class="caption"><b>Figure {fig}.</b> Operating characteristic of '
            f"{esc(run_label(run.name))}: "
            "the probability of each verdict against the true σ<sub>TS</sub>/σ<sub>max</sub> for this "
            f"run's n = {num(run.n)}, ν<sub>eff</sub> = {format_dof(run.risk.nu_eff)}, M, P and models; "
            "P(GOOD) green (falling), P(UNDECIDED) orange, P(BAD) vermillion (rising). Wide solid lines: "
            "criterion (5) alone, in closed form (χ²<sub>ν</sub>); narrow dashed lines in a darker shade: "
            "criteria (5) and (6) combined, by Monte Carlo with the run's autocorrelation "
            f"({num(data.replicas)} replicas{note}). Black line: "
            f"this run's estimate {self.S_TS}/σ<sub>max</sub> = {est}; grey dotted: where D<sub>x</sub> "
            "equals the GOOD and the BAD limit of criterion (5) (the dead zone between).</p>"
        )
        self.add(DrawBlock(52.0, draw, keep_with_next=True, space_after_mm=1.0))
        self.add(HtmlBlock(caption, space_after_mm=2.5))

    def trial_risk(self) -> None:
        """Section 7: the rule and the decision risk of the worst case."""
        w = self.trial.worst
        run = next((r for r in self.trial.runs if r.name == w.risk_run), None)
        if run is None or run.risk is None:
            self.kv_table(
                [
                    ("Decision rule (ISO/IEC 17025 7.8.6)", self.rule_html()),
                    ("Decision risk", "not computed (switched off in the settings)"),
                ],
                columns=1,
                caption="Decision rule and risk of the worst case",
                label_pct=30,
            )
            return
        fig = self.oc_figures.get(run.name)
        pairs = [("Decision rule (ISO/IEC 17025 7.8.6)", self.rule_html())]
        pairs += self.risk_pairs(run)
        if fig is not None:
            pairs.append(
                ("Operating characteristic", f"Figure {fig} ({self.runs_ref}, {esc(run_label(run.name))})")
            )
        c = run.risk.count6
        pairs.insert(
            -1 if fig is not None else len(pairs),
            (
                "Criterion (6) at σ<sub>max</sub>",
                f"P(n⁺⁺ &gt; allowed {num(run.criterion6.allowed)}) = {num(c.p_exceed_allowed)} "
                f"({esc(percent(c.p_exceed_allowed))}); expected n⁺ = {num(c.n_plus_expected)} (SD "
                f"{num(c.n_plus_sd)}), n⁺⁺ = {num(c.n_plus_plus_expected)} (SD {num(c.n_plus_plus_sd)}); "
                f"Monte Carlo, {num(run.risk.oc.combined.replicas)} replicas, with the run's "
                "autocorrelation",
            ),
        )
        self.kv_table(
            pairs,
            columns=1,
            caption=f"Decision rule and risk of the worst case ({esc(run_label(run.name))})",
            label_pct=30,
        )
        for x in run.risk.warnings:
            self.para(
                f"<b>Warning ({esc(run_label(run.name))}):</b> {self.rich(x)}", "small", space_after_mm=1.0
            )
        # The worst case's risk is one run's; another run's verdict may be far less sure.
        lim = self.s.risk_limit
        unsure = [
            f"{esc(run_label(r.name))} ({verdict_plain(r.verdict)}, {esc(percent(r.risk.verdict_risk))})"
            for r in self.trial.runs
            if r is not run
            and r.risk is not None
            and r.risk.verdict_risk is not None
            and r.risk.verdict_risk > lim
        ]
        if unsure:
            self.para(
                f"Other runs whose verdict risk exceeds the acceptable risk {esc(percent(lim))}: "
                f"{', '.join(unsure)}.",
                "small",
                space_after_mm=2.0,
            )

    def plots(self, run: RunResult) -> None:
        data = run_plot_data(run, self.s)
        if data is None or self.renderer is None:
            self.para("Plots: not available (the result carries no sample series).", "small")
            return
        self.figures += 1
        fig = self.figures
        renderer = self.renderer

        def draw(ctx: Context, rect: QRectF, d: RunPlotData = data) -> None:
            gap = ctx.mm(3.0)
            w_left = (rect.width() - gap) * 0.62
            left = QRectF(rect.left(), rect.top(), w_left, rect.height())
            right = QRectF(rect.left() + w_left + gap, rect.top(), rect.width() - w_left - gap, rect.height())
            renderer.render_series(ctx.painter, left, d)
            renderer.render_histogram(ctx.painter, right, d)

        decim = (
            f"drawn as the minimum and maximum of {num(MAX_POINTS // 2)} time bins"
            if data.n > MAX_POINTS
            else "every sample drawn"
        )
        k = data.hist.outside
        outside = f"; {num(k)} sample{' lies' if k == 1 else 's lie'} outside the plotted range" if k else ""
        caption = (
            f'<p class="caption"><b>Figure {fig}.</b> Left: x = TS − RS of {esc(run_label(run.name))} after '
            f"preprocessing (n = {num(run.n)}, {decim}); centre line c = {self.q(data.center)} (black), "
            f"band (*) c ± L* = ±{self.q(data.limit_star)} (vermillion, dashed), band (**) c ± L** = "
            f"±{self.q(data.limit_star_star)} (purple, dash-dotted). Right: histogram of x "
            f"(density{outside}) "
            f"with the model density about {self.X_BAR} (solid: TS {esc(self.s.ts_model)} with "
            f"{self.S_TS}, RS "
            f"{esc(self.s.rs_model)} with {self.S_REF}) and the density at the norms about c (dashed: "
            f"{self.S_MAX}, {self.S_REF_MAX}).</p>"
        )
        self.add(DrawBlock(64.0, draw, keep_with_next=True, space_after_mm=1.0))
        self.add(HtmlBlock(caption, space_after_mm=2.5))

    # -- the trial ---------------------------------------------------------------------------------

    def trial_results(
        self,
        number: str = "7",
        *,
        level: int = 2,
        new_page: bool = True,
        box: bool = True,
        risk: bool = True,
    ) -> None:
        """All runs in one table, the worst case, the worst case's decision risk (risk) and the
        verdict box under it (box)."""
        u, u2 = esc(self.u), esc(self.u2)
        self.heading(level, f"{number}&nbsp;&nbsp;Results over the trial (worst case)", new_page=new_page)
        rows = [
            [
                esc(r.name),
                num(r.n),
                num(r.mean),
                num(r.variance),
                num(r.sigma_ts),
                num(r.criterion6.n_plus),
                num(r.criterion6.n_plus_plus),
                num(r.criterion6.allowed),
                verdict_plain(r.criterion5.verdict),
                verdict_plain(r.criterion6.verdict),
                verdict_html(r.verdict),
            ]
            for r in self.trial.runs
        ]
        self.grid_table(
            [
                "Run",
                "n",
                f"{self.X_BAR} ({u})",
                f"{self.D_X} ({u2})",
                f"{self.S_TS} ({u})",
                "n⁺",
                "n⁺⁺",
                "allowed",
                "(5)",
                "(6)",
                "Verdict",
            ],
            # No column widths: Qt sizes the columns by their content, which fits 11 columns on A4.
            rows,
            caption="All runs",
            widths=None,
            align="lrrrrrrrccc",
            min_rows=3,
        )
        w = self.trial.worst
        pairs = [
            (f"Largest {self.D_X}", f"{self.q2(w.variance)} ({esc(run_label(w.variance_run))})"),
            (f"Largest {self.S_TS}", f"{self.q(w.sigma_ts)} ({esc(run_label(w.sigma_ts_run))})"),
            ("The paper's limits (7) over the trial (plug-in values)", f"[{self.q(w.low)}, {self.q(w.up)}]"),
            (
                "Worst verdict",
                f"{verdict_html(w.verdict)} ({esc(runs_label(w.verdict_runs))})",
            ),
        ]
        if self.s.variant == "B":
            pairs.append(("Pooled mean (centre c, variant B)", self.q(self.trial.pooled_mean)))
        if self.trial.trial_risk is not None:
            bound = (
                f"; largest upper bound of {self.S_TS} {self.q(w.sigma_ts_upper)} ("
                f"{esc(run_label(w.sigma_ts_upper_run))})"
                if w.sigma_ts_upper is not None
                else ""
            )
            pairs.append(("Trial verdict risk", self.rich(trial_risk_sentence(self.trial)) + bound))
        self.kv_table(pairs, columns=1, caption="Worst case", label_pct=30)
        zero = [r.name for r in self.trial.runs if r.sigma_ts == 0.0]
        if zero:
            # A 0 in the σ̂_TS column and limits collapsed to a point are no misprint: say why.
            self.para(
                f"{self.S_TS} = 0 ({esc(runs_label(zero))}): "
                f"{self.D_X} ≤ σ<sub>ref</sub>², the known scatter of the RS explains all of the "
                "differences, so the limits (7) reduce to the bias c; check σ<sub>ref</sub>.",
                "small",
                space_after_mm=1.5,
            )
        if risk:
            self.trial_risk()
        if box:
            self.verdict_box()
        imo = getattr(self.trial, "imo_a424", None)
        if imo is not None:
            from .conformity import conformity_section

            conformity_section(self, imo)  # issue 27: beside the verdict, never changing it

    def overview_section(self, number: str) -> None:
        """After the runs: every run's σ̂_TS and its upper bound against the norm, in one figure."""
        if self.renderer is None or not self.trial.runs:
            return
        self.heading(3, f"{number}&nbsp;&nbsp;All runs against the norm")
        name = getattr(self.meta, "ts_type", "") if self.meta is not None else ""
        self.overview_figure([(name or "TS", self.trial)])

    def overview_figure(self, groups: Sequence[tuple[str, TrialResult]]) -> None:
        """σ̂_TS of every run with its upper bound against σ_max, one colour per sensor under test."""
        data = overview_plot_data(groups)
        if data is None or self.renderer is None:
            return
        self.figures += 1
        fig = self.figures
        renderer = self.renderer

        def draw(ctx: Context, rect: QRectF, d: OverviewPlotData = data) -> None:
            renderer.render_overview(ctx.painter, rect, d)

        p = num(self.s.p)
        several = len(data.series) > 1
        colours = "; ".join(
            f'<span style="color: {x.color};">●</span> {esc(x.name)} ({SENSOR_COLOR_NAMES[i % 7]})'
            for i, x in enumerate(data.series)
        )
        norm = data.common_norm
        norm_text = (
            f"dashed black line: the norm {self.S_MAX} = {self.q(norm)}"
            if norm is not None
            else f"dashed lines: each sensor's own norm {self.S_MAX}, in its colour"
        )
        bound = (
            f"whisker up to a bar: the one-sided upper bound of σ<sub>TS</sub> at P = {p} (see each "
            "run's decision risk)"
            if data.has_bounds
            else "no upper bounds: the decision risk was not computed"
        )
        who = f"one colour per sensor under test: {colours}" if several else f"sensor {colours}"
        beyond = data.beyond()
        if beyond:
            bound += (
                "; a bar beyond the top of the axis is drawn to it with an arrow head ("
                + ", ".join(f"{esc(run_label(r))}: {self.q(u)}" for r, u in beyond)
                + ")"
            )
        caption = (
            f'<p class="caption"><b>Figure {fig}.</b> Overview: the estimate {self.S_TS} of every run '
            f"(dot), {bound}; {norm_text}. A dot above the line is a run whose scatter exceeds the "
            f"norm; a bar above it, a run whose data cannot rule that out. {who}.</p>"
        )
        self.add(DrawBlock(48.0, draw, keep_with_next=True, space_after_mm=1.0))
        self.add(HtmlBlock(caption, space_after_mm=2.5))

    def diagnostics(self, number: str = "4", level: int = 2) -> None:
        self.heading(level, f"{number}&nbsp;&nbsp;Assumption checks (diagnostics)")
        self.para(
            "Reported for information; they never change a verdict. With millions of samples every "
            "normality test rejects real data, so the reading rests on skewness and excess kurtosis "
            "(0 for a normal, −1.2 for a uniform distribution).",
            "small",
            keep_with_next=True,  # an introduction, never left alone at the foot of a page
        )
        rows = []
        for r in self.trial.runs:
            d = r.diagnostics
            if d is None:
                rows.append([esc(r.name), "not computed", "—", "—", "—"])
                continue
            x = d.distributions[0] if d.distributions else None
            shape = (
                (
                    f"skewness {fmt(x.skewness, 3)}, excess kurtosis {fmt(x.excess_kurtosis, 3)}: "
                    f"{esc(x.reading)}"
                )
                if x is not None
                else "—"
            )
            st = esc(d.stationarity.reading) if d.stationarity is not None else "too few samples"
            rows.append([esc(r.name), shape, st, fmt(d.lag1_autocorrelation, 3), format_dof(d.effective_n)])
        self.grid_table(
            ["Run", "Differences x", "Stationarity", "ρ<sub>1</sub>", "ν<sub>eff</sub>"],
            rows,
            widths=[10, 38, 34, 9, 9],
            align="lllrr",
            min_rows=2,
        )

    def warnings(self, number: str = "5", level: int = 2) -> None:
        self.heading(level, f"{number}&nbsp;&nbsp;Warnings")
        items = list(self.trial.warnings)
        for r in self.trial.runs:
            rep = (r.source or {}).get("import")
            if isinstance(rep, dict):
                items += [f"{run_label(r.name)} (import): {w}" for w in rep.get("warnings") or []]
        if not items:
            self.para("None.")
            return
        for i, w in enumerate(items, start=1):
            self.para(f"{i}. {self.rich(w)}", space_after_mm=1.0)

    def reproducibility(self, number: str = "6", level: int = 2) -> None:
        self.heading(level, f"{number}&nbsp;&nbsp;Software and reproducibility")
        sw = self.trial.software or {}
        name, version = sw.get("name", "heading-gui"), sw.get("version", __version__)
        libs = _library_versions()
        project_path = getattr(self.project, "path", None)
        pname = Path(project_path).name if project_path else "TRIAL.hgtrial"
        pairs = [
            (
                "Software",
                f"{esc(name)} {esc(version)}"
                + (
                    f" (protocol written by heading-gui {esc(__version__)})" if version != __version__ else ""
                ),
            ),
            ("Libraries", esc(libs)),
            ("Settings SHA-256", f'<span class="mono">{self.s.digest()}</span>'),
            ("Trial project", esc(str(project_path)) if project_path else "— (not saved as a project)"),
            ("Reproduce with", f'<span class="mono">heading-gui analyze {esc(pname)}</span>'),
            ("Generated", esc(self.text.generated_utc)),
        ]
        self.kv_table(pairs, columns=1, label_pct=20)

    def signatures(self, number: str = "8") -> None:
        self.heading(2, f"{number}&nbsp;&nbsp;Signatures")
        t = self.text
        number = esc(t.protocol_number) if t.protocol_number else "(not assigned)"
        n = len(self.trial.runs)
        c = self.coverage
        analysed = f"{n} of {c.total} runs" if c.partial else f"{n} run{'s' if n != 1 else ''}"
        left = ""
        if c.left_out:
            left = f" ({len(c.left_out)} left out by the user: {esc(', '.join(k for k, _ in c.left_out))})"
        self.add(
            HtmlBlock(
                f"<p>Test protocol No. {number}: {analysed} analysed{left}; {self.signed_verdicts()}.</p>",
                keep_with_next=True,
                space_after_mm=1.0,
            )
        )
        roles = [("Performed by", t.operator), ("Checked by", t.checked_by), ("Approved by", t.approved_by)]

        def draw(ctx: Context, rect: QRectF) -> None:
            p = ctx.painter
            p.save()
            row_h = rect.height() / len(roles)
            f_label, f_name, f_small = ctx.font(ctx.base_pt, bold=True), ctx.font(ctx.base_pt), ctx.font(6.5)
            fm_small = QFontMetricsF(f_small, ctx.device)
            line = QPen(QColor("#000000"))
            line.setWidthF(ctx.mm(0.2))
            x_sig, x_date = rect.left() + rect.width() * 0.36, rect.left() + rect.width() * 0.74
            for i, (role, name) in enumerate(roles):
                top = rect.top() + i * row_h
                base = top + row_h * 0.62
                p.setPen(QColor("#000000"))
                p.setFont(f_label)
                p.drawText(QPointF(rect.left(), base - ctx.pt(ctx.base_pt * 1.25)), role)
                p.setFont(f_name)
                p.drawText(
                    QRectF(
                        rect.left(),
                        base - ctx.pt(ctx.base_pt * 1.1),
                        x_sig - rect.left() - ctx.mm(4),
                        ctx.pt(ctx.base_pt * 1.5),
                    ),
                    Qt.TextFlag.TextSingleLine,
                    name or "",
                )
                p.setPen(line)
                p.drawLine(QLineF(rect.left(), base + ctx.mm(1.0), x_sig - ctx.mm(6), base + ctx.mm(1.0)))
                p.drawLine(QLineF(x_sig, base, x_date - ctx.mm(6), base))
                p.drawLine(QLineF(x_date, base, rect.right(), base))
                p.setPen(QColor("#404040"))
                p.setFont(f_small)
                y_small = base + ctx.mm(1.0) + fm_small.ascent() + ctx.mm(0.6)
                p.drawText(QPointF(rect.left(), y_small), "name")
                p.drawText(QPointF(x_sig, y_small), "signature")
                p.drawText(QPointF(x_date, y_small), "date")
            p.restore()

        self.add(DrawBlock(39.0, draw))

    def signed_verdicts(self) -> str:
        """What the signatures sign, after the runs analysed."""
        return f"overall verdict {verdict_html(self.trial.verdict)}"

    def frame(self) -> Frame:
        t = self.text
        number = t.protocol_number or "(not assigned)"
        title = getattr(self.meta, "title", "") if self.meta is not None else ""
        sw = self.trial.software or {}
        return Frame(
            header_left=f"Test protocol No. {number}",
            header_sub=title or "Heading sensor intercomparison",
            header_right_sub=f"Issued {t.date_of_issue}" if t.date_of_issue else "",
            footer_left=(
                f"{sw.get('name', 'heading-gui')} {sw.get('version', __version__)} · settings SHA-256 "
                f"{self.s.digest()[:16]}… · overall verdict {self.trial.verdict.label}"
                + (
                    f" ({self.coverage.analysed} of {self.coverage.total} runs)"
                    if self.coverage.partial
                    else ""
                )
            ),
            footer_right=f"Protocol No. {number}",
        )


def _interval_step(step: str) -> str:
    """ "excluded 21 samples in 100–110 s" as "100–110 s (21 samples)"."""
    m = re.fullmatch(r"excluded ([\d\u202f]+) samples in (.+) s", step)
    return f"{esc(m.group(2))} s ({m.group(1)} samples)" if m else esc(step)


def _count(v: Any) -> str:
    """A count from an import report (a JSON value): grouped digits if it is an integer."""
    return group_digits(v) if isinstance(v, int) and not isinstance(v, bool) else esc(v)


def _file_details(imp: dict[str, Any] | None) -> str:
    """Format, lines and size of one input, from the loader's import report."""
    if not imp:
        return ""
    parts = []
    if imp.get("format"):
        parts.append(esc(imp["format"]))
    if imp.get("lines_read") is not None:
        parts.append(f"{_count(imp['lines_read'])} lines read, {_count(imp.get('lines_used', '—'))} used")
    if imp.get("size_bytes") is not None:
        parts.append(f"{_count(imp['size_bytes'])} bytes")
    return ", ".join(parts)


def _duration(seconds: float) -> str:
    if seconds >= 3600:
        h = int(seconds // 3600)
        return f"{h} h {round((seconds - 3600 * h) / 60):02d} min"
    if seconds >= 60:
        return f"{seconds / 60:.1f} min"
    return f"{seconds:.1f} s"


def _library_versions() -> str:
    import numpy
    import pyqtgraph
    import scipy
    from PySide6 import __version__ as pyside_version
    from PySide6.QtCore import qVersion

    return (
        f"Python {platform.python_version()}, Qt {qVersion()}, PySide6 {pyside_version}, "
        f"numpy {numpy.__version__}, scipy {scipy.__version__}, pyqtgraph {pyqtgraph.__version__}"
    )
