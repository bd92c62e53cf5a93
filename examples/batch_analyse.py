"""Analyse every trial project (.hgtrial) under a folder and write one Excel table of all their runs.

    uv run python examples/batch_analyse.py [FOLDER] [-o RESULTS.xlsx]

Without FOLDER it first writes the demo data (`heading-gui demo-data`: the demo trial and the
three-sensor trial) into a new temporary folder and analyses that. Each trial is analysed with its
own saved norms and settings, as `heading-gui analyze TRIAL.hgtrial` does; the table has one row per
run and one "worst case" row per sensor under test, all in degrees, with the trial, the sensor and
the norms in front. A trial that cannot be analysed is reported and skipped, never half-written.
"""

from __future__ import annotations

import argparse
import io
import sys
import tempfile
from pathlib import Path

import pandas as pd

from heading_gui.atomic import write_bytes_atomic
from heading_gui.cli import main as heading_gui
from heading_gui.io.model import HeadingImportError
from heading_gui.io.project import load_project
from heading_gui.trial import analyze_project


def trial_rows(path: Path) -> pd.DataFrame:
    """The results table of every sensor under test of one trial, with the trial, sensor and norms."""
    project = load_project(path)
    analysis = analyze_project(project)
    frames = []
    for s in analysis.sensors:
        frame = s.result.to_frame(units="deg")
        norms = frame.attrs["norms"]
        frame.insert(0, "Trial", path.name)
        frame.insert(1, "Sensor", s.sensor.name)
        frame.insert(2, "σ_max [°]", norms["sigma_max"])
        frame.insert(3, "σ_ref,max [°]", norms["sigma_ref_max"])
        frame.insert(4, "Trial verdict", analysis.verdict.value)
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", nargs="?", help="folder with .hgtrial projects (default: the demo data)")
    parser.add_argument("-o", "--output", help="Excel file to write (default: FOLDER/batch-results.xlsx)")
    args = parser.parse_args(argv)
    if args.folder is None:
        folder = Path(tempfile.mkdtemp(prefix="heading-gui-batch-"))
        if heading_gui(["demo-data", str(folder)]) != 0:
            return 1
    else:
        folder = Path(args.folder)
    trials = sorted(folder.rglob("*.hgtrial"))
    if not trials:
        print(f"no .hgtrial projects under {folder}", file=sys.stderr)
        return 1
    tables, failed = [], 0
    for path in trials:
        try:
            table = trial_rows(path)
        except (HeadingImportError, ValueError, OSError) as e:  # the project's or its data's problem
            print(f"skipped {path}: {e}", file=sys.stderr)
            failed += 1
            continue
        tables.append(table)
        runs = table[table["Run"] != "worst case"]
        print(
            f"{path.relative_to(folder)}: {len(runs)} runs, verdict {table['Trial verdict'].iloc[0].upper()}"
        )
    if not tables:
        return 1
    out = Path(args.output) if args.output else folder / "batch-results.xlsx"
    buf = io.BytesIO()
    pd.concat(tables, ignore_index=True).to_excel(buf, sheet_name="runs", index=False, engine="openpyxl")
    write_bytes_atomic(out, buf.getvalue())  # temp file + rename: never half a table
    print(f"wrote {out} ({sum(len(t) for t in tables)} rows from {len(tables)} trials)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
