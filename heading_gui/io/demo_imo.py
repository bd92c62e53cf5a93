"""The IMO A.424(XI) demo trial: three simulated 4-hour run-ups of a gyrocompass at 1 Hz, with
its project (latitude set, the conformity switched on), written by ``heading-gui demo-data`` into
``imo-a424/`` beside the main demo, so that the Conformity section can be seen working."""

from __future__ import annotations

from pathlib import Path

from ..analysis.settings import Settings
from ..analysis.simulate import DEMO_SETTINGS, RunSpec, simulate_run
from ..atomic import write_text_atomic
from .project import Project, SensorEntry, TrialMeta

#: The sub-folder of ``heading-gui demo-data DIR`` that holds this trial.
IMO_FOLDER = "imo-a424"
IMO_LATITUDE = 59.9

#: Each run-up settles to its own settle point error (the bias), with correlated noise on top; the
#: spread of the biases (0.30°) is within 0.25°·sec 59.9° = 0.50°.
IMO_SPECS: tuple[RunSpec, ...] = (
    RunSpec(
        "runup1",
        duration_s=4 * 3600.0,
        rate_hz=1.0,
        sigma_ts=0.06,
        sigma_rs=0.03,
        bias=0.30,
        transient_amp=1.5,
        transient_tau_s=300.0,
        tau_ts_s=30.0,
        seed=2701,
        start_heading=355.0,
        notes="run-up 1: settles at +0.30°",
    ),
    RunSpec(
        "runup2",
        duration_s=4 * 3600.0,
        rate_hz=1.0,
        sigma_ts=0.06,
        sigma_rs=0.03,
        bias=0.45,
        transient_amp=-1.2,
        transient_tau_s=300.0,
        tau_ts_s=30.0,
        seed=2702,
        start_heading=90.0,
        notes="run-up 2: settles at +0.45°",
    ),
    RunSpec(
        "runup3",
        duration_s=4 * 3600.0,
        rate_hz=1.0,
        sigma_ts=0.06,
        sigma_rs=0.03,
        bias=0.15,
        transient_amp=1.0,
        transient_tau_s=300.0,
        tau_ts_s=30.0,
        seed=2703,
        start_heading=200.0,
        notes="run-up 3: settles at +0.15°",
    ),
)

IMO_SETTINGS = {
    **DEMO_SETTINGS,
    "norms": {"sigma_max": 0.15, "sigma_ref_max": 0.04},
    "trim_start": 1800.0,
    "latitude": IMO_LATITUDE,
    "imo_a424": True,
}

IMO_README = """heading-gui demo trial: IMO A.424(XI) conformity of a gyrocompass (simulated)
===========================================================================

Three run-ups of a simulated gyrocompass (TS) against a GNSS-aided INS (RS), 4 hours each at 1 Hz,
at latitude {lat}°. Each CSV file has a header row: t (seconds), ts and rs (headings in degrees).
The first 30 minutes of every run are trimmed as the settling after the run-up; the ten readings
of each run-up (IMO A.424(XI) 4.1.2) are then taken 20 minutes apart over the next 3 hours.

{runs}

Open imo_a424.hgtrial (the conformity is switched on there, latitude set), or

    heading-gui analyze imo_a424.hgtrial --json -

and look for "imo_a424".
"""


def imo_targets(outdir: str | Path) -> list[Path]:
    """Every file ``write_imo_trial(outdir)`` writes."""
    out = Path(outdir)
    return [*(out / f"{s.name}.csv" for s in IMO_SPECS), out / "README.txt", out / "imo_a424.hgtrial"]


def write_imo_trial(outdir: str | Path) -> list[Path]:
    """Write runup1.csv …, README.txt and imo_a424.hgtrial into outdir; return the run files."""
    from .demo import run_csv_text

    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    files, lines = [], []
    for spec in IMO_SPECS:
        run = simulate_run(spec)
        path = out / f"{spec.name}.csv"
        write_text_atomic(path, run_csv_text(run.t, run.ts, run.rs))
        files.append(path)
        lines.append(f"  {path.name}: {spec.notes}")
    write_text_atomic(out / "README.txt", IMO_README.format(lat=IMO_LATITUDE, runs="\n".join(lines)))
    meta = TrialMeta(
        title="Demo gyrocompass acceptance: IMO A.424(XI) static conformity (simulated)",
        ship="MV Demonstrator",
        ts_type="Gyrocompass GX-1 (simulated)",
        ts_serial="GX1-0042",
        rs_type="INS/GNSS A (simulated)",
        rs_serial="INSA-0001",
        organisation="heading-gui demo",
        date_start="2024-05-02",
        date_end="2024-05-03",
        place="Alongside, Helsinki (simulated)",
        latitude=IMO_LATITUDE,
        remarks="Simulated data: three 4-hour run-ups, each trimmed by 30 min of settling.",
    )
    project = Project(
        meta=meta,
        settings=Settings.from_dict(IMO_SETTINGS),
        path=(out / "imo_a424.hgtrial").resolve(),
        sensors=[
            SensorEntry("ts", "TS", "ts", meta.ts_type, meta.ts_serial),
            SensorEntry("rs", "RS", "rs", meta.rs_type, meta.rs_serial),
        ],
    )
    for spec, path in zip(IMO_SPECS, files, strict=True):
        project.add_run(spec.name, [path], options={"time": "t", "ts": "ts", "rs": "rs"})
    project.save()
    return files


__all__ = ["IMO_FOLDER", "IMO_SETTINGS", "IMO_SPECS", "imo_targets", "write_imo_trial"]
