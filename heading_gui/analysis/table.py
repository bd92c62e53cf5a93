"""The results table as a pandas DataFrame, and its one text format and its files.

``TrialResult.to_frame()`` builds the frame here: one row per run and a last row for the worst case,
the angle unit in the column names, the norms, settings, software and input SHA-256s in
``DataFrame.attrs``. The window's results table, Edit → Copy (TSV), the CSV and Excel exports and
the command line's text table all come from that frame, so they cannot disagree.

pandas (and openpyxl for .xlsx) are imported inside the functions: importing the analysis or the
window must not pay for them.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .units import (
    PER_DEGREE,
    SYMBOL,
    check_unit,
    fmt_count,
    format_dof,
    format_number,
    group_digits,
    printable,
    unit_label,
)

if TYPE_CHECKING:
    import pandas as pd

    from .results import TrialResult

#: (key, header, power of the angle unit in the header or None): the known columns, in their order.
COLUMNS: tuple[tuple[str, str, int | None], ...] = (
    ("run", "Run", None),
    ("n", "n", None),
    ("mean", "x̄", 1),
    ("variance", "D̃x", 2),
    ("sigma_ts", "σ̂_TS", 1),
    ("n_plus", "n+", None),
    ("n_plus_plus", "n++", None),
    ("allowed", "allowed", None),
    ("k_star", "K*", None),
    ("k_star_star", "K**", None),
    ("criterion5", "(5)", None),
    ("criterion6", "(6)", None),
    ("verdict", "Verdict", None),
    ("limit_low", "low (7)", 1),
    ("limit_up", "up (7)", 1),
)
KEYS: tuple[str, ...] = tuple(c[0] for c in COLUMNS)
#: The decision risk of each verdict (issue 11), after the paper's columns so theirs keep their
#: places; in the frame when the result carries the risk (settings.risk), absent otherwise. G is the
#: GOOD limit σ_max² + M²σ_ref,max², T the BAD limit σ_max² + σ_ref,max² of criterion (5).
RISK_COLUMNS: tuple[tuple[str, str, int | None], ...] = (
    ("nu_eff", "ν_eff", None),
    ("p_above_good_limit", "P(D_x > G)", None),
    ("p_below_bad_limit", "P(D_x ≤ T)", None),
    ("verdict_risk", "verdict risk", None),
    ("sigma_ts_upper", "σ_TS upper bound", 1),
)
RISK_KEYS: tuple[str, ...] = tuple(c[0] for c in RISK_COLUMNS)
COUNTS = frozenset({"n", "n_plus", "n_plus_plus"})
TEXTS = frozenset({"run", "criterion5", "criterion6", "verdict"})
PROBABILITIES = frozenset({"p_above_good_limit", "p_below_bad_limit", "verdict_risk"})
WORST_ROW = "worst case"  # the "Run" cell of the last row

SUFFIXES = (".csv", ".xlsx")
RESULTS_SHEET = "Results"
SETTINGS_SHEET = "Norms and settings"
META_COLUMNS = ("Item", "Value", "Unit", "Note")
CSV_TITLE = "# heading-gui results table: the lines starting with # hold the norms and settings used"

# What the settings mean, for the second sheet (keys as in the JSON's "settings", flattened).
SETTING_NOTES = {
    "norms.sigma_max": "σ_max, the TS norm as given",
    "norms.sigma_ref_max": "σ_ref,max, the RS norm",
    "norms.sigma_ref": "known σ_ref of the RS (empty: σ_ref,max)",
    "norms.unit": "unit of the norms",
    "effective_norms.sigma_max": "σ_max used by the criteria (× sec φ for a norm X·sec φ)",
    "effective_norms.sigma_ref_max": "σ_ref,max used by the criteria",
    "effective_norms.sigma_ref": "σ_ref used for σ̂_TS",
    "effective_norms.secant": "factor applied to σ_max (sec φ, or 1)",
    "effective_norms.unit": "unit of the norms used",
    "m": "dead-zone coefficient M",
    "p": "confidence probability P",
    "ts_model": "distribution of the TS error",
    "rs_model": "distribution of the RS error",
    "variant": "systematic error: A none, B constant, C per run",
    "units": "unit of the norms and results",
    "trim_start": "stabilization time dropped from each run",
    "detrend": "drift removed before the analysis",
    "latitude": "trial latitude",
    "secant_norms": "σ_max given as X·sec(latitude)",
    "diagnostics": "assumption checks run",
    "risk": "decision risk of each verdict reported (the risk columns)",
    "decision_rule": "paper: the paper's criteria alone; risk-guarded: GOOD/BAD only with risk ≤ risk_limit",
    "risk_limit": "acceptable decision risk: the risk-guarded rule and the uncertain-verdict warnings",
    "imo_a424": "IMO A.424(XI) 4.1.2–4.1.3 conformity computed (at the latitude)",
}
_ANGLE_SETTINGS = {"norms.sigma_max", "norms.sigma_ref_max", "norms.sigma_ref"} | {
    f"effective_norms.{k}" for k in ("sigma_max", "sigma_ref_max", "sigma_ref")
}


def columns(risk: bool = False) -> tuple[tuple[str, str, int | None], ...]:
    """The table's columns: the paper's, then the decision risk's when `risk`."""
    return COLUMNS + RISK_COLUMNS if risk else COLUMNS


