"""The IMO A.424(XI) demo trial: three simulated 4-hour run-ups of a gyrocompass at 1 Hz, with
its project (latitude set, the conformity switched on), written by ``heading-gui demo-data`` into
``imo-a424/`` beside the main demo, so that the Conformity section can be seen working."""

from __future__ import annotations

from pathlib import Path

from ..analysis.simulate import DEMO_SETTINGS, RunSpec
from .project import TrialMeta

#: The sub-folder of ``heading-gui demo-data DIR`` that holds this trial.
IMO_FOLDER = "imo-a424"
IMO_LATITUDE = 59.9

#: Each run-up settles to its own settle point error (the bias), with correlated noise on top; the
#: spread of the biases (0.30°) is within 0.25°·sec 59.9° = 0.50°.
_RUNUP = {
    "duration_s": 4 * 3600.0,
    "rate_hz": 1.0,
    "sigma_ts": 0.06,
    "sigma_rs": 0.03,
    "transient_tau_s": 300.0,
    "tau_ts_s": 30.0,
}
#: (bias, transient amplitude, start heading) of each run-up
_RUNUPS = ((0.30, 1.5, 355.0), (0.45, -1.2, 90.0), (0.15, 1.0, 200.0))
IMO_SPECS: tuple[RunSpec, ...] = tuple(
    RunSpec(
        f"runup{k}",
        bias=bias,
        transient_amp=transient,
        seed=2700 + k,
        start_heading=heading,
        notes=f"run-up {k}: settles at +{bias:.2f}°",
        **_RUNUP,
    )
    for k, (bias, transient, heading) in enumerate(
        ((0.30, 1.5, 355.0), (0.45, -1.2, 90.0), (0.15, 1.0, 200.0)), 1
    )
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
    from .demo import write_simulated_trial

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
    return write_simulated_trial(
        outdir, IMO_SPECS, meta, IMO_SETTINGS, "imo_a424.hgtrial", IMO_README, lat=IMO_LATITUDE
    )


__all__ = ["IMO_FOLDER", "IMO_SETTINGS", "IMO_SPECS", "imo_targets", "write_imo_trial"]
