"""Command line: `heading-gui` opens the window; `analyze`, `report` and `demo-data` run headless
on the same analysis, io and report code."""

from __future__ import annotations

import argparse
import io
import json
import os
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ._version import __version__
from .messages import one_line

EXIT_BAD_INPUT = 2
SUBCOMMANDS = ("analyze", "demo-data", "report", "plan")


class CliError(Exception):
    """Bad input: printed as one clear line on stderr, exit status 2."""


#: As the project file's one-line fields and remarks (io.project.MAX_LINE_CHARS, MAX_REMARKS_CHARS;
#: not imported: --help stays light).
MAX_LINE_CHARS = 200
MAX_REMARKS_CHARS = 10_000


def minus_signs(text: str) -> str:
    """Text for people with U+2212 in its negative numbers (analysis.units; imported when used:
    --help stays light)."""
    from .analysis.units import minus_signs as to_minus

    return to_minus(text)


def _line_text(text: str) -> str:
    """A one-line protocol field: the project's length limit, so the protocol's layout stays quick."""
    if len(text) > MAX_LINE_CHARS:
        raise argparse.ArgumentTypeError(f"{len(text)} characters; at most {MAX_LINE_CHARS} are allowed")
    return text


def _remarks_text(text: str) -> str:
    if len(text) > MAX_REMARKS_CHARS:
        raise argparse.ArgumentTypeError(f"{len(text)} characters; at most {MAX_REMARKS_CHARS} are allowed")
    return text


def _issue_date(text: str) -> str:
    """The date of issue as the protocol dialog takes it: a calendar date YYYY-MM-DD."""
    from datetime import date

    t = text.strip()
    try:
        if not re.fullmatch(r"\d{4}-\d{2}-\d{2}", t):
            raise ValueError
        return date.fromisoformat(t).isoformat()
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a date as YYYY-MM-DD (e.g. 2024-05-02)") from None


def _add_settings_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group(
        "norms and settings (the norms in --units; without it, in a project's own unit, else deg)"
    )
    g.add_argument("--sigma-max", type=float, help="TS norm σ_max")
    g.add_argument("--sigma-ref-max", type=float, help="RS norm σ_ref,max")
    g.add_argument("--sigma-ref", type=float, help="known σ_ref of the RS (default: σ_ref,max)")
    g.add_argument("--m", type=float, help="dead-zone coefficient M in (0, 1] (default 1.0)")
    g.add_argument("--p", type=float, help="confidence probability P in (0, 1) (default 0.997)")
    g.add_argument("--ts-model", choices=("normal", "uniform"))
    g.add_argument("--rs-model", choices=("normal", "uniform"))
    g.add_argument("--variant", type=str.upper, choices=("A", "B", "C"))
    g.add_argument("--units", choices=("deg", "arcmin", "arcsec", "mrad"))
    g.add_argument("--trim-start", type=float, metavar="SECONDS", help="stabilization time dropped per run")
    g.add_argument("--detrend", choices=("none", "poly1", "poly2", "poly3", "exp"))
    g.add_argument("--latitude", type=float, metavar="DEG", help="trial latitude (for --secant-norms)")
    g.add_argument(
        "--secant-norms", action="store_true", default=None, help="σ_max is X in a norm X·sec(latitude)"
    )
    g.add_argument(
        "--imo-a424",
        action="store_true",
        default=None,
        help="also judge IMO A.424(XI) 4.1.2–4.1.3 (gyrocompass settle point error, RMS, repeatability; "
        "needs --latitude and runs of 3 h after the trim)",
    )
    g.add_argument("--no-diagnostics", action="store_true", help="skip the assumption checks (step 9)")
    g.add_argument("--no-risk", action="store_true", help="skip the decision risk of each verdict")
    g.add_argument(
        "--decision-rule",
        choices=("paper", "risk-guarded"),
        help="paper (default): the paper's verdicts; risk-guarded: GOOD/BAD only when their risk is at "
        "most --risk-limit",
    )
    g.add_argument(
        "--risk-limit",
        type=float,
        metavar="R",
        help="acceptable decision risk in (0, 0.5] (default 0.05): the risk-guarded rule and the "
        "uncertain-verdict warnings compare a verdict's risk with it",
    )


def _add_input_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("input")
    g.add_argument(
        "--run",
        action="append",
        nargs="+",
        metavar="FILE",
        default=[],
        help="one run made of several files (one log per sensor, or a split log); repeatable",
    )
    g.add_argument("--time", metavar="NAME", help="time column")
    g.add_argument(
        "--ts",
        metavar="NAME[,NAME...]",
        help="TS column(s) or NMEA channel(s) (e.g. HEHDT, or HEHDT,GPHDT: each judged against the RS)",
    )
    g.add_argument("--rs", metavar="NAME", help="RS column or NMEA channel (e.g. INHDT)")
    g.add_argument(
        "--aux", metavar="NAME[,NAME...]", help="other heading channels, neither TS nor RS (for --hat)"
    )
    g.add_argument(
        "--split",
        metavar="gaps=S|every=S|course=DEG",
        help="cut each run file into runs: at gaps longer than S seconds, every S seconds from the first "
        "common sample, or on steady courses (course changes above DEG degrees)",
    )
    g.add_argument(
        "--windows",
        metavar="START-END[,...]",
        help="runs as windows of each run file, START <= t < END, in seconds from the first common "
        "sample or as ISO 8601 times (START/END also accepted)",
    )
    g.add_argument(
        "--hat",
        action="store_true",
        help="estimate each sensor's error σ by the N-cornered hat (needs three or more sensors)",
    )
    g.add_argument("--sheet", help="Excel sheet name or number")
    g.add_argument("--encoding", help="text encoding (default: detected)")
    g.add_argument(
        "--align-lag",
        action="store_true",
        default=None,
        help="apply the estimated TS-RS time offset (default: report it only)",
    )
    g.add_argument(
        "--pairing",
        choices=("interpolate", "nearest"),
        help="how TS and RS samples are paired when their time stamps differ: interpolate the other "
        "sensor linearly onto the kept epochs (default), or take its nearest sample within half a "
        "period (for stamps that are jittered copies of common epochs)",
    )
    g.add_argument("--verbose", action="store_true", help="print the import report")


