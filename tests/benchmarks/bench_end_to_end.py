"""The whole path, file to verdict (issue 14): `heading-gui analyze` and the window, against bare reads.

Run:  uv run python tests/benchmarks/bench_end_to_end.py [--rounds 5] [--keep DIR] [--only csv,nmea,gui]

Measured in one run, alternated round by round so that the shared machine's changes of speed hit
every contender alike, best of the rounds each:

- CSV (4.32 M rows, 12 h at 100 Hz, bench_import.make_csv): ``pyarrow.csv.read_csv`` alone, in this
  process, against the `heading-gui analyze --json` subprocess (risk and diagnostics on, the
  defaults) on the big file minus the same on a 10-row file of the same kind (net: the interpreter
  start and the imports every run pays are not the path's). Target: net ≤ 3.0× pyarrow. Also
  printed, like for like: the bare read in a fresh process of its own, net of a 10-row read (this
  machine's VM faults in every page a fresh process touches at ~30 µs each; the in-process read
  reuses the pages of the rounds before).
- NMEA (864 000 sentences with ISO logger stamps, bench_import_nmea.write_log): a per-line loop of
  ``datetime.fromisoformat`` + ``pynmea2.parse(check=True)`` on a 50 000-line slice, scaled to the
  file, against the `analyze` subprocess's net time (big log minus its first 10 lines). Target:
  ≥ 20× faster.
- The window (offscreen, in a subprocess of its own per round): from the file chosen
  (``MainWindow.add_run_files``, as a drop or File → Add runs does) through the import dialog's
  preview and its OK to the overall verdict painted in the results panel, on the big CSV. Target:
  ≤ 2× the CLI's net time on the same file. The window's verdict and D̃x are checked against the
  CLI's JSON.
- Peak memory of the CSV `analyze` child (ru_maxrss, from wait4): against the run's raw arrays
  (t, TS, RS as float64). Target: ≤ 4×. Printed gross and net of the 10-row child's.

Python's bytecode cache matters here: with PYTHONDONTWRITEBYTECODE set and no compiled cache
(uv installs without one by default) every subprocess compiles scipy.stats again (~1 s). Installed
wheels are byte-compiled; so compile once (`uv sync --locked --compile-bytecode`); the benchmark
says which it found. Exits 1 when a target is missed.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

ROWS = 4_320_000
SMALL_ROWS = 10
NORMS = [
    "--sigma-max",
    "0.1",
    "--sigma-ref-max",
    "0.08",
]  # the window's defaults (mainwindow.DEFAULT_SETTINGS)
ROUNDS = 5
CSV_LIMIT = 3.0
NMEA_TARGET = 20.0
GUI_LIMIT = 2.0
MEMORY_LIMIT = 4.0
GUI_TIMEOUT_S = 300.0


# --- subprocesses ---------------------------------------------------------------------------------


#: Runs the command and reports its wall time and peak RSS. A launcher of its own, not this process:
#: a child forked (or vforked) from a process holding a pyarrow table would count that memory in
#: its ru_maxrss until it execs.
_LAUNCHER = """
import os, subprocess, sys, time
with open(sys.argv[1], "wb") as out:
    t0 = time.perf_counter()
    p = subprocess.Popen(sys.argv[2:], stdout=out)
    _, status, usage = os.wait4(p.pid, 0)
    dt = time.perf_counter() - t0
