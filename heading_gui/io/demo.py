"""The built-in demo trial: simulated runs written as CSV files with a note on what they hold."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ..analysis.settings import Settings
from ..analysis.simulate import DEMO_SETTINGS, DEMO_SPECS, simulate_run
from ..atomic import write_text_atomic
from .project import Project, SensorEntry, TrialMeta

DEMO_META = TrialMeta(
    title="Demo sea trial (simulated)",
    ship="MV Demonstrator",
    ts_type="Gyrocompass GX-1 (simulated)",
    ts_serial="GX1-0042",
    rs_type="Inertial navigation system R-100 (simulated)",
    rs_serial="R100-0007",
    operator="",
    organisation="heading-gui demo",
    date_start="2024-05-01",
    date_end="2024-05-01",
    place="Baltic Sea (simulated)",
    latitude=59.9,
    remarks=(
        "Simulated data: runs chosen to show a GOOD, an UNDECIDED and a BAD verdict, and a GOOD "
        "verdict whose risk is high because the errors are strongly correlated in time."
    ),
)

README = """heading-gui demo trial
======================

Simulated sea trial of a tested heading sensor (TS, e.g. a gyrocompass) against a reference
sensor (RS), written by `heading-gui demo-data`. Each run is one CSV file with a header row:

    t   time in seconds from the start of the run (10 Hz)
    ts  TS heading in degrees [0, 360)
    rs  RS heading in degrees [0, 360)

The true heading has straight legs, turns of 30-180 degrees at 1-3 deg/s and a 1.5 degree yaw
oscillation, and crosses north. Every run starts with a thermal-stabilization transient of the TS
(trim the first 900 s). Intended settings: sigma_max = 0.10 deg, sigma_ref,max = 0.08 deg, M = 0.7,
P = 0.997, normal models, variant C. Under those:

{runs}
"""


def run_csv_text(t: np.ndarray, ts: np.ndarray, rs: np.ndarray) -> str:
    buf = io.StringIO()
    buf.write("t,ts,rs\n")
    np.savetxt(buf, np.column_stack([t, ts, rs]), fmt=("%.2f", "%.5f", "%.5f"), delimiter=",")
    return buf.getvalue()


def write_demo_trial(outdir: str | Path) -> list[Path]:
    """Write run1.csv ..., README.txt and demo.hgtrial into outdir; return the run files."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    lines = []
    for spec in DEMO_SPECS:
        run = simulate_run(spec)
        path = out / f"{spec.name}.csv"
        write_text_atomic(path, run_csv_text(run.t, run.ts, run.rs))
        files.append(path)
        lines.append(f"  {path.name}: {spec.notes}")
    write_text_atomic(out / "README.txt", README.format(runs="\n".join(lines)))
    project = Project(
        meta=DEMO_META,
        settings=Settings.from_dict(DEMO_SETTINGS),
        path=(out / "demo.hgtrial").resolve(),
        sensors=[
            SensorEntry("ts", "TS", "ts", DEMO_META.ts_type, DEMO_META.ts_serial),
            SensorEntry("rs", "RS", "rs", DEMO_META.rs_type, DEMO_META.rs_serial),
        ],
    )
    for spec, path in zip(DEMO_SPECS, files, strict=True):
        project.add_run(spec.name, [path], options={"time": "t", "ts": "ts", "rs": "rs"})
    project.save()
    return files


__all__ = ["DEMO_SETTINGS", "write_demo_trial"]