def build_parser() -> dict[str, argparse.ArgumentParser]:
    analyze = argparse.ArgumentParser(
        prog="heading-gui analyze",
        description="Decide GOOD / UNDECIDED / BAD for each run and the worst case over the trial.",
    )
    analyze.add_argument(
        "inputs",
        nargs="*",
        metavar="RUN_FILE",
        help="run files (one run each) or one trial project (.hgtrial)",
    )
    _add_input_options(analyze)
    _add_settings_options(analyze)
    analyze.add_argument("--json", metavar="PATH|-", help="write the results as JSON ('-' for stdout)")
    analyze.add_argument(
        "--table",
        metavar="PATH",
        help="write the results table as .csv or .xlsx (by the suffix), with the norms and settings used",
    )

    demo = argparse.ArgumentParser(prog="heading-gui demo-data", description="Write the demo trial.")
    demo.add_argument("outdir", help="folder to write the demo runs into")
    demo.add_argument(
        "--force",
        action="store_true",
        help="replace the demo's files in a folder that holds some of them already (refused without)",
    )

    report = argparse.ArgumentParser(prog="heading-gui report", description="Write the test protocol (PDF).")
    report.add_argument("project", help="trial project (.hgtrial)")
    report.add_argument("-o", "--output", required=True, help="PDF file to write")
    report.add_argument("--protocol-number", type=_line_text)
    report.add_argument("--operator", type=_line_text, help="performed by (default: the trial's operator)")
    # The other fields of the window's protocol dialog (report.protocol.ProtocolInfo).
    report.add_argument("--organisation", type=_line_text, help="default: the trial's organisation")
    report.add_argument("--checked-by", type=_line_text, help="name for the signature line")
    report.add_argument("--approved-by", type=_line_text, help="name for the signature line")
    report.add_argument(
        "--date",
        dest="date_of_issue",
        type=_issue_date,
        metavar="YYYY-MM-DD",
        help="date of issue (default: today)",
    )
    report.add_argument(
        "--remarks", type=_remarks_text, help="protocol remarks, printed under the title block"
    )
    report.add_argument(
        "--conditions",
        type=_line_text,
        help='trial conditions, e.g. "sea state 3, 12 kn" (default: the trial\'s)',
    )
    report.add_argument(
        "--sigma-ref-basis",
        type=_line_text,
        metavar="TEXT",
        help='the basis of σ_ref, e.g. "calibration certificate No. …" (default: the trial\'s)',
    )
    report.add_argument("--page-size", choices=("A4", "Letter"), default="A4")
    report.add_argument(
        "--imo-a424",
        action="store_true",
        default=None,
        help="add the IMO A.424(XI) conformity section (over the project's setting; needs a latitude)",
    )
    report.add_argument("--latitude", type=float, metavar="DEG", help="trial latitude (over the project's)")

    gui = argparse.ArgumentParser(
        prog="heading-gui",
        description="Intercomparison of inertial heading sensors: open the window, or run a sub-command "
        f"({', '.join(SUBCOMMANDS)}; see `heading-gui SUBCOMMAND --help`).",
    )
    gui.add_argument("--version", action="version", version=f"heading-gui {__version__}")
    gui.add_argument("--demo", action="store_true", help="open the built-in demo trial")
    gui.add_argument("files", nargs="*", help="a trial project (.hgtrial) or run files to open")
    return {"analyze": analyze, "demo-data": demo, "report": report, "plan": _plan_parser(), "gui": gui}


class _OneLineParser(argparse.ArgumentParser):
    """Usage errors as one line on stderr, exit status 2."""

    def error(self, message: str) -> Any:
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def _plan_parser() -> argparse.ArgumentParser:
    p = _OneLineParser(
        prog="heading-gui plan",
        description="The shortest run for which criterion (5) judges a TS at ratio-good·σ_max GOOD and one "
        "at ratio-bad·σ_max BAD, each with probability ≥ 1 − risk; the probabilities reported are the full "
        "verdict's, criteria (5) and (6), by Monte Carlo at that length (with their SE).",
    )
    p.add_argument("--sigma-max", type=float, required=True, help="TS norm σ_max")
    p.add_argument("--sigma-ref-max", type=float, required=True, help="RS norm σ_ref,max")
    p.add_argument("--sigma-ref", type=float, help="known σ_ref of the RS (default: σ_ref,max)")
    p.add_argument("--m", type=float, default=1.0, help="dead-zone coefficient M (default 1.0)")
    p.add_argument("--p", type=float, default=0.997, help="confidence probability P (default 0.997)")
    p.add_argument("--units", choices=("deg", "arcmin", "arcsec", "mrad"), default="deg")
    p.add_argument("--rate", type=float, required=True, metavar="HZ", help="sample rate of the planned runs")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument(
        "--correlation-time", type=float, metavar="SECONDS", help="AR(1) error time constant τ (0: white)"
    )
    src.add_argument(
        "--from",
        dest="from_path",
        metavar="RUN_FILE/TRIAL",
        help="measure the autocorrelation of a run file, or of a trial project's most correlated run",
    )
    p.add_argument("--ratio-good", type=float, default=0.8, help="σ_TS/σ_max to be judged GOOD (default 0.8)")
    p.add_argument("--ratio-bad", type=float, default=1.2, help="σ_TS/σ_max to be judged BAD (default 1.2)")
    p.add_argument(
        "--risk", type=float, default=0.05, help="allowed probability of missing each (default 0.05)"
    )
    p.add_argument("--json", metavar="PATH|-", help="write the plan as JSON ('-' for stdout)")
    return p