print(dt, usage.ru_maxrss * 1024, usage.ru_utime + usage.ru_stime, os.waitstatus_to_exitcode(status))
"""


def spawn(
    cmd: list[str], env: dict[str, str] | None = None, cwd: Path | None = None
) -> tuple[float, int, str]:
    """Run cmd; (wall seconds, peak RSS in bytes of the child, its stdout). Raises on failure.

    The child's CPU seconds (user + system, all its threads) are added to CPU_SECONDS[cmd]: on a
    shared machine they vary less than the wall time and show the work a change removed."""
    with tempfile.TemporaryDirectory(prefix="heading_bench_out_") as tmp:
        out = Path(tmp) / "stdout"
        p = subprocess.run(
            [sys.executable, "-S", "-c", _LAUNCHER, str(out), *cmd],
            env=env,
            cwd=cwd,
            capture_output=True,
            text=True,
        )
        text = out.read_text("utf-8", "replace") if out.exists() else ""
    fields = p.stdout.split()
    if p.returncode != 0 or len(fields) != 4 or fields[3] != "0":
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{p.stderr}")
    global LAST_CPU
    LAST_CPU = float(fields[2])
    return float(fields[0]), int(fields[1]), text


LAST_CPU = 0.0


#: The bare read in a fresh process of its own, as the `analyze` child is: on this machine's VM a
#: page touched for the first time costs ~30 µs (the host backs it lazily), so the in-process read
#: (whose pool keeps the pages of the rounds before) and a fresh process differ by seconds.
_PYARROW_CHILD = "import sys, pyarrow.csv as c; c.read_csv(sys.argv[1])"


def pyarrow_cmd(path: Path) -> list[str]:
    return [sys.executable, "-c", _PYARROW_CHILD, str(path)]


def analyze_cmd(path: Path, json_out: Path) -> list[str]:
    return [sys.executable, "-m", "heading_gui", "analyze", str(path), *NORMS, "--json", str(json_out)]


# --- the window, in a child process -----------------------------------------------------------------


def gui_child(path: Path, warm_up: str) -> int:
    """Build the window (not timed), choose the file, accept the import dialog once its preview is
    ready, and stop the clock when the overall verdict is painted. Prints one JSON line."""
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    home = Path(tempfile.mkdtemp(prefix="heading_bench_gui_"))
    os.environ["HEADING_GUI_DATA_DIR"] = str(home / "data")
    from PySide6.QtCore import QEventLoop, QSettings, QStandardPaths, QTimer
    from PySide6.QtWidgets import QApplication

    QStandardPaths.setTestModeEnabled(True)
    QSettings.setPath(QSettings.Format.IniFormat, QSettings.Scope.UserScope, str(home / "qsettings"))
    app = QApplication.instance() or QApplication(sys.argv[:1])

    from heading_gui.ui import app as ui_app
    from heading_gui.ui import dialogs, state
    from heading_gui.ui.mainwindow import MainWindow

    state.set_data_dir(home / "data")
    ui_app.configure_application(app)
    dialogs.show_error = lambda *a, **k: print(f"error dialog: {a[1:]}", file=sys.stderr)  # never modal
    w = MainWindow()
    w.resize(1600, 1000)
    w.show()
    app.processEvents()
    thread = None
    if warm_up == "done":  # the user took longer to choose the file than the imports took
        ui_app._warm_up(later_s=0.0)
    elif warm_up == "race":
        thread = ui_app.start_warm_up()  # as run_gui does once the window is built
    label = w.results_panel.verdict_label
    marks: dict[str, float] = {}
    loop = QEventLoop()

    def poll() -> None:
        dlg = w.import_dialog
        if "accepted" not in marks and dlg is not None and dlg.preview_ready and dlg.ok_button.isEnabled():
            marks["preview"] = time.perf_counter()
            dlg.accept()  # the user clicks "Add run" the moment it is enabled
            marks["accepted"] = time.perf_counter()
        if w.result is not None and label.text() != "—":
            label.repaint()  # synchronous: the verdict is on screen when this returns
            marks["shown"] = time.perf_counter()
            loop.quit()

    timer = QTimer()
    timer.setInterval(5)
    timer.timeout.connect(poll)
    t0 = time.perf_counter()
    w.add_run_files([path])  # "file chosen"
    timer.start()
    QTimer.singleShot(int(GUI_TIMEOUT_S * 1000), loop.quit)
    loop.exec()
    if "shown" not in marks:
        print(json.dumps({"error": "no verdict within the timeout"}))
        return 1
    r = w.result
    print(
        json.dumps(
            {
                "seconds": marks["shown"] - t0,
                "preview_s": marks.get("preview", t0) - t0,
                "after_ok_s": marks["shown"] - marks.get("accepted", t0),
                "verdict": r.worst.verdict.value,
                "variance": r.runs[0].variance,
                "n": r.runs[0].n,
                "warm_up_alive": bool(thread is not None and thread.is_alive()),
            }
        )
    )
    sys.stdout.flush()
    w.setWindowModified(False)
    os._exit(0)  # skip the teardown: not part of the path, and the pool threads need not be joined


def gui_cmd(path: Path, warm_up: str) -> list[str]:
    return [sys.executable, str(Path(__file__).resolve()), "--gui-child", str(path), "--warm-up", warm_up]


# --- data -------------------------------------------------------------------------------------------


def make_files(folder: Path, rows: int) -> dict[str, Path]:
    import bench_import
    import bench_import_nmea

    files = {
        "csv": folder / f"e2e_{rows}.csv",
        "csv_small": folder / "e2e_small.csv",
        "log": folder / "e2e_12h.log",
        "log_small": folder / "e2e_small.log",
    }
    if not files["csv"].exists():
        bench_import.make_csv(files["csv"], rows)
    if not files["csv_small"].exists():
        bench_import.make_csv(files["csv_small"], SMALL_ROWS)
    if not files["log"].exists():
        bench_import_nmea.write_log(files["log"])
    if not files["log_small"].exists():
        with open(files["log"], "rb") as fh:
            head = b"".join(fh.readline() for _ in range(SMALL_ROWS))
        files["log_small"].write_bytes(head)
    return files


def bytecode_cached() -> bool:
    import importlib.util

    spec = importlib.util.find_spec("scipy.stats")
    return bool(spec and spec.origin and Path(importlib.util.cache_from_source(spec.origin)).exists())


# --- the benchmark ----------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=ROUNDS)
    ap.add_argument("--rows", type=int, default=ROWS)
    ap.add_argument("--keep", type=Path, default=None, help="folder to keep (and reuse) the generated files")
    ap.add_argument("--only", default="csv,nmea,gui", help="comma-separated subset of csv,nmea,gui")
    ap.add_argument(
        "--warm-up",
        default="race",
        choices=("race", "done", "none", "all"),
        help="the window's import warm-up thread: started as the file is chosen (race, as "
        "`heading-gui FILE` does), finished before (done), not started (none), or each in turn (all)",
    )
    ap.add_argument(
        "--baseline-code",
        type=Path,
        action="append",
        help="a folder holding another heading_gui package (repeatable): its children run beside this "
        "code's, round by round",
    )
    ap.add_argument("--gui-child", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.gui_child is not None:
        return gui_child(args.gui_child, args.warm_up)

    only = set(args.only.split(","))
    modes = ("race", "done", "none") if args.warm_up == "all" else (args.warm_up,)
    cached = "yes" if bytecode_cached() else "NO"
    print(f"python {sys.version.split()[0]}, bytecode cache of scipy.stats: {cached}")
    with tempfile.TemporaryDirectory(prefix="heading_bench_e2e_") as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        files = make_files(folder, args.rows)
        print(
            f"files: {files['csv'].stat().st_size / 1e6:.1f} MB CSV ({args.rows:,} rows), "
            f"{files['log'].stat().st_size / 1e6:.1f} MB NMEA log (ready in {time.perf_counter() - t0:.1f} s)"
        )
        return run_rounds(files, folder, args.rounds, only, modes, args.baseline_code)


def run_rounds(
    files: dict[str, Path],
    folder: Path,
    rounds: int,
    only: set[str],
    modes: tuple[str, ...],
    baseline_code: list[Path] | None = None,
) -> int:
    import bench_import_nmea
    import pyarrow.csv as pacsv

    # The children run in the data folder, so that `-m heading_gui` does not import the package
    # from the current directory; with --baseline-code a second set runs an older copy of the
    # package (PYTHONPATH), round by round beside this one: what a change bought, in one run.
    envs = {"": dict(os.environ)}
    for code in baseline_code or []:
        envs[code.name] = {**os.environ, "PYTHONPATH": str(code.resolve())}
    best: dict[str, float] = {}
    rss: dict[str, int] = {}
    gui_info: dict[str, dict[str, Any]] = {}

    def keep(key: str, value: float) -> None:
        best[key] = min(best.get(key, float("inf")), value)

    def js(k: str, v: str) -> Path:
        return folder / f"out_{k}{'_' + v if v else ''}.json"

    pacsv.read_csv(files["csv"])  # the page cache warm for every contender
    for v, env in envs.items():
        for k in ("csv", "csv_small", "log", "log_small"):
            spawn(analyze_cmd(files[k], js(k, v)), env, folder)  # the same for the children
    for rnd in range(rounds):
        line = [f"round {rnd + 1}:"]
        if "csv" in only:
            t = time.perf_counter()
            table = pacsv.read_csv(files["csv"])
            keep("pyarrow", time.perf_counter() - t)
            del table
            for k in ("csv", "csv_small"):
                dt, peak, _ = spawn(pyarrow_cmd(files[k]), None, folder)
                keep("pyarrow_child_" + k, dt)
                rss["pyarrow_child_" + k] = min(rss.get("pyarrow_child_" + k, 1 << 62), peak)
        if "nmea" in only:
            per = bench_import_nmea.baseline_per_line(files["log"])
            if per is not None:
                keep("pynmea2_per_line", per)
        for v, env in envs.items():
            tag = f"[{v}] " if v else ""
            if "csv" in only:
                for k in ("csv", "csv_small"):
                    dt, peak, _ = spawn(analyze_cmd(files[k], js(k, v)), env, folder)
                    keep(k + v, dt)
                    keep("cpu_" + k + v, LAST_CPU)
                    rss[k + v] = min(rss.get(k + v, 1 << 62), peak)
                net = best["csv" + v] - best["csv_small" + v]
                line.append(f"{tag}CSV net {net:.2f} s / pyarrow {best['pyarrow']:.2f} s")
            if "nmea" in only:
                for k in ("log", "log_small"):
                    dt, _, _ = spawn(analyze_cmd(files[k], js(k, v)), env, folder)
                    keep(k + v, dt)
                    keep("cpu_" + k + v, LAST_CPU)
                line.append(f"{tag}NMEA net {best['log' + v] - best['log_small' + v]:.2f} s")
            if "gui" in only:
                gui_env = {**env, "QT_QPA_PLATFORM": "offscreen"}
                for mode in modes:
                    _, _, out = spawn(gui_cmd(files["csv"], mode), gui_env, folder)
                    info = json.loads(out.strip().splitlines()[-1])
                    if "error" in info:
                        raise RuntimeError(info["error"])
                    key = f"gui_{mode}{v}"
                    if info["seconds"] < best.get(key, float("inf")):
                        gui_info[mode + v] = info
                    keep(key, info["seconds"])
                    line.append(f"{tag}GUI ({mode}) {info['seconds']:.2f} s")
        print("  ".join(line), flush=True)
    ok = True
    for v in envs:
        print(f"== results{f' of the code before ({baseline_code})' if v else ''} (best of the rounds) ==")
        passed = report(files, {k: js(k, v) for k in files}, best, rss, gui_info, only, modes, v)
        ok &= passed or bool(v)  # the targets are this code's
    print("ALL PASS" if ok else "FAILED")
    return 0 if ok else 1


def report(
    files: dict[str, Path],
    js: dict[str, Path],
    best: dict[str, float],
    rss: dict[str, int],
    gui_info: dict[str, dict[str, Any]],
    only: set[str],
    modes: tuple[str, ...],
    v: str = "",
) -> bool:
    ok = True
    net_csv = None
    blob = json.loads(js["csv"].read_text()) if js["csv"].exists() else None
    if "csv" in only:
        net_csv = best["csv" + v] - best["csv_small" + v]
        ratio = net_csv / best["pyarrow"]
        good = ratio <= CSV_LIMIT
        ok &= good
        n = blob["runs"][0]["n"]
        raw = 3 * 8 * n  # t, TS, RS as float64
        print(f"pyarrow.csv.read_csv           : {best['pyarrow']:.3f} s")
        print(
            f"heading-gui analyze, CSV       : {best['csv' + v]:.3f} s - {best['csv_small' + v]:.3f} s "
            f"(10 rows) = {net_csv:.3f} s net; verdict {blob['verdict']}, n = {n:,}"
        )
        print(f"CSV ratio                      : {ratio:.2f}x pyarrow  (limit {CSV_LIMIT})  {_pf(good)}")
        fresh = best["pyarrow_child_csv"] - best["pyarrow_child_csv_small"]
        print(
            f"  like for like, pyarrow in a fresh process too: {best['pyarrow_child_csv']:.3f} s - "
            f"{best['pyarrow_child_csv_small']:.3f} s = {fresh:.3f} s net; ratio {net_csv / fresh:.2f}x "
            f"({_pf(net_csv / fresh <= CSV_LIMIT)}); its peak memory "
            f"{rss['pyarrow_child_csv'] / 2**20:.0f} MiB"
        )
        cpu = best["cpu_csv" + v] - best["cpu_csv_small" + v]
        print(f"  CPU time (user + system), net: {cpu:.3f} s (best of the rounds, all threads)")
        big, small = rss["csv" + v], rss["csv_small" + v]
        gross, net = big / raw, (big - small) / raw
        good = gross <= MEMORY_LIMIT
        ok &= good
        print(
            f"peak memory (ru_maxrss), CSV   : {big / 2**20:.0f} MiB = {gross:.2f}x the raw arrays "
            f"({raw / 2**20:.0f} MiB)  (limit {MEMORY_LIMIT})  {_pf(good)}; net of the 10-row "
            f"child's {small / 2**20:.0f} MiB: {net:.2f}x"
        )
    if "nmea" in only:
        net = best["log" + v] - best["log_small" + v]
        with open(files["log"], "rb") as fh:
            n_lines = sum(1 for _ in fh)
        per = best.get("pynmea2_per_line")
        print(
            f"heading-gui analyze, NMEA      : {best['log' + v]:.3f} s - {best['log_small' + v]:.3f} s "
            f"(10 lines) = {net:.3f} s net; CPU time (user + system) net "
            f"{best['cpu_log' + v] - best['cpu_log_small' + v]:.3f} s"
        )
        if per is None:
            print("NMEA baseline SKIPPED: pynmea2 is not installed")
        else:
            base = per * n_lines
            speed = base / net
            good = speed >= NMEA_TARGET
            ok &= good
            print(
                f"fromisoformat + pynmea2 (scaled): {base:.2f} s for {n_lines:,} lines "
                f"({per * 1e6:.2f} µs/line)"
            )
            print(
                f"NMEA speed-up                  : {speed:.1f}x  (target >= {NMEA_TARGET:.0f})  {_pf(good)}"
            )
    if "gui" in only:
        if net_csv is None:
            print("GUI: no CLI net time in this run (add csv to --only) to compare with")
        for mode in modes:
            info = gui_info[mode + v]
            same = (
                blob is not None
                and info["verdict"] == blob["verdict"]
                and info["variance"] == blob["runs"][0]["variance"]
            )
            ok &= same
            t_gui = best[f"gui_{mode}{v}"]
            text = (
                f"window, file chosen -> verdict: {t_gui:.3f} s (warm-up {mode}; preview "
                f"{info['preview_s']:.2f} s, after OK {info['after_ok_s']:.2f} s; "
                f"{'same verdict and D̃x as the CLI' if same else 'DIFFERENT RESULT FROM THE CLI'})"
            )
            if net_csv is not None:
                r = t_gui / net_csv
                good = r <= GUI_LIMIT
                if mode == modes[0]:
                    ok &= good
                text += f"\n  = {r:.2f}x the CLI's net  (limit {GUI_LIMIT})  {_pf(good)}"
            print(text)
    return ok


def _pf(good: bool) -> str:
    return "PASS" if good else "FAIL"


if __name__ == "__main__":
    sys.exit(main())
