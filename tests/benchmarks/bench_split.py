"""Splitting a long log into runs costs little more than analysing it as one run (issue 12).

Run:  uv run python tests/benchmarks/bench_split.py [--hours 12] [--rate 100]
A CSV of `hours` at `rate` Hz with three heading columns (gyro, ins2: sensors under test; ins1: the
reference) is written once; then, in this process and on the same file (best of 2 each):

  one run    analyze FILE --ts gyro,ins2 --rs ins1                  (the whole log, one run per TS)
  12 runs    analyze FILE --ts gyro,ins2 --rs ins1 --split every=3600  (12 runs per TS)

both with the import, pairing and analysis (diagnostics on, the decision risk off as in
bench_analysis). The requirement: the 12 runs take at most twice the one run. Also printed: the
same with --windows (12 windows given), the split alone, and both without the import (the files
read once, then paired, cut and analysed: that ratio must be at most 2 as well). Exits 1 on FAIL.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from heading_gui.cli import main

NORMS = ["--sigma-max", "0.1", "--sigma-ref-max", "0.08", "--no-risk"]


def write_log(path: Path, hours: float, rate: float) -> int:
    rng = np.random.default_rng(7)
    n = int(hours * 3600 * rate)
    t = np.arange(n) / rate
    truth = 218.0 + 0.5 * np.sin(t / 40.0) + np.cumsum(rng.normal(0, 0.001, n))
    cols = [
        truth + 0.05 + rng.normal(0, 0.06, n),
        truth + rng.normal(0, 0.04, n),
        truth + rng.normal(0, 0.05, n),
    ]
    with open(path, "w") as fh:
        fh.write("t,gyro,ins1,ins2\n")
        block = 1_000_000
        for i in range(0, n, block):
            part = np.column_stack([t[i : i + block]] + [c[i : i + block] % 360 for c in cols])
            np.savetxt(fh, part, fmt=("%.2f", "%.4f", "%.4f", "%.4f"), delimiter=",")
    return n


def timed(args: list[str], repeats: int = 2) -> float:
    best = float("inf")
    for _ in range(repeats):
        out, err = io.StringIO(), io.StringIO()
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(args)
        best = min(best, time.perf_counter() - t0)
        if code != 0:
            raise SystemExit(f"analyze failed: {err.getvalue()}")
    return best


def main_bench() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--hours", type=float, default=12.0)
    ap.add_argument("--rate", type=float, default=100.0)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "long_log.csv"
        t0 = time.perf_counter()
        n = write_log(path, a.hours, a.rate)
        print(
            f"log: {n:,} rows × 3 sensors, {path.stat().st_size / 1e6:.0f} MB "
            f"({time.perf_counter() - t0:.1f} s)"
        )
        base = [
            "analyze",
            str(path),
            "--time",
            "t",
            "--ts",
            "gyro,ins2",
            "--rs",
            "ins1",
            "--json",
            "-",
            *NORMS,
        ]
        runs = int(a.hours)
        one = timed(base)
        split = timed([*base, "--split", "every=3600"])
        windows = ",".join(f"{k * 3600}-{(k + 1) * 3600}" for k in range(runs))
        win = timed([*base, "--windows", windows])
        # the same without the CSV import (the files read once): pairing, cutting and analysing
        from heading_gui.analysis import Norms, Settings
        from heading_gui.trial import Sensor, analyze_sensors, group_by_sensor, load_source, source_runs

        sensors = [Sensor("gyro", "TS", "gyro"), Sensor("ins2", "TS", "ins2"), Sensor("ins1", "RS", "ins1")]
        src = load_source([path], sensors, time="t")
        settings = Settings(Norms(0.1, 0.08), risk=False)

        def analyse(split: tuple[str, float] | None) -> float:
            best = float("inf")
            for _ in range(2):
                t0 = time.perf_counter()
                got, _ = source_runs(src, sensors[:2], sensors[2], None, split)
                analyze_sensors(group_by_sensor(got, sensors), settings)
                best = min(best, time.perf_counter() - t0)
            return best

        one_a = analyse(None)
        split_a = analyse(("every", 3600.0))
        from heading_gui.analysis.split import split_every

        tt = np.arange(n) / a.rate
        s0 = time.perf_counter()
        split_every(tt, 3600.0)
        split_alone = time.perf_counter() - s0
    ratio = split / one
    print(f"one run per TS:             {one:7.2f} s")
    print(f"{runs} runs per TS (--split):   {split:7.2f} s   ratio {ratio:.2f}")
    print(f"{runs} runs per TS (--windows): {win:7.2f} s   ratio {win / one:.2f}")
    print(f"the split alone:            {split_alone * 1000:7.1f} ms")
    print(f"files read once: one run {one_a:.2f} s, {runs} runs {split_a:.2f} s, ratio {split_a / one_a:.2f}")
    ok = ratio <= 2.0 and win / one <= 2.0 and split_a / one_a <= 2.0
    print(("PASS" if ok else "FAIL") + f": {runs} runs take {ratio:.2f}× one run (limit 2×)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main_bench())