SETTING_OPTIONS = {
    "sigma_max": "sigma_max",
    "sigma_ref_max": "sigma_ref_max",
    "sigma_ref": "sigma_ref",
    "m": "m",
    "p": "p",
    "ts_model": "ts_model",
    "rs_model": "rs_model",
    "variant": "variant",
    "units": "units",
    "trim_start": "trim_start",
    "detrend": "detrend",
    "latitude": "latitude",
    "secant_norms": "secant_norms",
    "risk_limit": "risk_limit",
    "imo_a424": "imo_a424",
}


def settings_from_args(args: argparse.Namespace, base: Any = None) -> Any:
    """Settings from the options, over a project's settings (base) when there is one.

    The ranges are Settings' own (the window and the project file share them); an error names the
    option to fix: `--sigma-max 1e300` and `--p 0.9999999999999999` are one line on stderr.
    """
    from .analysis.settings import Norms, Settings, SettingsError

    given = {k: getattr(args, a) for a, k in SETTING_OPTIONS.items() if getattr(args, a) is not None}
    if args.no_diagnostics:
        given["diagnostics"] = False
    if getattr(args, "no_risk", False):
        given["risk"] = False
    if getattr(args, "decision_rule", None):
        given["decision_rule"] = args.decision_rule
    if given.get("imo_a424") and "latitude" not in given and (base is None or base.latitude is None):
        # the trial's latitude (its metadata, as the window shows it) when the settings have none
        meta = getattr(getattr(args, "_project", None), "meta", None)
        if getattr(meta, "latitude", None) is not None:
            given["latitude"] = meta.latitude
    missing = [o for o in ("sigma_max", "sigma_ref_max") if o not in given]
    if base is None and missing:
        raise CliError("missing norm(s): " + ", ".join("--" + m.replace("_", "-") for m in missing))
    if base is not None and given.get("units", base.units) != base.units:
        # The project's norms in the unit asked for (0.1° as 6′), as the window converts them; the
        # norms given with it (--sigma-max 6 --units arcmin: 6′) then replace them in that unit.
        try:
            base = base.in_units(given["units"])
        except SettingsError as e:
            raise CliError(f"--units {given['units']}: the project's {e.field}: {e.problem}") from None
    try:
        if base is not None:
            return base.with_changes(**given)
        norms = Norms(given.pop("sigma_max"), given.pop("sigma_ref_max"), given.pop("sigma_ref", None))
        return Settings(norms=norms, **given)
    except SettingsError as e:
        option = "--" + e.field.replace("_", "-") if e.field in SETTING_OPTIONS else e.field
        raise CliError(f"{option}: {e.problem}") from None


def _load_runs(args: argparse.Namespace) -> tuple[list[Any], Any, list[dict[str, str]]]:
    """The runs to analyse, the project's settings if a project was given, and the project's runs the
    user left out ({"name", "reason"}: the verdict does not cover them, and the JSON says so)."""
    from .io.model import HeadingImportError
    from .io.pairing import load_run

    inputs = [Path(p) for p in args.inputs]
    projects = [p for p in inputs if p.suffix.lower() == ".hgtrial"]
    base_settings = None
    runs: list[Any] = []
    opts = {
        "ts": args.ts,
        "rs": args.rs,
        "time": args.time,
        "sheet": args.sheet,
        "encoding": args.encoding,
        "align_lag": bool(args.align_lag),
        "pairing": args.pairing,
    }
    if projects:
        if len(projects) > 1 or len(inputs) > 1 or args.run:
            raise CliError("give either one trial project or run files, not both")
        from .io.project import ProjectError, load_project

        project = load_project(projects[0])
        tested = [s.name for s in project.sensors if s.role == "TS"]
        _check_outputs(args, [*inputs, *_project_inputs(project)], tested)  # before its runs are read
        base_settings = project.settings
        where = projects[0]
        if base_settings is None and (args.sigma_max is None or args.sigma_ref_max is None):
            raise CliError(
                f"{where}: the project has no settings (norms): give --sigma-max and --sigma-ref-max"
            )
        overrides = {k: v for k, v in opts.items() if v not in (None, False)}
        for i, entry in enumerate(project.runs, start=1):
            if not entry.include:
                continue
            run_where = f"{where}: runs[{i}] ({entry.name})"
            try:
                run = project.load_run(entry, **overrides).run
                if entry.sensor:
                    run.source["sensor_name"] = entry.sensor
                runs.append(run)
            except ProjectError:
                raise
            except HeadingImportError as e:
                # The data file's own message, with the project and the run it was imported for.
                raise CliError(f"{run_where}: {e}") from None
            except OSError as e:
                raise CliError(f"{run_where}: {e.filename or ''}: {e.strerror or e}") from None
        if not runs:
            raise CliError(f"{where}: runs: no run is included in the trial")
        left_out = [{"name": e.name, "reason": e.left_out_reason} for e in project.runs if not e.include]
        args._sensors = list(project.sensors)
        args._project = project
        return runs, base_settings, left_out
    groups = [[p] for p in inputs] + [[Path(f) for f in group] for group in args.run]
    if not groups:
        raise CliError("no run files given")
    for group in groups:
        loaded = load_run(group, **{k: v for k, v in opts.items() if v is not None})
        if args.verbose:
            print(format_import_report(loaded.report), file=sys.stderr)
        runs.append(loaded.run)
    names = [r.name for r in runs]
    if len(set(names)) != len(names):
        # Same file stems in different folders: number them so every run stays identifiable.
        from dataclasses import replace

        runs = [replace(r, name=f"{i + 1}:{r.name}") for i, r in enumerate(runs)]
    return runs, base_settings, []