def frame_keys(frame: pd.DataFrame) -> tuple[str, ...]:
    """The column keys of a results frame (KEYS, plus RISK_KEYS when it has the risk columns)."""
    keys = tuple(frame.attrs.get("columns") or KEYS)
    if len(frame.columns) != len(keys):
        raise ValueError(f"not a results table: {len(frame.columns)} columns, expected {len(keys)}")
    return keys


def headers(units: str, risk: bool = False) -> list[str]:
    """The column names: 'x̄ [°]', 'D̃x [°²]', 'low (7) [mrad]' ..."""
    return [f"{head} [{unit_label(units, power)}]" if power else head for _, head, power in columns(risk)]


def _risk_cells(risk: Any, k: float) -> dict[str, Any]:
    """The risk columns of one row, from its RiskResult (None: the cells stay empty)."""
    if risk is None:
        return {}
    return {
        "nu_eff": risk.nu_eff,
        "p_above_good_limit": risk.p_above_good_limit,
        "p_below_bad_limit": risk.p_below_bad_limit,
        "verdict_risk": risk.verdict_risk,  # None for UNDECIDED: no verdict to be wrong about
        "sigma_ts_upper": risk.sigma_ts_upper * k,
    }


def _inputs(result: TrialResult) -> list[dict[str, Any]]:
    out = []
    for r in result.runs:
        src = r.source or {}
        files = src.get("files") or (
            [{"path": src["file"], "sha256": src.get("sha256")}] if src.get("file") else []
        )
        out += [{"run": r.name, "path": f.get("path"), "sha256": f.get("sha256")} for f in files]
    return out


