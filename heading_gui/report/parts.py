"""The protocol of a trial with several sensors under test (issues 12, 26): its sections in a fixed
order, each built by a method of its own (a new section hooks in as one more call in ``build``):

    1      summary          the trial, one verdict box per sensor under test, the overview figure
    2      method           the common method and settings; 2.1 software and reproducibility
    3, 4…  sensor_part      per sensor under test (its type, serial number, norm, runs, worst case
                            and verdict of its own, never pooled with another sensor's):
             .1 sensor_results   each run's data and tables, all runs, the worst case, the
                                 assumption checks and the sensor's warnings
             .2 sensor_figures   each run's figure
             .3 sensor_risk      each run's decision risk and operating characteristic, the worst
                                 case's risk
    next   hat_section      the N-cornered hat, when it was computed
    last   signatures

It reuses ``content.Builder``'s sections: each part points the builder at that sensor's
``TrialResult`` and at the project's runs of that sensor.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from ..analysis.results import Verdict
from ..analysis.units import group_digits
from .content import Builder, esc, fmt, verdict_html
from .layout import Block, Frame
from .protocol import Coverage, run_coverage


@dataclass
class _ProjectView:
    """The project as one sensor's part sees it: its runs only (for the coverage check)."""

    base: Any
    runs: list[Any]

    def __getattr__(self, name: str) -> Any:
        return getattr(self.base, name)


@dataclass(frozen=True)
class _Overall:
    """What the common sections ask of "the trial": all sensors' runs, the worst verdict."""

    settings: Any
    runs: tuple[Any, ...]
    warnings: tuple[str, ...]
    software: dict[str, str]
    verdict: Verdict
    pooled_mean: float = 0.0


def needs_parts(analysis: Any) -> bool:
    """A TrialAnalysis with several sensors under test or a hat: the protocol in parts."""
    return hasattr(analysis, "sensors") and (len(analysis.sensors) > 1 or analysis.hat is not None)