def _count(v: Any) -> str:
    """A count from a report (a JSON value) for people: grouped digits when it is an integer."""
    if isinstance(v, int) and not isinstance(v, bool):
        from .analysis.units import group_digits

        return group_digits(v)
    return str(v)


def format_import_report(report: dict[str, Any]) -> str:
    lines = [f"import report: {', '.join(str(f.get('path', f)) for f in report.get('files', []))}"]
    for key in ("lines_read", "lines_used"):
        if key in report:
            lines.append(f"  {key.replace('_', ' ')}: {_count(report[key])}")
    for ch in report.get("channels", []):
        rate = ch.get("rate_hz")
        rate_s = f"{rate:.3g} Hz" if rate else "rate n/a"
        count = ch.get("count")
        noun = "sample" if count == 1 else "samples"
        lines.append(f"  channel {ch.get('name')}: {_count(count)} {noun}, {rate_s}")
    for kind, info in (report.get("rejected") or {}).items():
        first = _line_refs(info.get("first_lines", []))
        more = ", ..." if len(info.get("first_lines", [])) < (info.get("count") or 0) else ""
        lines.append(
            f"  dropped {_count(info.get('count'))}: {kind}" + (f" ({first}{more})" if first else "")
        )
    gaps = report.get("gaps", [])
    for g in gaps[:10]:
        lines.append(f"  gap: {_gap_text(g)}")
    if len(gaps) > 10:
        lines.append(f"  ... and {_count(len(gaps) - 10)} more gap{'s' if len(gaps) - 10 != 1 else ''}")
    if "lag" in report:
        lines.append(f"  estimated lag: {_lag_text(report['lag'])}")
    for w in report.get("warnings", []):
        lines.append(f"  warning: {w}")
    return "\n".join(lines)


def _line_refs(refs: list[Any]) -> str:
    """'file a.csv line 3, 7; file b.log line 2' from the report's [{"file", "line"}, ...]."""
    by_file: dict[str, list[str]] = {}
    for ref in refs:
        if isinstance(ref, dict):
            by_file.setdefault(Path(str(ref.get("file", ""))).name, []).append(str(ref.get("line", "?")))
        else:
            by_file.setdefault("", []).append(str(ref))
    parts = []
    for name, nums in by_file.items():
        word = "line" if len(nums) == 1 else "lines"
        parts.append((f"{name} " if name else "") + f"{word} {', '.join(nums)}")
    return "; ".join(parts)


def _gap_text(gap: Any) -> str:
    if not isinstance(gap, dict):
        return str(gap)
    from .analysis.method import fmt

    who = f"{gap['sensor']}: " if gap.get("sensor") else ""
    try:
        return (
            f"{who}{fmt(float(gap['duration_s']), 3)} s without data, from {fmt(float(gap['start_s']), 6)} s "
            f"to {fmt(float(gap['end_s']), 6)} s after the first common sample"
        )
    except (KeyError, TypeError, ValueError):
        return who + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in gap.items() if k != "sensor")


def _lag_text(lag: Any) -> str:
    if not isinstance(lag, dict):
        return str(lag)
    from .analysis.method import fmt

    def num(key: str, digits: int = 4) -> str:
        v = lag.get(key)
        return fmt(float(v), digits) if isinstance(v, (int, float)) and not isinstance(v, bool) else "n/a"

    if lag.get("observable") and lag.get("lag_s") is not None:
        lag_s = float(lag["lag_s"])
        side = "behind" if lag_s >= 0 else "ahead of"
        text = (
            f"TS {fmt(abs(lag_s), 4)} s {side} the RS (std of the differences {num('std_at_lag')} "
            "at that lag, "
            f"{num('std_at_zero')} at none; heading-rate correlation {num('correlation', 3)}"
        )
        if lag.get("window_s") is not None:
            text += f", searched within ±{num('window_s', 3)} s"
        text += ")"
    else:
        text = "not observable"
    if lag.get("note"):
        text += f": {lag['note']}"
    return text