def trial_frame(result: TrialResult, units: str | None = None) -> pd.DataFrame:
    """See TrialResult.to_frame."""
    import pandas as pd

    s = result.settings
    unit = check_unit(units or s.units)
    k = PER_DEGREE[unit] / PER_DEGREE[s.units]  # exactly 1.0 in the result's own unit
    # the risk columns whenever the risk was asked for: a run without one says why (risk_reason)
    with_risk = any(r.risk is not None or r.risk_reason is not None for r in result.runs)
    spec = columns(with_risk)
    keys = tuple(c[0] for c in spec)
    cols: dict[str, list[Any]] = {key: [] for key in keys}

    def add(**cells: Any) -> None:
        for key in keys:
            cols[key].append(cells.get(key))

    for r in result.runs:
        c5, c6, cl = r.criterion5, r.criterion6, r.confidence_limits
        add(
            run=r.name,
            n=r.n,
            mean=r.mean * k,
            variance=r.variance * k * k,
            sigma_ts=r.sigma_ts * k,
            n_plus=c6.n_plus,
            n_plus_plus=c6.n_plus_plus,
            allowed=float(c6.allowed),
            k_star=c6.k_star,
            k_star_star=c6.k_star_star,
            criterion5=c5.verdict.value,
            criterion6=c6.verdict.value,
            verdict=r.verdict.value,
            limit_low=cl.low * k,
            limit_up=cl.up * k,
            **_risk_cells(r.risk, k),
        )
    w = result.worst
    worst_risk = _risk_cells(w.risk, k)  # the run the trial's risk comes from (WorstCase.risk_run)
    tr = result.trial_risk
    if worst_risk and tr is not None:
        worst_risk["verdict_risk"] = tr.verdict_risk  # the trial's: 1 − Π(1 − r_i) for a GOOD
    if worst_risk and w.sigma_ts_upper is not None:
        worst_risk["sigma_ts_upper"] = w.sigma_ts_upper * k  # the loosest bound over the runs
    add(
        run=WORST_ROW,
        variance=w.variance * k * k,
        sigma_ts=w.sigma_ts * k,
        verdict=w.verdict.value,
        limit_low=w.low * k,
        limit_up=w.up * k,
        **worst_risk,
    )
    data = {}
    for (key, _, _), head in zip(spec, headers(unit, with_risk), strict=True):
        if key in COUNTS:
            data[head] = pd.array(cols[key], dtype="Int64")
        elif key in TEXTS:
            # pandas' own text dtype, its own missing value
            data[head] = pd.Series([v if v is None else printable(v) for v in cols[key]])
        else:
            data[head] = pd.array([math.nan if v is None else v for v in cols[key]], dtype="float64")
    frame = pd.DataFrame(data)
    e = s.effective()
    c6 = result.runs[0].criterion6 if result.runs else None
    frame.attrs.update(
        {
            "units": unit,
            "columns": list(keys),
            "norms": {
                "sigma_max": e.sigma_max * k,
                "sigma_ref_max": e.sigma_ref_max * k,
                "sigma_ref": e.sigma_ref * k,
                "secant": e.secant,
            },
            # The bands are the same for every run (they depend on the settings only).
            "limit_star": c6.limit_star * k if c6 else None,
            "limit_star_star": c6.limit_star_star * k if c6 else None,
            "pooled_mean": result.pooled_mean * k,
            "verdict": result.verdict.value,
            "settings": s.to_dict(),
            "settings_sha256": s.digest(),
            "software": dict(result.software),
            "inputs": _inputs(result),
        }
    )
    if with_risk:
        from .risk import limits

        good, bad = limits(s)
        frame.attrs["risk_run"] = result.worst.risk_run  # whose risk the worst-case row shows
        frame.attrs["sigma_ts_upper_run"] = result.worst.sigma_ts_upper_run
        frame.attrs["trial_risk"] = result.trial_risk.to_dict() if result.trial_risk is not None else None
        if result.trial_risk is not None:
            from .risk import trial_risk_sentence

            frame.attrs["trial_risk_sentence"] = trial_risk_sentence(result)
        frame.attrs["limit_good"] = good * k * k
        frame.attrs["limit_bad"] = bad * k * k
        # runs whose risk cannot be supported (too few samples...): "n/a" in the text, the reason in
        # the norms and settings
        frame.attrs["risk_unavailable"] = {r.name: r.risk_reason for r in result.runs if r.risk_reason}
    return frame


# --- text ----------------------------------------------------------------------------------------


def _missing(v: Any) -> bool:
    import pandas as pd

    return v is None or v is pd.NA or (isinstance(v, float) and math.isnan(v))


def format_cell(key: str, value: Any) -> str:
    """One cell of the table as people read it (the window and the command line): counts with the
    thousands separator, numbers to 4 significant digits, the run's verdict as a badge, and empty
    where the worst-case row has no value."""
    if _missing(value):
        return ""
    if key in COUNTS:
        return group_digits(int(value))
    if key == "allowed":
        return fmt_count(float(value))
    if key == "verdict":
        from .results import Verdict

        return Verdict(value).badge
    if key in TEXTS:
        return str(value)
    if key in PROBABILITIES:
        from .risk import percent

        return percent(float(value))
    if key == "nu_eff":
        return format_dof(float(value))
    return format_number(float(value))


#: A risk cell of a run whose risk is not available (frame.attrs["risk_unavailable"]).
NOT_AVAILABLE = "n/a"