class PartsBuilder(Builder):
    def __init__(self, ctx: Any, analysis: Any, project: Any, text: Any, renderer: Any) -> None:
        self.analysis = analysis
        overall = _Overall(
            settings=analysis.settings,
            runs=analysis.runs,
            warnings=analysis.trial_warnings,
            software=analysis.software,
            verdict=analysis.verdict,
        )
        super().__init__(ctx, overall, project, text, renderer)  # type: ignore[arg-type]
        self.overall = overall
        self.overall_coverage = self.coverage

    # the TS rows of page 1 list every sensor under test; the RS row the trial's RS
    def m(self, attr: str) -> str:
        tested = [s.sensor for s in self.analysis.sensors]
        rs = next((s for s in getattr(self.project, "sensors", []) or [] if s.role == "RS"), None)
        if attr == "ts_type":
            return "; ".join(f"<b>{esc(s.name)}</b>: {esc(s.type or '—')}" for s in tested)
        if attr == "ts_serial":
            return "; ".join(f"<b>{esc(s.name)}</b>: {esc(s.serial or '—')}" for s in tested)
        if attr == "rs_type" and rs is not None and rs.type:
            return f"<b>{esc(rs.name)}</b>: {esc(rs.type)}"
        if attr == "rs_serial" and rs is not None and rs.serial:
            return esc(rs.serial)
        return super().m(attr)

    def _point_at(self, sensor_result: Any, no: int = 0) -> None:
        self.trial = sensor_result.result
        if no:
            self.checks_ref = self.results_ref = self.runs_ref = f"section {no}"
        self.s = sensor_result.result.settings
        names = {r.name for r in sensor_result.result.runs}
        entries = [e for e in getattr(self.project, "runs", None) or [] if e.name in names]
        self.coverage = (
            run_coverage(self.trial, _ProjectView(self.project, entries))
            if entries
            else Coverage(len(names), len(names))
        )

    def _restore(self) -> None:
        self.trial = self.overall  # type: ignore[assignment]
        self.s = self.overall.settings
        self.coverage = self.overall_coverage

    def build(self) -> list[Block]:
        self.summary()
        self._point_at(self.analysis.sensors[0])
        self.checks_ref = "in each sensor's results"
        self.method()  # common: the norms of each sensor are in its part
        self.reproducibility("2.1", level=3)
        no = 3
        for i, part in enumerate(self.analysis.sensors):
            self._point_at(part, no)
            self.sensor_part(no, i, part)
            no += 1
        self._restore()
        if self.analysis.hat is not None:
            self.hat_section(str(no))
            no += 1
        self.signatures(str(no))
        return self.blocks

    def section_of(self, i: int) -> int:
        """The number of the section of the i-th sensor under test."""
        return 3 + i

    def summary(self) -> None:
        """Page 1: the trial, then one verdict box per sensor under test, then the overview."""
        self.title("1&nbsp;&nbsp;Summary")  # the trial and its remarks; the sensors' boxes below
        self.para(
            "<b>Verdicts per sensor under test</b>, each against the RS over its own runs; a verdict is "
            "never pooled over two sensors.",
            keep_with_next=True,
            space_after_mm=1.0,
        )
        for i, part in enumerate(self.analysis.sensors):
            self._point_at(part, self.section_of(i))
            self.verdict_box(f"{esc(part.sensor.name)}: overall verdict", space_after_mm=1.5)
        self._restore()
        self.overview_figure([(s.sensor.name, s.result) for s in self.analysis.sensors])

    def verdict_box(self, title: str = "Overall verdict", space_after_mm: float = 3.0) -> None:
        if self.trial is self.overall:  # title()'s box: the sensors' boxes follow in summary()
            return
        super().verdict_box(title, space_after_mm)

    def sensor_part(self, no: int, i: int, part: Any) -> None:
        """Section `no`: one sensor under test, its results, figures and risk."""
        sensor, result = part.sensor, part.result
        e = result.settings.effective()
        self.heading(
            2,
            f"{no}&nbsp;&nbsp;Sensor under test {esc(sensor.name)} — {verdict_html(result.verdict)}",
            new_page=True,
        )
        self.kv_table(
            [
                ("Sensor", esc(sensor.name)),
                ("Type", esc(sensor.type or "—")),
                ("Serial No.", esc(sensor.serial or "—")),
                ("Channel", esc(sensor.column)),
                (f"Norm {self.S_MAX}", self.q(e.sigma_max) + ("" if sensor.norm is None else " (its own)")),
                ("Runs", esc(", ".join(r.name for r in result.runs))),
            ],
            columns=2,
            label_pct=14,
        )
        self.para(
            f"<b>Verdict of {esc(sensor.name)}: {verdict_html(result.verdict)}</b> — "
            f"{self.rich(strip_reason(result))} (the worst of its runs; its decision risk in "
            f"{no}.3).",
            space_after_mm=2.5,
        )
        self.sensor_results(no, part)
        self.sensor_figures(no, part)
        self.sensor_risk(no, part)

    def sensor_results(self, no: int, part: Any) -> None:
        self.heading(3, f"{no}.1&nbsp;&nbsp;Results of {esc(part.sensor.name)}")
        for k, run in enumerate(part.result.runs, start=1):
            self.run_results(f"{no}.1.{k}", run, level=4, new_page=False)
        self.trial_results(
            f"{no}.1.{len(part.result.runs) + 1}", level=4, new_page=False, box=False, risk=False
        )
        k = len(part.result.runs) + 2
        self.diagnostics(f"{no}.1.{k}", level=4)
        self.warnings(f"{no}.1.{k + 1}", level=4)

    def sensor_figures(self, no: int, part: Any) -> None:
        self.heading(3, f"{no}.2&nbsp;&nbsp;Figures of {esc(part.sensor.name)}")
        for run in part.result.runs:
            self.run_figures(run)

    def sensor_risk(self, no: int, part: Any) -> None:
        self.heading(3, f"{no}.3&nbsp;&nbsp;Decision rule and risk of {esc(part.sensor.name)}")
        for k, run in enumerate(part.result.runs, start=1):
            self.risk_section(k, run, f"{no}.3.{k}")
        self.heading(4, f"{no}.3.{len(part.result.runs) + 1}&nbsp;&nbsp;The worst case")
        self.trial_risk()

    def signed_verdicts(self) -> str:
        return "verdicts " + ", ".join(
            f"{esc(s.sensor.name)} {verdict_html(s.result.verdict)}" for s in self.analysis.sensors
        )

    def frame(self) -> Frame:
        f = super().frame()
        # a verdict per sensor: one "overall verdict" would pool them
        head, _, _ = f.footer_left.partition(" · overall verdict")
        verdicts = ", ".join(f"{s.sensor.name} {s.result.verdict.label}" for s in self.analysis.sensors)
        return replace(f, footer_left=f"{head} · verdicts {verdicts}")

    def hat_section(self, number: str = "") -> None:
        hat = self.analysis.hat
        self.heading(
            2,
            f"{number}&nbsp;&nbsp;Error σ of each sensor without a perfect reference (N-cornered hat)",
            new_page=False,  # after the last sensor's risk: it fills that page
        )
        rejected = bool(getattr(hat, "independence_rejected", False))
        if rejected:
            intervals = (
                "<b>independence of the errors is rejected</b> (a raw estimate significantly below zero), so "
                "every estimate is biased and <b>no intervals are given</b>"
            )
        else:
            intervals = (
                f"the intervals are at P = {num_p(hat.p)}, by a {esc(getattr(hat, 'interval_method', ''))}, "
                "studentized by each estimate's standard error from Bartlett's covariance of the pair "
                "variances (they keep their coverage when one sensor is much better than the others)"
            )
        self.para(
            f"Method: {esc(hat.method)} over {group_digits(hat.n)} common epoch{'s' if hat.n != 1 else ''} "
            "of all the sensors (the slowest "
            "sensor's epochs, the others interpolated; each run's window about its own mean). For "
            "uncorrelated errors the pairwise difference variances s<sub>ab</sub>² = σ<sub>a</sub>² + "
            "σ<sub>b</sub>² give each σ² (Grubbs: σ<sub>a</sub>² = (s<sub>ab</sub>² + s<sub>ac</sub>² − "
            "s<sub>bc</sub>²)/2). A negative raw estimate within 2 standard errors (SE) of zero is "
            "sampling noise and is reported as 0; one further below rejects the independence the hat "
            f"assumes. Here {intervals}. Reported for information: the verdicts above do not use these "
            "estimates."
        )
        rows = []
        for s in hat.sensors:
            raw = fmt(s.raw_variance, 4)
            if s.negative:
                raw += " (significant)" if s.negative_significant else " (noise)"
            rows.append(
                [
                    esc(s.name),
                    self.q(s.sigma),
                    "withheld" if s.ci is None else f"[{fmt(s.ci[0], 4)}, {fmt(s.ci[1], 4)}]",
                    raw,
                    f"{s.z:.1f}".replace("-", "−"),
                ]
            )
        self.grid_table(
            ["Sensor", "σ estimate", f"interval ({esc(self.u)})", f"raw σ² ({esc(self.u2)})", "raw σ² / SE"],
            rows,
            widths=[18, 18, 26, 26, 12],
            align="lrrrr",
        )
        self.grid_table(
            ["Pair", "n", f"difference variance ({esc(self.u2)})"],
            [[f"{esc(q.a)} − {esc(q.b)}", group_digits(q.n), fmt(q.variance, 6)] for q in hat.pairs],
            widths=[40, 20, 40],
            align="lrr",
        )
        check = hat.assumption_c
        if check:
            ok = check.get("ok")
            head = f"<b>Assumption (c)</b> (σ<sub>ref</sub> ≈ {self.S_REF_MAX}): "
            if check.get("reason"):
                # one sentence, one state: a biased σ̂ is not compared with the norm at all
                self.para(
                    head + f"cannot be checked by the hat — {self.rich(check['reason'])} "
                    f"({self.SIGMA_HAT} of {esc(check['sensor'])} = {self.q(check['sigma'])})."
                )
            else:
                state = "holds" if ok else ("is in doubt" if ok is False else "not checked")
                self.para(
                    head + f"{state} — the RS {esc(check['sensor'])} is estimated at σ = "
                    f"{self.q(check['sigma'])} against {self.S_REF_MAX} = "
                    f"{self.q(check.get('sigma_ref_max'))}."
                )
        limits = getattr(hat, "limitations", ())
        if limits:
            self.para("<b>What the hat cannot know</b>")
            for t in limits:
                self.para(f"• {self.rich(t)}", "small", space_after_mm=1.0)
        for w in hat.warnings:
            self.para(f"• {self.rich(w)}", "small", space_after_mm=1.0)


def strip_reason(result: Any) -> str:
    """The worst case's reason without its leading verdict."""
    from .content import strip_verdict

    return strip_verdict(result.worst.reason, result.worst.verdict)


def num_p(p: float) -> str:
    return f"{p:g}"


__all__ = ["PartsBuilder", "needs_parts"]