def format_details(result: Any) -> str:
    """`analyze --verbose`: each run's assumption checks and decision risk in full, as plain lines."""
    from .analysis.method import fmt, run_label
    from .analysis.risk import bound_words, percent
    from .analysis.units import format_dof, group_digits, with_unit

    unit = result.settings.units

    def dof(v: float) -> str:
        return format_dof(v)

    def wu(v: float, digits: int = 4) -> str:
        return with_unit(fmt(v, digits), unit)

    def wu2(v: float, digits: int = 4) -> str:
        return with_unit(fmt(v, digits), unit, power=2)

    out: list[str] = []
    for r in result.runs:
        out.append(f"{run_label(r.name)}: {r.verdict.label}, n = {group_digits(r.n)}")
        d = r.diagnostics
        if d is not None:
            out.append(
                f"  lag-1 autocorrelation {fmt(d.lag1_autocorrelation, 3)}; effective degrees of freedom of "
                f"D̃x {dof(d.effective_n)}; moving-average window {d.moving_average_window} samples"
            )
            for c in d.distributions:
                out.append(
                    f"  distribution of {c.name} (n = {group_digits(c.n)}): skewness "
                    f"{fmt(c.skewness, 3)}, excess kurtosis "
                    f"{fmt(c.excess_kurtosis, 3)}, {c.test} statistic {fmt(c.statistic, 4)}, "
                    f"p = {fmt(c.p_value, 3)}: {c.reading}"
                )
            st = d.stationarity
            if st is not None:
                out.append(f"  stationarity over {st.segments} segments: {st.reading}")
        k = r.risk
        if k is not None:
            lo, hi = k.variance_ci
            c6 = k.count6
            out += [
                f"  decision risk: ν_eff = {dof(k.nu_eff)} (autocorrelation summed to lag {k.acf_lags}"
                + ("" if k.acf_converged else ", not died out within the run")
                + ")",
                f"  D_x within [{wu2(lo)}, {wu2(hi)}] at P = {k.p:g}; "
                f"σ_TS ≤ {wu(k.sigma_ts_upper)} (one-sided) "
                + bound_words(k.sigma_ref_bound, k.sigma_ref_known, unit),
                f"  P(D_x above the GOOD limit {wu2(k.limit_good)}) = {percent(k.p_above_good_limit)}; "
                f"P(D_x within the BAD limit {wu2(k.limit_bad)}) = {percent(k.p_below_bad_limit)}; "
                f"verdict risk {'none' if k.verdict_risk is None else percent(k.verdict_risk)}",
                f"  criterion (6) at σ_TS = σ_max: n+ ≈ {fmt(c6.n_plus_expected, 4)}, n++ ≈ "
                f"{fmt(c6.n_plus_plus_expected, 4)} ± {fmt(c6.n_plus_plus_sd, 3)}, "
                f"P(n++ above the allowed) = {percent(c6.p_exceed_allowed)}",
                f"  operating characteristic: {group_digits(k.oc.combined.replicas)} simulated runs of "
                f"{group_digits(k.oc.combined.series_length)} samples"
                + (f" ({k.oc.note})" if k.oc.note else ""),
            ]
        for w in r.warnings:
            out.append(f"  warning: {w}")
    return "\n".join(out)


def _width(text: str) -> int:
    """Terminal columns of a cell: combining marks (the bar of x̄, the tilde of D̃x) take none."""
    import unicodedata

    return sum(1 for ch in text if not unicodedata.combining(ch))


def format_table(result: Any) -> str:
    from .analysis.method import fmt
    from .analysis.risk import percent, trial_risk_sentence
    from .analysis.table import TEXTS, frame_keys, table_cells
    from .analysis.units import with_unit

    def wu(text: str) -> str:
        return with_unit(text, result.settings.units)

    s = result.settings
    e = s.effective()
    out = [
        f"heading-gui {__version__} — variant {s.variant}, P = {s.p:g}, M = {s.m:g}, "
        f"TS {s.ts_model}, RS {s.rs_model}, σ_max = {wu(fmt(e.sigma_max, 6))}"
        + (f" (= {fmt(s.norms.sigma_max, 6)}·sec {fmt(s.latitude)}°)" if s.secant_norms else "")
        + f", σ_ref,max = {wu(fmt(e.sigma_ref_max, 6))}, σ_ref = {wu(fmt(e.sigma_ref, 6))}",
        "",
    ]
    # The table: the frame's cells, formatted as the window shows them (text left, numbers right).
    frame = result.to_frame()
    keys = frame_keys(frame)  # the paper's columns, then the decision risk's (when computed)
    rows = [list(frame.columns), *table_cells(frame)]
    widths = [max(_width(row[i]) for row in rows) for i in range(len(keys))]
    for row in rows:
        cells = []
        for i, c in enumerate(row):
            pad = " " * (widths[i] - _width(c))
            cells.append(c + pad if keys[i] in TEXTS else pad + c)
        out.append("  ".join(cells).rstrip())
    w = result.worst
    out += [
        "",
        f"bands: L* = ±{wu(fmt(result.runs[0].criterion6.limit_star, 6))}, "
        f"L** = ±{wu(fmt(result.runs[0].criterion6.limit_star_star, 6))}",
        f"overall: {w.reason}"
        + (f". Trial risk: {trial_risk_sentence(result)}" if result.trial_risk is not None else ""),
    ]
    for r in result.runs:
        if r.diagnostics is not None:
            out.append(f"diagnostics {r.name}: {r.diagnostics.summary}")
    for r in result.runs:
        if r.risk is not None:
            out.append(f"risk {r.name}: {r.risk.sentence}")
    if s.decision_rule != "paper":
        out.append(f"decision rule: {s.decision_rule}")
    if s.risk or s.decision_rule != "paper":
        out.append(f"acceptable decision risk: {percent(s.risk_limit)}")
    if result.imo_a424 is not None:
        from .analysis.imo import text_lines

        out += text_lines(result.imo_a424)
    for msg in result.warnings:
        out.append(f"warning: {msg}")
    return "\n".join(out)


def _names(text: str | None) -> list[str]:
    return [n.strip() for n in (text or "").split(",") if n.strip()]


def _wants_trial(args: argparse.Namespace) -> bool:
    """The options only the trial model serves: several TS, windows, splits, AUX sensors, the hat
    (a project's own sensors and windows are the project's: there --hat alone is allowed)."""
    project = any(Path(p).suffix.lower() == ".hgtrial" for p in args.inputs)
    return bool(
        len(_names(args.ts)) > 1 or args.split or args.windows or args.aux or (args.hat and not project)
    )


