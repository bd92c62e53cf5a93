"""Benchmark: the test protocol of a 10-run trial of 4.32 M samples per run (12 h at 100 Hz).

    uv run python tests/benchmarks/bench_report.py [--runs 10] [--hours 12] [--rate 100] [--keep]

Simulation and analysis are timed separately (for reference only); the figure that counts is the
protocol writing, plots included: at most 5 s and at most 2 MB. The analysis holds every run's
series for the plots (as the window does), about 3 GB for the full trial.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

from heading_gui.analysis import analyze_trial
from heading_gui.analysis.settings import Settings
from heading_gui.analysis.simulate import DEMO_SETTINGS, RunSpec, simulate_run
from heading_gui.io.project import Project, TrialMeta
from heading_gui.report.protocol import ProtocolInfo, ensure_app, write_protocol_pdf

TARGET_S = 5.0
TARGET_BYTES = 2 * 1024 * 1024


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--hours", type=float, default=12.0)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--keep", action="store_true", help="keep the PDF (printed path) instead of deleting it")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    runs = [
        simulate_run(RunSpec(f"run{i + 1:02d}", duration_s=args.hours * 3600, rate_hz=args.rate, seed=i))
        for i in range(args.runs)
    ]
    t_sim = time.perf_counter() - t0
    n = runs[0].n_raw
    t0 = time.perf_counter()
    trial = analyze_trial(runs, Settings.from_dict(DEMO_SETTINGS))
    t_analysis = time.perf_counter() - t0
    del runs  # the results keep the preprocessed series the plots need

    ensure_app()  # Qt start-up is not the protocol's cost
    meta = TrialMeta(
        title="Benchmark trial (simulated)",
        ship="MV Benchmark",
        ts_type="GX-1",
        ts_serial="0001",
        rs_type="R-100",
        rs_serial="0002",
        place="simulated",
        date_start="2024-05-01",
    )
    project = Project(meta=meta, settings=trial.settings)
    info = ProtocolInfo(protocol_number="BENCH-1", operator="benchmark")
    folder = Path(tempfile.mkdtemp(prefix="bench_report_"))
    out = folder / "protocol.pdf"
    t0 = time.perf_counter()
    write_protocol_pdf(out, trial, project, info)
    t_write = time.perf_counter() - t0
    size = out.stat().st_size

    ok_t, ok_s = t_write <= TARGET_S, size <= TARGET_BYTES
    print(f"trial: {args.runs} runs × {n:,} samples ({args.hours:g} h at {args.rate:g} Hz)")
    print(f"simulation (reference only): {t_sim:.1f} s; analysis (reference only): {t_analysis:.1f} s")
    print(
        f"protocol writing, plots included: {t_write:.2f} s (target ≤ {TARGET_S:g} s) "
        f"{'PASS' if ok_t else 'FAIL'}"
    )
    print(
        f"PDF size: {size / 1024:.0f} KiB = {size / 1e6:.2f} MB (target ≤ 2 MiB) {'PASS' if ok_s else 'FAIL'}"
    )
    if args.keep:
        print(f"kept: {out}")
    else:
        out.unlink()
        folder.rmdir()
    print("PASS" if ok_t and ok_s else "FAIL")
    return 0 if ok_t and ok_s else 1


if __name__ == "__main__":
    sys.exit(main())
