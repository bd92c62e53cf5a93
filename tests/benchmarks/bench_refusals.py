"""Bad input is refused quickly, whatever its size: the timings the tests used to assert.

Run:  uv run python tests/benchmarks/bench_refusals.py
Each refusal is timed against a reference measured in the same run on the same machine (best of 3
each), and the ratio is printed, so a loaded machine slows both alike:

- a project with one million excluded intervals (test_each_bad_field_is_named[one_million_exclusions])
  and one with a 20 MB title, refused, against json.loads of the same file's text (what reading it
  costs at the least): at most LIMIT_PROJECT times (validation stops at the first bad field);
- a 50 MB CSV of a single line and one with a 20 MB line after 100 rows
  (test_single_huge_line_is_refused_quickly, test_huge_line_in_the_middle), refused, against reading
  a valid CSV of 50 MB: at most LIMIT_LINE times (the reader stops at the first long line);
- a sparse 1 TB file refused (test_sparse_huge_file_is_refused_before_any_read) against reading a
  400-row CSV: at most LIMIT_SPARSE times (refused by its size, before any read).

Exits 1 on FAIL.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from heading_gui.io.delimited import read_delimited
from heading_gui.io.demo import write_demo_trial
from heading_gui.io.model import HeadingImportError
from heading_gui.io.pairing import load_run
from heading_gui.io.project import ProjectError, load_project

LIMIT_PROJECT = 3.0
LIMIT_LINE = 1.0
LIMIT_SPARSE = 1.0
REPEATS = 3


def best(fn: Callable[[], Any], repeats: int = REPEATS) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def refused(fn: Callable[[], Any], kind: type[BaseException]) -> Callable[[], None]:
    def call() -> None:
        try:
            fn()
        except kind:
            return
        raise AssertionError("not refused")

    return call


def row(name: str, seconds: float, ref: float, limit: float) -> bool:
    ratio = seconds / ref
    ok = ratio <= limit
    print(
        f"{name:<44} {seconds * 1000:9.1f} ms  ref {ref * 1000:8.1f} ms  ×{ratio:7.2f}  (≤ {limit:g})  "
        f"{'ok' if ok else 'FAIL'}"
    )
    return ok


def main() -> int:
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        write_demo_trial(folder)
        demo = folder / "demo.hgtrial"
        d = json.loads(demo.read_text(encoding="utf-8"))

        many = json.loads(json.dumps(d))
        many["runs"][0]["excluded"] = [[i, i + 0.5] for i in range(1_000_000)]
        (folder / "many.hgtrial").write_text(json.dumps(many), encoding="utf-8")
        ref = best(lambda: json.loads((folder / "many.hgtrial").read_text(encoding="utf-8")))
        t = best(refused(lambda: load_project(folder / "many.hgtrial"), ProjectError))
        ok &= row("project: one million exclusions, refused", t, ref, LIMIT_PROJECT)

        title = json.loads(json.dumps(d))
        title["meta"]["title"] = "X" * 20_000_000
        (folder / "title.hgtrial").write_text(json.dumps(title), encoding="utf-8")
        ref = best(lambda: json.loads((folder / "title.hgtrial").read_text(encoding="utf-8")))
        t = best(refused(lambda: load_project(folder / "title.hgtrial"), ProjectError))
        ok &= row("project: a 20 MB title, refused", t, ref, LIMIT_PROJECT)

        size = 50 * 1024 * 1024
        line = "".join(f"{i * 0.1:.1f},{i % 360}.123456,{i % 360}.654321\n" for i in range(2_000_000))
        valid = folder / "valid.csv"
        valid.write_text("t,ts,rs\n" + line[: size - 8].rsplit("\n", 1)[0] + "\n", encoding="ascii")
        ref_csv = best(lambda: read_delimited(valid))
        huge = folder / "huge.csv"
        huge.write_bytes(b"1" * size)
        t = best(refused(lambda: read_delimited(huge), HeadingImportError))
        ok &= row("CSV: one 50 MB line, refused", t, ref_csv, LIMIT_LINE)
        rows = "".join(f"{i},{i % 360},{i % 360}\n" for i in range(100))
        middle = folder / "middle.csv"
        middle.write_bytes(b"t,ts,rs\n" + rows.encode() + b"1,2," + b"7" * (20 * 1024 * 1024) + b"\n")
        t = best(refused(lambda: read_delimited(middle), HeadingImportError))
        ok &= row("CSV: a 20 MB line after 100 rows, refused", t, ref_csv, LIMIT_LINE)

        small = folder / "small.csv"
        small.write_text("t,ts,rs\n" + "".join(f"{i * 0.1:.1f},10.5,10.25\n" for i in range(400)), "ascii")
        ref_small = best(lambda: load_run([small]))
        sparse = folder / "sparse.csv"
        with open(sparse, "wb") as fh:
            fh.truncate(1 << 40)
        t = best(refused(lambda: load_run([sparse]), HeadingImportError))
        ok &= row("a sparse 1 TB file, refused", t, ref_small, LIMIT_SPARSE)
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