def _analyze_files_as_trial(args: argparse.Namespace, settings: Any) -> Any:
    """Run files as sources of a trial: every TS of --ts against --rs in every window or split."""
    from .analysis.hat import HatError
    from .analysis.units import run_name_of
    from .trial import (
        Sensor,
        analyze_sensors,
        compute_hat,
        group_by_sensor,
        load_source,
        parse_windows,
        resolve_windows,
        source_runs,
        with_hat,
    )

    if any(Path(p).suffix.lower() == ".hgtrial" for p in args.inputs):
        raise CliError(
            "--split, --windows, --aux, --hat and several --ts apply to run files, not to a project"
        )
    tested, rs, aux = _names(args.ts), args.rs, _names(args.aux)
    if not tested or not rs:
        raise CliError("name the sensors: --ts NAME[,NAME...] and --rs NAME")
    if args.split and args.windows:
        raise CliError("give either --split or --windows, not both")
    split = raw_windows = None
    try:
        if args.split:
            from .analysis.split import parse_split

            split = parse_split(args.split)
        if args.windows:
            raw_windows = parse_windows(args.windows)
    except ValueError as e:
        raise CliError(f"--{'split' if args.split else 'windows'} {e}") from None
    sensors = (
        [Sensor(n, "TS", n) for n in tested] + [Sensor(rs, "RS", rs)] + [Sensor(n, "AUX", n) for n in aux]
    )
    names = [s.name for s in sensors]
    if len(set(names)) != len(names):
        raise CliError(f"a channel is named twice among --ts, --rs and --aux ({', '.join(names)})")
    groups = [[Path(p)] for p in args.inputs] + [[Path(f) for f in group] for group in args.run]
    if not groups:
        raise CliError("no run files given")
    stems = [run_name_of(str(g[0])) for g in groups]
    opts = {
        "time": args.time,
        "sheet": args.sheet,
        "encoding": args.encoding,
        "align_lag": bool(args.align_lag),
        "pairing": args.pairing,
    }
    sources, windows, runs = [], [], []
    for i, group in enumerate(groups):
        name = stems[i] if stems.count(stems[i]) == 1 else f"{i + 1}:{stems[i]}"
        src = load_source(group, sensors, name=name, **opts)
        wins = (
            resolve_windows(raw_windows, src.origin, src.epoch, src.imported.where) if raw_windows else None
        )
        got, wins = source_runs(src, sensors[: len(tested)], sensors[len(tested)], wins, split)
        sources.append(src)
        windows.append(wins)
        runs += got
    analysis = analyze_sensors(group_by_sensor(runs, sensors), settings)
    if args.hat:
        try:
            analysis = with_hat(analysis, compute_hat(sources, sensors, windows, settings))
        except HatError as e:
            raise CliError(f"--hat: {e}") from None
    return analysis


def _project_hat(args: argparse.Namespace, analysis: Any, settings: Any) -> Any:
    from .analysis.hat import HatError
    from .trial import project_hat, with_hat

    project = getattr(args, "_project", None)
    try:
        hat = project_hat(project, settings) if project is not None else None
        if hat is None:
            raise HatError("the N-cornered hat needs a trial project with three or more sensors")
    except HatError as e:
        raise CliError(f"--hat: {e}") from None
    return with_hat(analysis, hat)


def format_hat(hat: Any) -> str:
    from .analysis.method import fmt
    from .analysis.units import group_digits, plural, with_unit

    withheld = hat.independence_rejected
    ci_words = "intervals withheld (independence rejected)" if withheld else f"intervals at P = {hat.p:g}"
    out = [f"{hat.method}, {plural(hat.n, 'common epoch')}, {ci_words}:"]
    for s in hat.sensors:
        raw = f"raw estimate {fmt(s.raw_variance)} = {s.z:.1f} SE"
        flag = f" ({raw}: {s.state})" if s.negative else ""
        ci = "" if s.ci is None else f" [{fmt(s.ci[0])}, {fmt(s.ci[1])}]"
        out.append(f"  {s.name}: σ = {with_unit(fmt(s.sigma), hat.unit)}{ci}{flag}")
    for q in hat.pairs:
        out.append(
            f"  pair {q.a}−{q.b}: n = {group_digits(q.n)}, variance {with_unit(fmt(q.variance), hat.unit, 2)}"
        )
    if hat.interval_method:
        out.append(f"  intervals: {hat.interval_method}")
    out += [f"  limitation: {t}" for t in hat.limitations]
    out += [f"  warning: {w}" for w in hat.warnings]
    return "\n".join(out)


def format_analysis(analysis: Any) -> str:
    if len(analysis.sensors) == 1:
        text = format_table(analysis.sensors[0].result)
    else:
        parts = []
        for s in analysis.sensors:
            head = f"== sensor under test {s.sensor.name}" + (
                f" (s/n {s.sensor.serial})" if s.sensor.serial else ""
            )
            parts.append(f"{head}: {s.result.verdict.label}\n{format_table(s.result)}")
        text = "\n\n".join(parts)
    if analysis.hat is not None:
        text += "\n\nN-cornered hat: " + format_hat(analysis.hat)
    return text


def _argument_inputs(args: argparse.Namespace) -> list[Path]:
    """The files named on the command line as inputs (run files, --run groups, a project)."""
    return [Path(p) for p in args.inputs] + [Path(f) for group in args.run for f in group]


def _project_inputs(project: Any) -> list[Path]:
    """A project's own file and every input of its runs (those left out too)."""
    from .report.protocol import input_paths

    return input_paths(None, project)


#: Characters a sensor's name may not bring into a file name (separators, Windows' reserved ones).
_NOT_IN_FILE_NAMES = re.compile(r'[\\/:*?"<>|\x00-\x1f]+')


def _table_targets(table: str, sensors: Sequence[str] | None) -> list[Path]:
    """--table's file, or one per sensor under test (NAME-SENSOR.csv) when there are several."""
    target = Path(table)
    if not sensors or len(sensors) < 2:
        return [target]
    out = []
    for name in sensors:
        part = _NOT_IN_FILE_NAMES.sub("-", name).strip(" .") or "sensor"
        out.append(target.with_name(f"{target.stem}-{part}{target.suffix}"))
    return out


