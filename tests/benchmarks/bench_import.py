"""Import speed: read_delimited against pyarrow.csv.read_csv alone, on a 4.32 M-row CSV.

Run:  uv run python tests/benchmarks/bench_import.py [--rows N] [--keep DIR] [--encodings] [--excel]
The requirement: importing into channels takes at most 1.5 x the time of pyarrow's read_csv on the
same file (best of 3 each, same run, warm page cache). Exits 1 on FAIL. ``--encodings`` adds the same
file in CP1251 and UTF-16 with Cyrillic text in every row (so no row is plain ASCII), each against
read_csv told the encoding; ``--excel`` times a 100 000-row .xlsx through read_excel (calamine)
against the openpyxl reading it replaced (informative, no limit). An NMEA section, if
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


def make_encoded(src: Path, path: Path, codec: str) -> None:
    """``src`` with a Cyrillic 'note' column on every row, saved in ``codec``."""
    text = src.read_text("ascii").splitlines()
    lines = [text[0] + ",примечание"] + [ln + ",курс ок" for ln in text[1:]]
    path.write_bytes(("\n".join(lines) + "\n").encode(codec))


def _ratio(path: Path, arrow_opts: pacsv.ReadOptions | None, rows: int, label: str) -> bool:
    from heading_gui.io.delimited import read_delimited

    pacsv.read_csv(path, read_options=arrow_opts)  # warm the page cache for both contenders
    t_arrow = t_ours = float("inf")
    fi = None
    for _ in range(REPEATS):  # alternated, so a change of machine load hits both alike
        t, table = best_of(lambda: pacsv.read_csv(path, read_options=arrow_opts), 1)
        del table
        t_arrow = min(t_arrow, t)
        t, fi = best_of(lambda: read_delimited(path), 1)
        t_ours = min(t_ours, t)
    counts = [c.count for c in fi.channels]
    assert counts == [rows, rows], counts
    ratio = t_ours / t_arrow
    ok = ratio <= LIMIT
    print(f"[{label}] pyarrow.csv.read_csv : {t_arrow:.3f} s")
    print(
        f"[{label}] read_delimited       : {t_ours:.3f} s  (parser: {fi.details['parser']}, "
        f"encoding {fi.details['encoding']})"
    )
    print(f"[{label}] ratio                : {ratio:.2f}  (limit {LIMIT})  {'PASS' if ok else 'FAIL'}")
    return ok


def bench_encodings(rows: int, keep: Path | None = None) -> bool:
    ok = True
    with tempfile.TemporaryDirectory(prefix="heading_bench_") as tmp:
        folder = keep or Path(tmp)
        src = folder / "bench_src.csv"
        if not src.exists():
            make_csv(src, rows)
        for codec, arrow_codec in (("cp1251", "cp1251"), ("utf-16", "utf-16")):
            path = folder / f"bench_{codec}.csv"
            if not path.exists():
                make_encoded(src, path, codec)
            ok &= _ratio(path, pacsv.ReadOptions(encoding=arrow_codec), rows, codec)
    return ok


def bench_excel(rows: int = 100_000) -> None:
    """read_excel (calamine) against openpyxl read-only iteration, on the same workbook."""
    import io

    import openpyxl

    from heading_gui.io.excel import read_excel

    with tempfile.TemporaryDirectory(prefix="heading_bench_") as tmp:
        path = Path(tmp) / "bench.xlsx"
        wb = openpyxl.Workbook(write_only=True)
        ws = wb.create_sheet("Run")
        ws.append(["t", "ts", "rs"])
        rng = np.random.default_rng(2)
        base = np.cumsum(rng.normal(0.0, 0.05, rows)) % 360.0
        for i in range(rows):
            ws.append([i / 100.0, round(float(base[i] + 0.3) % 360.0, 6), round(float(base[i]), 6)])
        wb.save(path)
        data = path.read_bytes()

        def old() -> int:  # what excel.py did before calamine: openpyxl, read-only, values only
            book = openpyxl.load_workbook(io.BytesIO(data), read_only=True, data_only=True)
            sheet = book[book.sheetnames[0]]
            sheet.reset_dimensions()
            n = len([tuple(r) for r in sheet.iter_rows(min_row=1, values_only=True)])
            book.close()
            return n

        t_old, n = best_of(old)
        t_new, fi = best_of(lambda: read_excel(path, data=data))
        assert n == rows + 1 and [c.count for c in fi.channels] == [rows, rows]
        print(f"[xlsx {rows:,} rows] openpyxl cells only : {t_old:.3f} s")
        print(f"[xlsx {rows:,} rows] read_excel (calamine): {t_new:.3f} s  (x{t_old / t_new:.1f} faster)")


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
    ap.add_argument("--encodings", action="store_true", help="also CP1251 and UTF-16 files")
    ap.add_argument("--excel", action="store_true", help="also a 100 000-row .xlsx, calamine vs openpyxl")
    args = ap.parse_args(argv)
    print("== delimited text ==")
    ok = bench_csv(args.rows, args.keep)
    if args.encodings:
        print("== encodings ==")
        ok &= bench_encodings(args.rows, args.keep)
    if args.excel:
        print("== Excel ==")
        bench_excel()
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