def table_cells(frame: pd.DataFrame) -> list[list[str]]:
    """Every row of the frame, formatted by format_cell; "n/a" in the risk cells of a run whose risk
    is not available (too few samples for a verdict...)."""
    keys = frame_keys(frame)
    unavailable = frame.attrs.get("risk_unavailable") or {}
    out = []
    for row in frame.itertuples(index=False, name=None):
        na = bool(unavailable) and row[0] in unavailable
        out.append(
            [
                NOT_AVAILABLE if na and key in RISK_KEYS else format_cell(key, v)
                for key, v in zip(keys, row, strict=True)
            ]
        )
    return out


def tsv_text(frame: pd.DataFrame) -> str:
    """The frame tab-separated, header included, every digit: pastes into a spreadsheet as cells."""
    return frame.to_csv(sep="\t", index=False, lineterminator="\n")


# --- the norms and settings, for the CSV header block and the second sheet -----------------------


def _flatten(d: dict[str, Any], prefix: str = "") -> Iterable[tuple[str, Any]]:
    for key, v in d.items():
        if isinstance(v, dict):
            yield from _flatten(v, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", v


def metadata_rows(frame: pd.DataFrame) -> list[tuple[str, Any, str, str]]:
    """(item, value, unit, note) rows: software, norms and settings (keys as in the JSON output),
    the settings' SHA-256, the bands, the pooled mean, the verdict and every input file's SHA-256."""
    a = frame.attrs
    sw = a.get("software", {})
    rows: list[tuple[str, Any, str, str]] = [
        ("software.name", sw.get("name"), "", ""),
        ("software.version", sw.get("version"), "", ""),
    ]
    settings = dict(a["settings"])
    s_sym = SYMBOL[settings.get("units", "deg")]
    # The norms first (as given, then as the criteria use them), then the other settings.
    ordered = {"norms": settings.pop("norms", {}), "effective_norms": settings.pop("effective_norms", {})}
    ordered.update(settings)
    for key, v in _flatten(ordered):
        unit = s_sym if key in _ANGLE_SETTINGS else ("s" if key == "trim_start" else "")
        if key == "latitude":
            unit = "°"
        rows.append((f"settings.{key}", v, unit, SETTING_NOTES.get(key, "")))
    t_sym = SYMBOL[a["units"]]
    rows += [
        ("settings_sha256", a["settings_sha256"], "", "SHA-256 of the settings (as on the protocol)"),
        ("table.units", a["units"], t_sym, "unit of the table's angles (D̃x in its square)"),
        ("table.limit_star", a["limit_star"], t_sym, "L*, half-width of the band (*) about the center"),
        ("table.limit_star_star", a["limit_star_star"], t_sym, "L**, half-width of the band (**)"),
        ("pooled_mean", a["pooled_mean"], t_sym, "mean of the differences over all runs"),
        ("verdict", a["verdict"], "", "the trial's verdict (the worst run's)"),
    ]
    if "limit_good" in a:
        t_sq = unit_label(a["units"], 2)
        rows += [
            (
                "table.limit_good",
                a["limit_good"],
                t_sq,
                "G = σ_max² + M²σ_ref,max², GOOD limit of (5), in P(D_x > G)",
            ),
            (
                "table.limit_bad",
                a["limit_bad"],
                t_sq,
                "T = σ_max² + σ_ref,max², BAD limit of (5), in P(D_x ≤ T)",
            ),
            (
                "table.risk_run",
                a.get("risk_run"),
                "",
                "the run the trial's risk comes from: its ν_eff and probabilities in the worst-case row",
            ),
            (
                "table.sigma_ts_upper_run",
                a.get("sigma_ts_upper_run"),
                "",
                "the run of the largest σ_TS upper bound, the worst-case row's",
            ),
        ]
        tr = a.get("trial_risk")
        if tr is not None:
            rows += [
                (
                    "trial_risk.verdict_risk",
                    tr["verdict_risk"],
                    "",
                    a.get("trial_risk_sentence") or tr.get("reason") or "",
                ),
                ("trial_risk.riskiest_run", tr["riskiest_run"], "", "the run it comes from"),
                ("trial_risk.method", tr["method"], "", ""),
            ]
        for run, reason in (a.get("risk_unavailable") or {}).items():
            rows.append(("risk_unavailable", reason, "", f"{run}: no decision risk (its cells are empty)"))
    for f in a.get("inputs", []):
        rows.append(("input.sha256", f.get("sha256"), "", f"{f.get('run')}: {f.get('path')}"))
    return [tuple(printable(v) if isinstance(v, str) else v for v in row) for row in rows]


# --- files ---------------------------------------------------------------------------------------


def table_format(path: str | os.PathLike[str]) -> str:
    """'csv' or 'xlsx' from the file name; ValueError for anything else."""
    suffix = Path(path).suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(f"{os.fspath(path)}: the results table is written as .csv or .xlsx, not {suffix!r}")
    return suffix[1:]


def _one_line(v: Any) -> str:
    """A header-block value on one line: a comment line ends at the newline, quotes or not."""
    if v is None:
        return ""
    return printable(re.sub(r"[\r\n]+", " ", repr(v) if isinstance(v, float) else str(v)))


def csv_text(frame: pd.DataFrame) -> str:
    """The CSV: a block of '# item,value,unit,note' lines (the norms and settings), then the table.

    pandas reads it with ``read_csv(path, comment="#")``; Excel shows the block as the first rows,
    one field per cell. Text cells are quoted, so a '#' in a run name stays data.
    """
    buf = io.StringIO()
    buf.write(CSV_TITLE + "\n")
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["# item", "value", "unit", "note"])
    for item, value, unit, note in metadata_rows(frame):
        w.writerow([f"# {item}", _one_line(value), unit, _one_line(note)])
    frame.to_csv(buf, index=False, quoting=csv.QUOTE_NONNUMERIC, lineterminator="\n")
    return buf.getvalue()