def _is_stdout(path: str) -> bool:
    """--json /dev/stdout (or any name of the file stdout writes to): the same as --json -."""
    try:
        a, b = os.stat(path), os.fstat(sys.stdout.fileno())
    except (OSError, ValueError, AttributeError, io.UnsupportedOperation):
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def _check_outputs(
    args: argparse.Namespace, inputs: Sequence[Path], sensors: Sequence[str] | None = None
) -> list[tuple[str, Path]]:
    """analyze's output files, each refused when it is an input or another output, or cannot be
    written (a read-only file, a missing folder): exit 2 before the analysis, never after it."""
    from .atomic import check_writable, refuse_inputs, refuse_same_outputs

    outputs: list[tuple[str, Path]] = []
    if args.table:
        outputs += [("--table", t) for t in _table_targets(args.table, sensors)]
    if args.json and args.json != "-" and not _is_stdout(args.json):
        outputs.append(("--json", Path(args.json)))
    for _what, target in outputs:
        refuse_inputs(target, inputs)
    refuse_same_outputs(outputs)
    for _what, target in outputs:
        check_writable(target)
    return outputs


def cmd_analyze(args: argparse.Namespace) -> int:
    from .analysis.method import AnalysisError
    from .atomic import write_text_atomic
    from .trial import analyze_sensors, group_by_sensor

    if args.table:
        from .analysis.table import table_format

        try:
            table_format(args.table)  # a wrong suffix is said before the analysis, not after
        except ValueError as e:
            raise CliError(f"--table {e}") from None
    _check_outputs(args, _argument_inputs(args), _names(args.ts))  # before anything is read
    from .io.loader import release_memory

    if _wants_trial(args):
        settings = settings_from_args(args, None)
        analysis = _analyze_files_as_trial(args, settings)
        left_out: list[dict[str, str]] = []
    else:
        runs, base, left_out = _load_runs(args)
        release_memory()  # the imports' buffers, before the analysis needs memory of its own
        settings = settings_from_args(args, base)
        try:
            analysis = analyze_sensors(group_by_sensor(runs, getattr(args, "_sensors", [])), settings)
        except AnalysisError as e:
            projects = [p for p in args.inputs if Path(p).suffix.lower() == ".hgtrial"]
            if not projects:
                raise
            raise CliError(f"{projects[0]}: {e}") from None
        if args.hat:
            analysis = _project_hat(args, analysis, settings)
    from .analysis.noise import attach_noise

    attach_noise(analysis)  # each run's noise by time scale and its warning (issue 25)
    if left_out:
        names = ", ".join(f"{d['name']} ({d['reason'] or 'no reason recorded'})" for d in left_out)
        print(f"left out by the user (not in the verdict): {names}", file=sys.stderr)
    project = getattr(args, "_project", None)
    inputs = _argument_inputs(args) + (_project_inputs(project) if project is not None else [])
    # Every output checked before the first is written: none replaces an input or another output.
    outputs = _check_outputs(args, inputs, [s.sensor.name for s in analysis.sensors])
    if args.table:
        from .analysis.table import write_table

        tables = [t for what, t in outputs if what == "--table"]
        for s, target in zip(analysis.sensors, tables, strict=True):
            write_table(s.result.to_frame(), target)
    if args.json:
        blob = {**analysis.to_dict(), "left_out": left_out}
        # a file name that is not UTF-8 (its bytes as lone surrogates) is written as \xNN
        text = _json_printable(json.dumps(blob, indent=2, ensure_ascii=False, allow_nan=False))
        if args.json == "-" or _is_stdout(args.json):
            sys.stdout.write(text + "\n")
        else:
            write_text_atomic(args.json, text + "\n")
            print(minus_signs(format_analysis(analysis)))
    else:
        print(minus_signs(format_analysis(analysis)))
    if args.verbose:
        out = sys.stderr if args.json == "-" or (args.json and _is_stdout(args.json)) else sys.stdout
        for s in analysis.sensors:
            if len(analysis.sensors) > 1:
                print(f"sensor under test {s.sensor.name}:", file=out)
            print(minus_signs(format_details(s.result)), file=out)
    return 0


def cmd_plan(args: argparse.Namespace) -> int:
    """`heading-gui plan`: the trial planner (analysis.risk.plan_trial), summary and optional JSON."""
    from .analysis.risk import plan_trial
    from .analysis.settings import Norms, Settings
    from .atomic import write_text_atomic

    if args.json and args.json != "-" and args.from_path:
        from .atomic import refuse_inputs

        refuse_inputs(args.json, [args.from_path], "the input of --from")
    settings = Settings(
        Norms(args.sigma_max, args.sigma_ref_max, args.sigma_ref),
        m=args.m,
        p=args.p,
        units=args.units,
        diagnostics=False,
        risk=False,
    )
    try:
        measured = _measured_correlation(args, settings)
        plan = plan_trial(
            settings,
            args.rate,
            correlation_time_s=args.correlation_time,
            measured=measured,
            ratio_good=args.ratio_good,
            ratio_bad=args.ratio_bad,
            risk=args.risk,
        )
    except ValueError as e:
        if isinstance(e, _user_errors()):
            raise
        raise CliError(str(e)) from None
    text = json.dumps(plan.to_dict(), indent=2, ensure_ascii=False, allow_nan=False)
    if args.json == "-" or (args.json and _is_stdout(args.json)):
        sys.stdout.write(text + "\n")
        return 0
    if args.json:
        write_text_atomic(args.json, text + "\n")
    head = (
        "Not reachable: "
        if not plan.reachable
        else ("Reachable. " if plan.practical else "Reachable but impractical. ")
    )
    print(minus_signs(head + plan.reason))
    return 0


