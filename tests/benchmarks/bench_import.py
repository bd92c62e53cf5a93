"""Import speed: read_delimited against pyarrow.csv.read_csv alone, on a 4.32 M-row CSV.

Run:  uv run python tests/benchmarks/bench_import.py [--rows N] [--keep DIR]
The requirement: importing into channels takes at most 1.5 x the time of pyarrow's read_csv on the
same file (best of 3 each, same run, warm page cache). Exits 1 on FAIL. An NMEA section, if
tests/benchmarks/bench_import_nmea.py exists, runs after it through its bench_nmea().
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

ROWS = 4_320_000  # 12 h at 100 Hz
LIMIT = 1.5
REPEATS = 3


def make_csv(path: Path, rows: int = ROWS, seed: int = 1) -> None:
    """t (s, 100 Hz), ts and rs (deg, 6 decimals): about 150 MB for 4.32 M rows."""
    rng = np.random.default_rng(seed)
    t = np.round(np.arange(rows) / 100.0, 2)
    base = np.cumsum(rng.normal(0.0, 0.05, rows)) % 360.0
    rs = np.round(base, 6) % 360.0
    ts = np.round(base + 0.3 + rng.normal(0.0, 0.1, rows), 6) % 360.0
    table = pa.table({"t": t, "ts": ts, "rs": rs})
    with open(path, "wb") as f:
        f.write(b"t,ts,rs\n")
        pacsv.write_csv(table, f, pacsv.WriteOptions(include_header=False, batch_size=65536))


def best_of(fn: Callable[[], Any], repeats: int = REPEATS) -> tuple[float, Any]:
    best, result = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def bench_csv(rows: int = ROWS, keep: Path | None = None) -> bool:
    """Print both timings and the ratio; True when within LIMIT."""
    from heading_gui.io.delimited import read_delimited

    with tempfile.TemporaryDirectory(prefix="heading_bench_") as tmp:
        folder = keep or Path(tmp)
        path = folder / "bench_4p32M.csv"
        if not path.exists():
            t0 = time.perf_counter()
            make_csv(path, rows)
            print(
                f"generated {path.name}: {rows:,} rows, {path.stat().st_size / 1e6:.1f} MB "
                f"in {time.perf_counter() - t0:.1f} s"
            )
        pacsv.read_csv(path)  # warm the page cache for both contenders
        # Alternate the two so a change of machine load between them hits both alike.
        t_arrow = t_ours = float("inf")
        fi = None
        for _ in range(REPEATS):
            t, table = best_of(lambda: pacsv.read_csv(path), 1)
            del table
            t_arrow = min(t_arrow, t)
            t, fi = best_of(lambda: read_delimited(path), 1)
            t_ours = min(t_ours, t)
        counts = [c.count for c in fi.channels]
        assert counts == [rows, rows], counts
        ratio = t_ours / t_arrow
        ok = ratio <= LIMIT
        print(f"pyarrow.csv.read_csv : {t_arrow:.3f} s")
        print(f"read_delimited       : {t_ours:.3f} s  (parser: {fi.details['parser']}, channels {counts})")
        print(f"ratio                : {ratio:.2f}  (limit {LIMIT})  {'PASS' if ok else 'FAIL'}")
        return ok


def _nmea_section() -> Callable[[], Any] | None:
    """bench_nmea() from bench_import_nmea.py beside this file, when that module exists."""
    here = Path(__file__).resolve().parent / "bench_import_nmea.py"
    if not here.exists():
        return None
    spec = importlib.util.spec_from_file_location("bench_import_nmea", here)
    if spec is None or spec.loader is None:
        return None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return getattr(module, "bench_nmea", None)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=ROWS)
    ap.add_argument("--keep", type=Path, default=None, help="folder to keep (and reuse) the generated file")
    args = ap.parse_args(argv)
    print("== delimited text ==")
    ok = bench_csv(args.rows, args.keep)
    bench_nmea = _nmea_section()
    if bench_nmea is not None:
        print("== NMEA ==")
        try:
            result = bench_nmea()
        except ImportError as exc:  # the NMEA reader or loader is not there yet
            print(f"NMEA section skipped: {exc}")
        else:
            passed = result.get("passed") if isinstance(result, dict) else result
            if passed is False:
                ok = False
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