def _sheet_text(v: Any) -> Any:
    """Text for a worksheet cell: never a formula (a run named '=…' stays its name), and without the
    control characters the xlsx XML cannot hold."""
    if not isinstance(v, str):
        return v
    return re.sub(r"[\x00-\x08\x0b\x0c\x0e-\x1f]", "\ufffd", v)


def xlsx_bytes(frame: pd.DataFrame) -> bytes:
    """The workbook: the table on the first sheet, the norms and settings on the second."""
    import pandas as pd

    table = frame.copy()
    for col in table.columns:
        if not pd.api.types.is_numeric_dtype(table[col]):
            table[col] = table[col].map(_sheet_text)
    meta = pd.DataFrame(
        [[_sheet_text(v) for v in row] for row in metadata_rows(frame)], columns=list(META_COLUMNS)
    ).astype(object)
    buf = io.BytesIO()
    with pd.ExcelWriter(buf, engine="openpyxl") as xw:
        table.to_excel(xw, sheet_name=RESULTS_SHEET, index=False)
        meta.to_excel(xw, sheet_name=SETTINGS_SHEET, index=False)
        for ws in xw.sheets.values():
            _tidy_sheet(ws)
    return buf.getvalue()


def _tidy_sheet(ws: Any) -> None:
    from openpyxl.utils import get_column_letter

    widths: dict[int, int] = {}
    for row in ws.iter_rows():
        for c in row:
            if c.data_type == "f":  # openpyxl takes any text starting with "=" for a formula
                c.data_type = "s"
            if c.value is not None:
                widths[c.column] = max(widths.get(c.column, 0), len(str(c.value)))
    for col, width in widths.items():
        ws.column_dimensions[get_column_letter(col)].width = min(width + 2, 70)
    ws.freeze_panes = "A2"


def write_table(frame: pd.DataFrame, path: str | os.PathLike[str]) -> Path:
    """Write the table as .csv (UTF-8 with a BOM, so Excel reads the symbols) or .xlsx, by the
    suffix, atomically (temp file + rename)."""
    from ..atomic import write_bytes_atomic

    kind = table_format(path)
    data = xlsx_bytes(frame) if kind == "xlsx" else csv_text(frame).encode("utf-8-sig")
    write_bytes_atomic(path, data)
    return Path(path)