def _measured_correlation(args: argparse.Namespace, settings: Any) -> Any:
    """The autocorrelation of --from: a run file, or a trial's most correlated run (None without)."""
    from .analysis.risk import measure_correlation

    measured = None
    if args.from_path is not None:
        path = Path(args.from_path)
        if path.suffix.lower() == ".hgtrial":
            from .io.project import load_project

            project = load_project(path)
            # the trial's trim and drift removal; the norms given (in --units) replace all three
            base = (project.settings or settings).with_changes(
                units=settings.units,
                sigma_max=args.sigma_max,
                sigma_ref_max=args.sigma_ref_max,
                sigma_ref=args.sigma_ref,
            )
            runs = [lr.run for lr in project.load_runs()]
            if not runs:
                raise CliError(f"{path}: the trial has no runs")
            # the run whose errors are the most correlated in time: the longest plan
            found = [measure_correlation(r, base) for r in runs]
            measured = max(found, key=lambda m: m.variance_time_s)
        else:
            from .io.pairing import load_run

            measured = measure_correlation(load_run([path]).run, settings)
    return measured


def cmd_demo_data(args: argparse.Namespace) -> int:
    from .io.demo import THREE_SENSOR_FOLDER, demo_targets, write_demo_trial, write_three_sensor_trial

    out = Path(args.outdir)
    present = [p for p in demo_targets(out) if p.exists() or p.is_symlink()]
    if present and not args.force:
        names = ", ".join(p.relative_to(out).as_posix() for p in present[:6])
        more = f" and {len(present) - 6} more" if len(present) > 6 else ""
        raise CliError(
            f"{out}: the folder already holds files the demo would replace ({names}{more}): "
            "choose an empty or new folder, or give --force to replace them"
        )
    files = write_demo_trial(out)
    print(f"wrote {len(files)} demo runs to {args.outdir}: {', '.join(f.name for f in files)}")
    second = out / THREE_SENSOR_FOLDER
    logs = write_three_sensor_trial(second)
    print(
        f"wrote a second demo trial (two sensors under test, one reference) to {second}: "
        f"{', '.join(f.name for f in logs)}, three_sensors.hgtrial"
    )
    from .io.demo_imo import IMO_FOLDER, write_imo_trial

    third = out / IMO_FOLDER
    runups = write_imo_trial(third)
    print(
        f"wrote a third demo trial (IMO A.424(XI) conformity, three 4-hour run-ups) to {third}: "
        f"{', '.join(f.name for f in runups)}, imo_a424.hgtrial"
    )
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    try:
        from .report.protocol import write_protocol_cli
    except ImportError:
        raise CliError("the test protocol is not available in this version") from None
    return write_protocol_cli(args)


def cmd_gui(args: argparse.Namespace) -> int:
    from .ui.app import run_gui

    return run_gui(files=args.files, demo=args.demo)


def _user_errors() -> tuple[type[BaseException], ...]:
    """The errors that mean bad input (exit status 2), imported only when one is being matched:
    `heading-gui --version` and `--help` then answer without loading numpy and scipy."""
    from .analysis.method import AnalysisError
    from .analysis.settings import SettingsError
    from .io.model import HeadingImportError
    from .report.protocol import ReportError

    return (CliError, HeadingImportError, AnalysisError, SettingsError, ReportError)


def _json_printable(text: str) -> str:
    """JSON text that UTF-8 can hold: a lone surrogate (a file name's byte that is not UTF-8) becomes
    the two-character text \\xNN inside its string, as printable() writes it elsewhere."""
    import re

    return re.sub(
        "[\ud800-\udfff]",
        lambda m: "\\\\x%02x" % (ord(m.group()) - 0xDC00) if ord(m.group()) >= 0xDC80 else "?",
        text,
    )


def _utf8_streams() -> None:
    # A Windows console or pipe defaults to a code page without σ, ° or the thin space we print:
    # a UnicodeEncodeError halfway through a verdict is worse than a UTF-8 byte stream.
    for stream in (sys.stdout, sys.stderr):
        reconfigure = getattr(stream, "reconfigure", None)
        if reconfigure is None:
            continue
        encoding = getattr(stream, "encoding", None) or "ascii"
        try:
            "σ°±\u202f—".encode(encoding)
        except (UnicodeEncodeError, LookupError):
            reconfigure(encoding="utf-8", errors="replace")
        else:
            # a file name that is not UTF-8 carries lone surrogates: printed as \xNN, not a traceback
            reconfigure(errors="backslashreplace")


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    _utf8_streams()
    parsers = build_parser()
    if argv and argv[0] in SUBCOMMANDS:
        name, rest = argv[0], argv[1:]
    else:
        name, rest = "gui", argv
    try:
        args = parsers[name].parse_args(rest)
    except SystemExit as e:  # argparse: usage errors are exit status 2 already
        return int(e.code or 0)
    handler = {
        "analyze": cmd_analyze,
        "demo-data": cmd_demo_data,
        "report": cmd_report,
        "plan": cmd_plan,
        "gui": cmd_gui,
    }[name]
    try:
        return handler(args)
    except _user_errors() as e:
        print(f"heading-gui: error: {one_line(str(e))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as e:
        from .atomic import ChangedOnDisk, TargetError, WriteError

        if isinstance(e, (TargetError, WriteError, ChangedOnDisk)):  # they name the target
            print(f"heading-gui: error: {one_line(str(e))}", file=sys.stderr)
            return EXIT_BAD_INPUT
        where = f"{e.filename}: " if getattr(e, "filename", None) else ""
        print(f"heading-gui: error: {one_line(f'{where}{e.strerror or e}')}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130
