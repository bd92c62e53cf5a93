"""The built-in demo trial: simulated runs written as CSV files with a note on what they hold."""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.settings import Settings
from ..analysis.simulate import (
    DEMO_SETTINGS,
    DEMO_SPECS,
    RunSpec,
    ShipLogSpec,
    simulate_run,
    simulate_ship_log,
)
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
    return write_simulated_trial(outdir, DEMO_SPECS, DEMO_META, DEMO_SETTINGS, "demo.hgtrial", README)


def write_simulated_trial(
    outdir: str | Path,
    specs: Sequence[RunSpec],
    meta: TrialMeta,
    settings: dict[str, Any],
    project_name: str,
    readme: str,
    **readme_fields: Any,
) -> list[Path]:
    """A simulated TS/RS trial: one CSV per run spec, README.txt (the template with its fields and
    {runs}, a line per run) and the project; return the run files."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    lines = []
    for spec in specs:
        run = simulate_run(spec)
        path = out / f"{spec.name}.csv"
        write_text_atomic(path, run_csv_text(run.t, run.ts, run.rs))
        files.append(path)
        lines.append(f"  {path.name}: {spec.notes}")
    write_text_atomic(out / "README.txt", readme.format(runs="\n".join(lines), **readme_fields))
    project = Project(
        meta=meta,
        settings=Settings.from_dict(settings),
        path=(out / project_name).resolve(),
        sensors=[
            SensorEntry("ts", "TS", "ts", meta.ts_type, meta.ts_serial),
            SensorEntry("rs", "RS", "rs", meta.rs_type, meta.rs_serial),
        ],
    )
    for spec, path in zip(specs, files, strict=True):
        project.add_run(spec.name, [path], options={"time": "t", "ts": "ts", "rs": "rs"})
    project.save()
    return files


THREE_SENSOR_SETTINGS = {
    **DEMO_SETTINGS,
    "norms": {"sigma_max": 0.10, "sigma_ref_max": 0.05},
    "trim_start": 0.0,
}
THREE_SENSOR_FILES = {"HEHDT": "GYRO.log", "INHDT": "INS1.log", "GPHDT": "INS2.log"}

THREE_SENSOR_README = """heading-gui demo trial: three heading sensors (simulated)
=========================================================

One NMEA 0183 log per sensor, each line a logger time stamp (ISO 8601, UTC) and a sentence:

    GYRO.log   $HEHDT at 5 Hz: a gyrocompass with a Schuler oscillation ({schuler}° amplitude,
               84.4 min), white noise and a {lag} s lag            -- tested sensor
    INS1.log   $INHDT at 1 Hz: a GNSS-aided INS                     -- reference sensor
    INS2.log   $GPHDT at 1 Hz, epochs 0.5 s after INS1's: a second GNSS-aided INS -- tested sensor

The two INS share part of their errors (both are aided by the same GNSS): e_INS1 = c + u1,
e_INS2 = {k}·c + u2. The three-cornered hat therefore gives a negative raw variance for INS1
(INHDT), more than two standard errors below zero: the known sign of correlated errors. The hat
then withholds its intervals and cannot check assumption (c). Which pair is correlated it cannot
tell from the data; it gives the least correlation each pair with INHDT would need (here the INS
pair INHDT-GPHDT is the one simulated). Try

    heading-gui analyze --run GYRO.log INS1.log INS2.log --ts HEHDT,GPHDT --rs INHDT --hat \\
        --sigma-max 0.1 --sigma-ref-max 0.05

or open three_sensors.hgtrial (two half-hour runs per tested sensor).
"""


def nmea_line(t_posix: float, address: str, heading: float) -> str:
    """A logger line: ISO 8601 UTC time stamp to the millisecond, then the sentence."""
    import datetime as dt

    ms = round(t_posix * 1000.0)
    stamp = dt.datetime.fromtimestamp(ms // 1000, dt.UTC).strftime("%Y-%m-%dT%H:%M:%S")
    body = f"{address},{heading:.2f},T"
    check = 0
    for ch in body.encode("ascii"):
        check ^= ch
    return f"{stamp}.{ms % 1000:03d}Z ${body}*{check:02X}"


#: The sub-folder of ``heading-gui demo-data DIR`` that holds the three-sensor trial.
THREE_SENSOR_FOLDER = "three-sensors"


def demo_targets(outdir: str | Path) -> list[Path]:
    """Every file ``heading-gui demo-data outdir`` writes (the three demo trials)."""
    from .demo_imo import IMO_FOLDER, imo_targets

    out = Path(outdir)
    second = out / THREE_SENSOR_FOLDER
    return [
        *(out / f"{spec.name}.csv" for spec in DEMO_SPECS),
        out / "README.txt",
        out / "demo.hgtrial",
        *(second / name for name in THREE_SENSOR_FILES.values()),
        second / "README.txt",
        second / "three_sensors.hgtrial",
        *imo_targets(out / IMO_FOLDER),
    ]


def write_three_sensor_trial(outdir: str | Path, spec: ShipLogSpec | None = None) -> list[Path]:
    """Write GYRO.log, INS1.log, INS2.log, README.txt and three_sensors.hgtrial into outdir."""
    spec = spec or ShipLogSpec()
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for name, ch in simulate_ship_log(spec).items():
        path = out / THREE_SENSOR_FILES[name]
        lines = [nmea_line(t, name, h) for t, h in zip(ch.t.tolist(), ch.heading.tolist(), strict=True)]
        write_text_atomic(path, "\n".join(lines) + "\n")
        files.append(path)
    write_text_atomic(
        out / "README.txt",
        THREE_SENSOR_README.format(
            schuler=spec.gyro_schuler_amp, lag=spec.gyro_lag_s, k=spec.ins2_common_gain
        ),
    )
    meta = TrialMeta(
        title="Demo sea trial with three heading sensors (simulated)",
        ship="MV Demonstrator",
        ts_type="Gyrocompass GX-1 and INS/GNSS B (simulated)",
        rs_type="INS/GNSS A (simulated)",
        organisation="heading-gui demo",
        date_start="2024-05-01",
        date_end="2024-05-01",
        place="Baltic Sea (simulated)",
        latitude=59.9,
        remarks="Simulated data: two sensors under test against one reference; the two INS share part of "
        "their errors, which the N-cornered hat shows as a negative raw variance.",
    )
    project = Project(
        meta=meta,
        settings=Settings.from_dict(THREE_SENSOR_SETTINGS),
        path=(out / "three_sensors.hgtrial").resolve(),
        sensors=[
            SensorEntry("HEHDT", "TS", "HEHDT", "Gyrocompass GX-1 (simulated)", "GX1-0042"),
            SensorEntry("GPHDT", "TS", "GPHDT", "INS/GNSS B (simulated)", "INSB-0002"),
            SensorEntry("INHDT", "RS", "INHDT", "INS/GNSS A (simulated)", "INSA-0001"),
        ],
    )
    half = spec.duration_s / 2
    for sensor in ("HEHDT", "GPHDT"):
        for k, window in ((1, (0.0, half)), (2, (half, spec.duration_s))):
            entry = project.add_run(f"{sensor} {k}", files)
            entry.sensor, entry.window, entry.source = sensor, window, "three logs"
            entry.channels = ["HEHDT", "INHDT", "GPHDT"]
    project.save()
    return files


__all__ = ["DEMO_SETTINGS", "demo_targets", "write_demo_trial", "write_three_sensor_trial"]
