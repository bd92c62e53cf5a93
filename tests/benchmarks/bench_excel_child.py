"""A workbook read in its reader process against the same read in this process.

Run:  uv run python tests/benchmarks/bench_excel_child.py [--rows N] [--repeats K]
The requirement: a 100 000-row .xlsx read in the reader process (heading_gui.io.excel_child) costs
at most 1.3 x the same read in this process (best of K each, alternated, the reader started ahead
as the app has it after its first workbook). The first read, which starts the reader, is printed
too (informative). Exits 1 on FAIL.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

LIMIT = 1.3


def make_workbook(path: Path, rows: int, seed: int = 2) -> None:
    """t (s, 100 Hz), ts and rs (deg, 6 decimals), as a logger's export: openpyxl, one sheet."""
    import openpyxl

    wb = openpyxl.Workbook(write_only=True)
    ws = wb.create_sheet("Run")
    ws.append(["t", "ts", "rs"])
    rng = np.random.default_rng(seed)
    base = np.cumsum(rng.normal(0.0, 0.05, rows)) % 360.0
    for i in range(rows):
        ws.append([i / 100.0, round(float(base[i] + 0.3) % 360.0, 6), round(float(base[i]), 6)])
    wb.save(path)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=100_000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    from heading_gui.io import excel_child
    from heading_gui.io.excel import read_excel

    with tempfile.TemporaryDirectory(prefix="heading_bench_") as tmp:
        path = Path(tmp) / "bench.xlsx"
        make_workbook(path, args.rows)
        data = path.read_bytes()
        read_excel(path, data=data, in_process=True)  # this process's imports and caches, warm

        t0 = time.perf_counter()
        first = read_excel(path, data=data)
        t_first = time.perf_counter() - t0

        t_here = t_there = float("inf")
        for _ in range(args.repeats):  # alternated, so a change of machine load hits both alike
            excel_child.wait_for_reader()
            t0 = time.perf_counter()
            there = read_excel(path, data=data)
            t_there = min(t_there, time.perf_counter() - t0)
            t0 = time.perf_counter()
            here = read_excel(path, data=data, in_process=True)
            t_here = min(t_here, time.perf_counter() - t0)
        assert here.report() == there.report() == first.report()
        assert all(
            np.array_equal(a.heading, b.heading) for a, b in zip(here.channels, there.channels, strict=True)
        )
        assert [c.count for c in there.channels] == [args.rows, args.rows]

    ratio = t_there / t_here
    ok = ratio <= LIMIT
    print(f"[xlsx {args.rows:,} rows, {len(data) / 1e6:.1f} MB] in this process        : {t_here:.3f} s")
    print(f"[xlsx {args.rows:,} rows] in the reader process (started): {t_there:.3f} s")
    print(f"[xlsx {args.rows:,} rows] first read, reader started then : {t_first:.3f} s")
    print(f"ratio: {ratio:.2f}  (limit {LIMIT})  {'PASS' if ok else 'FAIL'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
