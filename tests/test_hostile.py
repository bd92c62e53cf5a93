"""Hostile input and races: special files, oversized files, an input swapped while it is imported.

A call that could wait on a special file runs under a hang guard (_without_hanging), so a reader
that waits fails its test instead of hanging the run; no test asserts how fast anything is.
"""

from __future__ import annotations

import hashlib
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from heading_gui.io import loader as loader_mod
from heading_gui.io import model
from heading_gui.io.model import HeadingImportError
from heading_gui.io.pairing import load_run
from heading_gui.io.project import Project, ProjectError, RunEntry

posix_only = pytest.mark.skipif(sys.platform == "win32", reason="FIFOs and /dev are POSIX")


def _csv(offset: float, n: int = 400) -> bytes:
    """A two-sensor CSV whose differences are exactly ``offset`` degrees."""
    rows = ["t,gyro,ref"]
    for i in range(n):
        ref = (10.0 + 0.01 * i) % 360.0
        rows.append(f"{i * 0.1:.1f},{(ref + offset) % 360.0:.6f},{ref:.6f}")
    return ("\n".join(rows) + "\n").encode()


def _nmea(offset: float, n: int = 400) -> bytes:
    lines = []
    for i in range(n):
        stamp = f"2024-05-01T12:{i // 600:02d}:{(i % 600) / 10:04.1f}Z"
        for talker, hdg in (("HE", 20.0 + offset), ("IN", 20.0)):
            body = f"{talker}HDT,{hdg:.3f},T"
            cs = 0
            for ch in body.encode():
                cs ^= ch
            lines.append(f"{stamp} ${body}*{cs:02X}")
    return ("\n".join(lines) + "\n").encode()


#: A call that waits on a special file (a FIFO with no writer, a device) never returns: such a call
#: is failed after this long. A bound for a hang, not a speed requirement (timing: tests/benchmarks/).
HANG_S = 120.0


def _without_hanging(fn, *args):
    """fn(*args) in a daemon thread: its result or its exception; a call still running after HANG_S
    fails the test instead of hanging the test run."""
    out: dict[str, object] = {}

    def work() -> None:
        try:
            out["value"] = fn(*args)
        except BaseException as e:  # handed to the test's thread below
            out["error"] = e

    thread = threading.Thread(target=work, daemon=True)
    thread.start()
    thread.join(HANG_S)
    if thread.is_alive():
        pytest.fail(f"{getattr(fn, '__name__', fn)} is still waiting after {HANG_S:g} s: it blocks")
    if "error" in out:
        raise out["error"]  # type: ignore[misc]
    return out.get("value")


# -- special and oversized files ---------------------------------------------------------------


@posix_only
def test_fifo_is_refused_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "run.csv"
    os.mkfifo(fifo)
    with pytest.raises(HeadingImportError, match=r"run\.csv: is a FIFO"):
        _without_hanging(load_run, [fifo])


@posix_only
@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom"])
def test_symlink_to_a_device_is_refused(tmp_path: Path, device: str) -> None:
    if not os.path.exists(device):
        pytest.skip(f"{device} missing")
    link = tmp_path / "gyro.log"
    link.symlink_to(device)
    with pytest.raises(HeadingImportError, match=r"gyro\.log: is a device"):
        _without_hanging(load_run, [link])


def test_symlink_to_a_regular_file_is_followed(tmp_path: Path) -> None:
    real = tmp_path / "real.csv"
    real.write_bytes(_csv(0.25))
    link = tmp_path / "link.csv"
    try:
        link.symlink_to(real)
    except OSError:
        pytest.skip("no symlinks here")
    loaded = load_run([link])
    assert loaded.run.source["files"][0]["sha256"] == hashlib.sha256(real.read_bytes()).hexdigest()


def test_sparse_huge_file_is_refused_before_any_read(tmp_path: Path) -> None:
    big = tmp_path / "huge.csv"
    with open(big, "wb") as fh:
        fh.truncate(1 << 40)  # 1 TB, sparse: nothing is on disk
    with pytest.raises(HeadingImportError, match=r"huge\.csv: is 1024\.0 GB"):
        _without_hanging(load_run, [big])
    # The project's hash check goes through the same guard.
    p = Project(path=tmp_path / "t.hgtrial")
    p.runs.append(RunEntry("big", ["huge.csv"], ["0" * 64]))
    with pytest.raises(HeadingImportError, match="GB"):
        _without_hanging(p.load_run, p.runs[0])


def test_limit_is_configurable_and_exact(tmp_path: Path) -> None:
    f = tmp_path / "a.csv"
    f.write_bytes(b"x" * 100)
    assert model.read_input("a.csv", f, max_bytes=100).size == 100
    with pytest.raises(HeadingImportError, match="larger than"):
        model.read_input("a.csv", f, max_bytes=99)


def test_folder_is_refused(tmp_path: Path) -> None:
    with pytest.raises(HeadingImportError, match="folder"):
        load_run([tmp_path])


# -- the hash is of the bytes analysed ---------------------------------------------------------


@pytest.mark.parametrize("make", [_csv, _nmea], ids=["csv", "nmea"])
def test_swap_after_read_keeps_old_data_and_old_hash(tmp_path: Path, monkeypatch, make) -> None:
    """The file is replaced between the read and the parse (the hook is the format sniffer, which
    runs after the one read): the run is the old data with the old file's hash."""
    name = "run.csv" if make is _csv else "run.log"
    path = tmp_path / name
    old, new = make(0.25), make(-0.75)
    path.write_bytes(old)
    project = Project(path=tmp_path / "t.hgtrial")
    entry = project.add_run("r", [path])
    assert entry.sha256 == [hashlib.sha256(old).hexdigest()]

    real_sniff = loader_mod.sniff_format

    def swapping_sniff(p, head=None):
        tmp = tmp_path / "swap.tmp"
        tmp.write_bytes(new)
        os.replace(tmp, path)
        return real_sniff(p, head)

    monkeypatch.setattr(loader_mod, "sniff_format", swapping_sniff)
    loaded = project.load_run(entry)
    x = (loaded.run.ts - loaded.run.rs + 180.0) % 360.0 - 180.0
    np.testing.assert_allclose(x, 0.25, atol=1e-9)
    assert loaded.run.source["files"][0]["sha256"] == hashlib.sha256(old).hexdigest()
    assert path.read_bytes() == new  # the swap did happen


def test_swap_before_read_is_refused(tmp_path: Path, monkeypatch) -> None:
    path = tmp_path / "run.csv"
    path.write_bytes(_csv(0.25))
    project = Project(path=tmp_path / "t.hgtrial")
    entry = project.add_run("r", [path])
    real_check = Project._check_present

    def check_then_swap(self, e):
        real_check(self, e)
        path.write_bytes(_csv(-0.75))

    monkeypatch.setattr(Project, "_check_present", check_then_swap)
    with pytest.raises(ProjectError, match=r"run\.csv has changed"):
        project.load_run(entry)


@pytest.mark.parametrize("make", [_csv, _nmea], ids=["csv", "nmea"])
def test_swap_race_never_gives_new_data_with_old_hash(tmp_path: Path, make) -> None:
    """A thread swaps the file back and forth as fast as it can while the project imports it, 100
    times: every import is either refused or the old data under the old hash."""
    name = "run.csv" if make is _csv else "run.log"
    path = tmp_path / name
    old, new = make(0.25, 200), make(-0.75, 200)
    path.write_bytes(old)
    project = Project(path=tmp_path / "t.hgtrial")
    entry = project.add_run("r", [path])
    old_hash = hashlib.sha256(old).hexdigest()
    stop = threading.Event()

    def swapper() -> None:
        a, b = tmp_path / "a.tmp", tmp_path / "b.tmp"
        flip = False
        while not stop.is_set():
            src = a if flip else b
            src.write_bytes(old if flip else new)
            os.replace(src, path)
            flip = not flip

    thread = threading.Thread(target=swapper, daemon=True)
    thread.start()
    outcomes = {"old": 0, "refused": 0}
    try:
        for _ in range(100):
            try:
                loaded = project.load_run(entry)
            except (ProjectError, HeadingImportError):
                outcomes["refused"] += 1
                continue
            x = (loaded.run.ts - loaded.run.rs + 180.0) % 360.0 - 180.0
            assert loaded.run.source["files"][0]["sha256"] == old_hash
            np.testing.assert_allclose(x, 0.25, atol=1e-9)
            outcomes["old"] += 1
    finally:
        stop.set()
        thread.join()
    assert sum(outcomes.values()) == 100


# -- writes --------------------------------------------------------------------------------------


def _hidden_temps(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def test_failed_write_keeps_the_old_file_and_no_temp(tmp_path: Path, monkeypatch) -> None:
    from heading_gui import atomic

    target = tmp_path / "out.json"
    target.write_text("old\n")

    def broken_fsync(fd: int) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic.os, "fsync", broken_fsync)
    with pytest.raises(OSError, match="No space"):
        atomic.write_text_atomic(target, "new\n")
    assert target.read_text() == "old\n"
    assert _hidden_temps(tmp_path) == []


def test_cli_never_reports_success_for_a_failed_write(tmp_path: Path, monkeypatch, capsys) -> None:
    from heading_gui import atomic, cli
    from heading_gui.io.demo import write_demo_trial

    write_demo_trial(tmp_path / "demo")
    out = tmp_path / "protocol.pdf"
    out.write_bytes(b"old protocol")
    real_replace = os.replace

    def failing_replace(src, dst):
        if str(dst) == str(out):
            raise OSError(28, "No space left on device", str(dst))
        return real_replace(src, dst)

    monkeypatch.setattr(atomic.os, "replace", failing_replace)
    code = cli.main(["report", str(tmp_path / "demo" / "demo.hgtrial"), "-o", str(out)])
    captured = capsys.readouterr()
    assert code == 2
    assert "wrote" not in captured.out
    assert "No space left" in captured.err and "protocol.pdf" in captured.err
    assert out.read_bytes() == b"old protocol"
    assert _hidden_temps(tmp_path) == []


@posix_only
@pytest.mark.parametrize("writer", ["json", "demo-data", "report", "project"])
def test_every_writer_refuses_a_read_only_target(tmp_path: Path, capsys, writer: str) -> None:
    """0444 is refused even for root, for whom access() always says writable."""
    from heading_gui import cli
    from heading_gui.io.demo import write_demo_trial
    from heading_gui.io.project import load_project

    write_demo_trial(tmp_path / "demo")
    project = tmp_path / "demo" / "demo.hgtrial"
    target = {
        "json": tmp_path / "out.json",
        "demo-data": tmp_path / "demo2" / "run1.csv",
        "report": tmp_path / "out.pdf",
        "project": tmp_path / "copy.hgtrial",
    }[writer]
    target.parent.mkdir(exist_ok=True)
    target.write_bytes(b"keep me")
    target.chmod(0o444)
    if writer == "project":
        with pytest.raises(PermissionError, match="read-only"):
            load_project(project).save(target)
    else:
        argv = {
            "json": ["analyze", str(project), "--json", str(target)],
            "demo-data": ["demo-data", str(target.parent), "--force"],  # refused even so
            "report": ["report", str(project), "-o", str(target)],
        }[writer]
        assert cli.main(argv) == 2
        err = capsys.readouterr().err
        assert "read-only" in err and target.name in err
    assert target.read_bytes() == b"keep me"


def test_leftover_of_a_killed_save_is_removed(tmp_path: Path) -> None:
    """A save killed between writing its temp file and the rename leaves .NAME.PID.XXXX.tmp;
    the next open of the project (or write of the same file) removes it once that PID is gone."""
    import subprocess

    from heading_gui.io.demo import write_demo_trial
    from heading_gui.io.project import load_project

    write_demo_trial(tmp_path)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True)
    pid = int(dead.stdout)
    leftover = tmp_path / f".demo.hgtrial.{pid}.k2j4.tmp"
    leftover.write_text("{half a project")
    other = tmp_path / f".other.hgtrial.{pid}.k2j4.tmp"
    other.write_text("{")
    mine = tmp_path / f".demo.hgtrial.{os.getpid()}.live.tmp"  # a write in progress: kept
    mine.write_text("{")
    load_project(tmp_path / "demo.hgtrial")
    assert not leftover.exists()
    assert other.exists() and mine.exists()
    from heading_gui.atomic import write_text_atomic

    write_text_atomic(tmp_path / "other.hgtrial", "{}\n")
    assert not other.exists()


# -- outputs never replace inputs ----------------------------------------------------------------

NORMS = ["--sigma-max", "0.1", "--sigma-ref-max", "0.08"]
SMALL_CSV = ["--time", "t", "--ts", "gyro", "--rs", "ref", *NORMS]  # the columns of _csv()


def _tree(folder: Path) -> dict[str, bytes]:
    """Every file under folder and its bytes: what a refused write must leave as it was."""
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


@pytest.mark.parametrize("how", ["run_file", "project", "dotted_path", "hard_link", "symlink"])
def test_analyze_json_never_replaces_an_input(tmp_path: Path, capsys, how: str) -> None:
    from heading_gui import cli
    from heading_gui.io.demo import write_demo_trial

    demo = tmp_path / "demo"
    write_demo_trial(demo)
    (tmp_path / "other").mkdir()
    target = {
        "run_file": demo / "run1.csv",
        "project": demo / "demo.hgtrial",
        "dotted_path": tmp_path / "other" / ".." / "demo" / "." / "run1.csv",
        "hard_link": tmp_path / "other" / "alias.csv",
        "symlink": tmp_path / "other" / "link.csv",
    }[how]
    if how == "hard_link":
        os.link(demo / "run1.csv", target)
    elif how == "symlink":
        target.symlink_to(demo / "run1.csv")
    before = _tree(tmp_path)
    runs = [str(demo / f"run{i}.csv") for i in (1, 2, 3)]
    argvs = [["analyze", str(demo / "demo.hgtrial"), "--json", str(target)]]
    if how != "project":  # the project is no input of an analysis of its run files
        argvs.append(["analyze", *runs, *NORMS, "--json", str(target)])
    for argv in argvs:
        assert cli.main(argv) == 2, argv
        captured = capsys.readouterr()
        assert captured.out == ""
        assert captured.err.count("\n") == 1 and "Traceback" not in captured.err
        assert str(target) in captured.err and "refusing to overwrite an input of the trial" in captured.err
    assert _tree(tmp_path) == before


def test_per_sensor_tables_never_replace_an_input(tmp_path: Path, capsys) -> None:
    """--table t.csv with two sensors under test writes t-gyro.csv and t-ins2.csv: an input of that
    name is refused before anything is written (t-ins2.csv is not written either)."""
    from test_trial import three_column_csv

    from heading_gui import cli

    data = tmp_path / "t-gyro.csv"
    three_column_csv(data)
    before = _tree(tmp_path)
    argv = ["analyze", str(data), "--time", "t", "--rs", "ins1", *NORMS, "--ts", "gyro,ins2"]
    assert cli.main([*argv, "--table", str(tmp_path / "t.csv")]) == 2
    err = capsys.readouterr().err
    assert f"{data}: refusing to overwrite an input of the trial" in err
    assert _tree(tmp_path) == before  # neither table written
    # the same with another name: both tables, the input as it was
    assert cli.main([*argv, "--table", str(tmp_path / "u.csv")]) == 0
    capsys.readouterr()
    assert (tmp_path / "u-gyro.csv").is_file() and (tmp_path / "u-ins2.csv").is_file()
    assert data.read_bytes() == before["t-gyro.csv"]


@pytest.mark.parametrize("exists", [False, True])
def test_json_and_table_naming_one_file_is_refused(tmp_path: Path, capsys, exists: bool) -> None:
    from heading_gui import cli
    from heading_gui.io.demo import write_demo_trial

    write_demo_trial(tmp_path / "demo")
    out = tmp_path / "out.csv"
    if exists:
        out.write_bytes(b"keep me")
    before = _tree(tmp_path)
    code = cli.main(
        ["analyze", str(tmp_path / "demo" / "demo.hgtrial"), "--json", str(out), "--table", str(out)]
    )
    err = capsys.readouterr().err
    assert code == 2 and "--json and --table name the same file" in err and str(out) in err
    assert _tree(tmp_path) == before


def test_demo_data_refuses_a_folder_with_any_of_its_files(tmp_path: Path, capsys) -> None:
    from heading_gui import cli
    from heading_gui.io.demo import demo_targets

    trial = tmp_path / "trial"
    (trial / "three-sensors").mkdir(parents=True)
    (trial / "run3.csv").write_bytes(b"the user's run 3")
    (trial / "three-sensors" / "GYRO.log").write_bytes(b"the user's gyro log")
    (trial / "notes.txt").write_bytes(b"not the demo's")
    before = _tree(trial)
    assert cli.main(["demo-data", str(trial)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "--force" in captured.err
    assert "run3.csv" in captured.err and "three-sensors/GYRO.log" in captured.err
    assert _tree(trial) == before
    # a folder that holds none of them (an empty one, or other files only) is written
    (trial / "run3.csv").unlink()
    (trial / "three-sensors" / "GYRO.log").unlink()
    assert cli.main(["demo-data", str(trial)]) == 0
    capsys.readouterr()
    assert all(p.is_file() for p in demo_targets(trial))
    assert (trial / "notes.txt").read_bytes() == b"not the demo's"
    # --force replaces them
    (trial / "run3.csv").write_bytes(b"the user's run 3")
    assert cli.main(["demo-data", str(trial), "--force"]) == 0
    assert (trial / "run3.csv").read_bytes().startswith(b"t,")


def test_report_refuses_an_input_by_another_name(tmp_path: Path, capsys) -> None:
    from heading_gui import cli
    from heading_gui.io.demo import write_demo_trial

    demo = tmp_path / "demo"
    write_demo_trial(demo)
    os.link(demo / "run2.csv", tmp_path / "protocol.pdf")
    before = _tree(tmp_path)
    for target in (demo / ".." / "demo" / "." / "demo.hgtrial", tmp_path / "protocol.pdf"):
        assert cli.main(["report", str(demo / "demo.hgtrial"), "-o", str(target)]) == 2
        err = capsys.readouterr().err
        assert str(target) in err and "refusing to overwrite an input of the trial" in err
    assert _tree(tmp_path) == before


# -- writes that say what failed -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("where", "code", "cause"),
    [
        ("mkstemp", 28, "No space left on device"),
        ("write", 28, "No space left on device"),
        ("replace", 28, "No space left on device"),
        ("mkstemp", 30, "the file system is read-only"),
        ("mkstemp", 13, "no permission to write"),
    ],
)
def test_a_failed_write_names_the_target_and_the_cause(
    tmp_path: Path, monkeypatch, capsys, where, code, cause
):
    """The error is about out.json, never the hidden .out.json.PID.XXXX.tmp the OS complained about."""
    from heading_gui import atomic, cli

    data = tmp_path / "run.csv"
    data.write_bytes(_csv(0.5))
    out = tmp_path / "out.json"
    out.write_text("old\n")

    def failing(*args, **kw):
        tmp = args[0] if where == "replace" else kw.get("prefix", "") + "XXXX.tmp"
        raise OSError(code, os.strerror(code), str(tmp))

    if where == "mkstemp":
        monkeypatch.setattr(atomic.tempfile, "mkstemp", failing)
    elif where == "replace":
        monkeypatch.setattr(atomic.os, "replace", failing)
    else:
        monkeypatch.setattr(atomic.os, "fsync", failing)
    assert cli.main(["analyze", str(data), *SMALL_CSV, "--json", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == f"heading-gui: error: {out}: cannot write: {cause}" + (
        f" (in the folder {tmp_path})\n" if code == 13 else "\n"
    )
    assert ".tmp" not in err
    assert out.read_text() == "old\n" and _hidden_temps(tmp_path) == []


def test_a_missing_folder_is_said_so(tmp_path: Path, capsys) -> None:
    from heading_gui import cli
    from heading_gui.io.demo import write_demo_trial

    data = tmp_path / "run.csv"
    data.write_bytes(_csv(0.5))
    for opt, name in (("--json", "r.json"), ("--table", "r.csv")):
        target = tmp_path / "no such folder" / name
        assert cli.main(["analyze", str(data), *SMALL_CSV, opt, str(target)]) == 2
        captured = capsys.readouterr()
        assert captured.err == f"heading-gui: error: {target}: the folder {target.parent} does not exist\n"
        assert captured.out == ""  # said before the analysis, not after it
    write_demo_trial(tmp_path / "demo")
    target = tmp_path / "no such folder" / "p.pdf"
    assert cli.main(["report", str(tmp_path / "demo" / "demo.hgtrial"), "-o", str(target)]) == 2
    assert f"{target}: the folder {target.parent} does not exist" in capsys.readouterr().err
    assert not (tmp_path / "no such folder").exists()


@posix_only
def test_character_devices_are_written_directly(tmp_path: Path, capsys) -> None:
    """--json /dev/null is a success (written, not refused as "not a regular file"), and
    /dev/stdout is the standard output, whether a pipe or a file."""
    import subprocess

    data = tmp_path / "run.csv"
    data.write_bytes(_csv(0.5))
    cmd = [sys.executable, "-m", "heading_gui", "analyze", str(data), *SMALL_CSV]
    from heading_gui import cli

    assert cli.main(["analyze", str(data), *SMALL_CSV, "--json", "/dev/null"]) == 0
    captured = capsys.readouterr()
    assert captured.err == "" and "GOOD" in captured.out  # the text table, as with any --json FILE
    piped = subprocess.run([*cmd, "--json", "/dev/stdout"], capture_output=True, text=True, timeout=120)
    assert piped.returncode == 0, piped.stderr
    blob = json.loads(piped.stdout)  # the JSON alone, as with --json -
    assert [r["name"] for r in blob["runs"]] == ["run"] and blob["runs"][0]["mean"] == pytest.approx(0.5)
    to_file = tmp_path / "stdout.txt"
    with open(to_file, "w") as fh:
        redirected = subprocess.run(
            [*cmd, "--json", "/dev/stdout"], stdout=fh, stderr=subprocess.PIPE, timeout=120
        )
    assert redirected.returncode == 0
    assert json.loads(to_file.read_text()) == blob
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "stdout.txt"]  # no temp left


def test_stale_recovery_temps_are_removed_at_the_next_start(tmp_path: Path, gui_home: Path) -> None:
    """Each window writes its own recovery-ID.json: a temp of one killed before its rename is never
    removed by a later write of the same name, so the window's start removes it once its PID is gone."""
    import subprocess

    from heading_gui.ui import state

    dead = int(
        subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True).stdout
    )
    gui_home.mkdir(parents=True, exist_ok=True)
    stale = gui_home / f".recovery-1a2b.json.{dead}.x7q9.tmp"
    stale.write_text("{half a recovery")
    live = gui_home / f".recovery-3c4d.json.{os.getpid()}.k2j4.tmp"  # a write in progress here
    live.write_text("{")
    assert state.orphaned_recoveries() == []
    assert not stale.exists() and live.exists()


# -- saves from two windows ------------------------------------------------------------------------
# Each "window" is a process that saves the same project 400 times through Project.save, the call
# MainWindow._save_to makes: it expects the bytes it last read or wrote, and on a conflict reloads.
# Every save records the token it writes and the token of the file it expected to replace; a
# replacement that was not asked for makes two saves that expected the same token (a fork).

_SAVER = r"""
import hashlib, json, sys, time
from pathlib import Path
from heading_gui.atomic import ChangedOnDisk
from heading_gui.io.project import project_from_dict

path, me, n, go = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3]), Path(sys.argv[4])

def reload():
    data = path.read_bytes()  # one read: the hash and the project are of the same bytes
    return project_from_dict(json.loads(data), path.resolve()), hashlib.sha256(data).hexdigest()

project, identity = reload()
(go.parent / f"ready-{me}").touch()
while not go.exists():
    time.sleep(0.001)
saved, conflicts = [], 0
for i in range(n):
    parent, token = project.meta.remarks, f"{me}-{i}"
    project.meta.remarks, project.meta.title = token, f"after {parent}"
    try:
        project.save(path, expect_sha256=identity)
    except ChangedOnDisk:
        conflicts += 1
        project, identity = reload()
        continue
    identity = project.written.sha256
    saved.append([token, parent])
print(json.dumps({"saved": saved, "conflicts": conflicts}))
"""


@pytest.fixture
def memory_folder(tmp_path: Path):
    """A folder in memory where there is one (/dev/shm): the race is the same as on a disk, whose
    fsync and rename would make the 800 saves take 10 s instead of 2."""
    import shutil
    import tempfile

    shm = Path("/dev/shm")
    if not (shm.is_dir() and os.access(shm, os.W_OK | os.X_OK)):
        yield tmp_path
        return
    folder = Path(tempfile.mkdtemp(prefix="heading-gui-race-", dir=shm))
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def test_two_windows_saving_never_replace_each_other_silently(memory_folder: Path) -> None:
    import subprocess
    from collections import Counter

    from heading_gui.io.demo import write_demo_trial
    from heading_gui.io.project import load_project

    write_demo_trial(memory_folder)
    path = memory_folder / "demo.hgtrial"
    project = load_project(path)
    project.meta.remarks = "start"
    project.save(path)
    go = memory_folder / "go"
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _SAVER, str(path), me, "400", str(go)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for me in ("A", "B")
    ]
    ready = [memory_folder / f"ready-{me}" for me in ("A", "B")]
    deadline = time.monotonic() + 120
    while not all(r.exists() for r in ready) and time.monotonic() < deadline:
        time.sleep(0.01)  # both have read the file: they start saving together
    go.touch()
    results = []
    for p in procs:
        out, err = p.communicate(timeout=240)
        assert p.returncode == 0, err
        results.append(json.loads(out))
    saved = [tuple(s) for r in results for s in r["saved"]]
    conflicts = sum(r["conflicts"] for r in results)
    assert len(saved) + conflicts == 800
    assert conflicts > 0 and all(r["saved"] for r in results)  # the two did race
    forks = {parent: n for parent, n in Counter(parent for _, parent in saved).items() if n > 1}
    assert forks == {}, f"{sum(forks.values()) - len(forks)} silent replacements"
    # and so the saves form one chain from the first file to the one on disk
    child = {parent: token for token, parent in saved}
    chain, at = [], "start"
    while at in child:
        at = child[at]
        chain.append(at)
    assert len(chain) == len(saved)
    assert load_project(path).meta.remarks == chain[-1]
    assert not [p.name for p in memory_folder.iterdir() if p.name.startswith(".demo.hgtrial.")]


# -- Excel bombs -------------------------------------------------------------------------------
# Each bomb is made here, small on disk, and imported in a fresh interpreter, whose own peak memory
# (ru_maxrss) grows by < 300 MB: the parse runs in its reader process (heading_gui.io.excel_child),
# whose peak, through RUSAGE_CHILDREN once the reader has ended, stays under the reader's memory
# limit. calamine aborts its process when an allocation fails: a limit that failed would show here
# as a dead import process or a reader peak over the limit, never as a hung or crashed test run (the
# reader's own time limit, and the 120 s timeout here, bound the time).

import io  # noqa: E402
import json  # noqa: E402
import struct  # noqa: E402
import subprocess  # noqa: E402
import zipfile  # noqa: E402
import zlib  # noqa: E402

from heading_gui.io.excel_child import MEMORY_BYTES  # noqa: E402

_BOMB_CHILD = r"""
import json, resource, sys, time
import numpy, pyarrow, python_calamine  # noqa: F401  (in the baseline: every import costs memory)
from heading_gui.io import excel_child
from heading_gui.io.excel import read_excel
from heading_gui.io.model import HeadingImportError
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
try:
    fi = read_excel(sys.argv[1])
    out = {"ok": True, "channels": {c.name: c.heading.tolist() for c in fi.channels}}
except HeadingImportError as exc:
    out = {"ok": False, "message": str(exc)}
out["seconds"] = time.perf_counter() - t0
scale = 1024 if sys.platform != "darwin" else 1024 * 1024
out["rss_growth_mb"] = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base) / scale
excel_child._close_readers()  # the reader has reaped its children: their peak is in RUSAGE_CHILDREN
out["reader_peak_mb"] = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / scale
print(json.dumps(out))
"""

_RSS_LIMIT_MB = 300.0
_READER_LIMIT_MB = MEMORY_BYTES / 2**20
_OVER_MEMORY = "needs more than the 1.5 GB of memory a workbook's reader may use"


def _import_in_child(path: Path) -> dict:
    proc = subprocess.run(
        [sys.executable, "-c", _BOMB_CHILD, str(path)], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, f"the import process died ({proc.returncode}): {proc.stderr[-2000:]}"
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["rss_growth_mb"] < _RSS_LIMIT_MB, out
    assert out["reader_peak_mb"] < _READER_LIMIT_MB, out  # 0: refused before any reader
    return out


def _refused(path: Path, *words: str) -> str:
    out = _import_in_child(path)
    assert not out["ok"], f"{path.name} was imported: {out}"
    message = out["message"]
    assert message.startswith(path.name + ": "), message
    for w in words:
        assert w in message, message
    return message


def _workbook_members(rows: int = 20) -> dict[str, bytes]:
    import openpyxl

    wb = openpyxl.Workbook()
    ws = wb.active
    ws.title = "Run"
    ws.append(["t", "ts", "rs"])
    for i in range(rows):
        ws.append([i * 0.5, 100.0 + i, 100.5 + i])
    buf = io.BytesIO()
    wb.save(buf)
    z = zipfile.ZipFile(buf)
    return {name: z.read(name) for name in z.namelist()}


def _deflated(data: bytes) -> bytes:
    c = zlib.compressobj(9, zlib.DEFLATED, -15)
    return c.compress(data) + c.flush()


def _repeated_deflate(block: bytes, times: int) -> bytes:
    """A raw deflate stream of ``block`` repeated ``times`` times, made from one compressed copy: after
    a full flush the compressor starts afresh, so every copy of the block compresses the same."""
    c = zlib.compressobj(9, zlib.DEFLATED, -15)
    unit = c.compress(block) + c.flush(zlib.Z_FULL_FLUSH)
    return unit * times + c.flush(zlib.Z_FINISH)


def _zip(members: list[tuple[str, bytes, int, int, int]]) -> bytes:
    """A ZIP archive written field by field, so sizes can be anything: (name, payload as stored,
    method (0 stored, 8 deflated), CRC-32, uncompressed size as declared)."""
    out = io.BytesIO()
    central = []
    for name, payload, method, crc, size in members:
        raw = name.encode()
        offset = out.tell()
        out.write(
            struct.pack(
                "<IHHHHHIIIHH", 0x04034B50, 20, 0, method, 0, 0x21, crc, len(payload), size, len(raw), 0
            )
        )
        out.write(raw + payload)
        central.append(
            struct.pack(
                "<IHHHHHHIIIHHHHHII",
                0x02014B50,
                20,
                20,
                0,
                method,
                0,
                0x21,
                crc,
                len(payload),
                size,
                len(raw),
                0,
                0,
                0,
                0,
                0,
                offset,
            )
            + raw
        )
    start = out.tell()
    for entry in central:
        out.write(entry)
    n = len(central)
    out.write(struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, n, n, out.tell() - start, start, 0))
    return out.getvalue()


def _members_zip(
    members: dict[str, bytes], replace: dict[str, tuple[bytes, int, int]] | None = None
) -> bytes:
    """The workbook's members deflated, some replaced by (raw deflate stream, CRC, declared size)."""
    rows = []
    for name, data in members.items():
        if replace and name in replace:
            payload, crc, size = replace[name]
            rows.append((name, payload, 8, crc, size))
        else:
            rows.append((name, _deflated(data), 8, zlib.crc32(data), len(data)))
    for name, (payload, crc, size) in (replace or {}).items():
        if name not in members:
            rows.append((name, payload, 8, crc, size))
    return _zip(rows)


_BLOCK = b'<row><c t="n"><v>1</v></c><c t="s"><v>0</v></c></row>' * 20_000  # ~1 MB of sheet XML
_BOMB_TIMES = 3_600  # ~3.9 GB once inflated: just below what a 32-bit size field holds


def test_the_bomb_maker_makes_valid_deflate() -> None:
    stream = _repeated_deflate(_BLOCK, 3)
    assert zlib.decompress(stream, -15) == _BLOCK * 3


def test_sheet_xml_bomb_is_refused(tmp_path: Path) -> None:
    members = _workbook_members()
    size = len(_BLOCK) * _BOMB_TIMES
    bomb = _members_zip(
        members, {"xl/worksheets/sheet1.xml": (_repeated_deflate(_BLOCK, _BOMB_TIMES), 0, size)}
    )
    assert len(bomb) < 20e6 and size > 3.5e9
    path = tmp_path / "sheet_bomb.xlsx"
    path.write_bytes(bomb)
    _refused(path, "zip bomb", "unpacks to 3,8")


def test_shared_strings_bomb_is_refused(tmp_path: Path) -> None:
    block = b"<si><t>" + b"a" * 1_000_000 + b"</t></si>"
    size = len(block) * _BOMB_TIMES
    path = tmp_path / "strings_bomb.xlsx"
    path.write_bytes(
        _members_zip(
            _workbook_members(), {"xl/sharedStrings.xml": (_repeated_deflate(block, _BOMB_TIMES), 0, size)}
        )
    )
    _refused(path, "zip bomb")


def test_high_ratio_below_the_absolute_cap_is_refused(tmp_path: Path) -> None:
    """150 MB from ~0.2 MB: under the 1 GiB cap, but 100 times its size above 100 MB."""
    times = 150
    size = len(_BLOCK) * times
    path = tmp_path / "ratio.xlsx"
    path.write_bytes(
        _members_zip(
            _workbook_members(), {"xl/worksheets/sheet1.xml": (_repeated_deflate(_BLOCK, times), 0, size)}
        )
    )
    _refused(path, "zip bomb", "times its size")


def test_forged_small_sizes_are_refused(tmp_path: Path) -> None:
    """The directory says 10 kB, the member inflates to 3.9 GB: calamine's zip reader stops at the
    declared size, and the sheet is refused as corrupt."""
    path = tmp_path / "forged.xlsx"
    forged = (_repeated_deflate(_BLOCK, _BOMB_TIMES), 0x1234, 10_000)
    path.write_bytes(_members_zip(_workbook_members(), {"xl/worksheets/sheet1.xml": forged}))
    _refused(path, "corrupt")


def test_forged_sizes_with_a_matching_crc_are_cut_at_the_declared_size(tmp_path: Path) -> None:
    """The CRC of the first 10 kB matches: the zip reader stops at the declared size all the same."""
    path = tmp_path / "forged_crc.xlsx"
    stream = _repeated_deflate(_BLOCK, _BOMB_TIMES)
    head = zlib.decompressobj(-15).decompress(stream, 10_000)
    path.write_bytes(
        _members_zip(_workbook_members(), {"xl/worksheets/sheet1.xml": (stream, zlib.crc32(head), 10_000)})
    )
    _refused(path, "corrupt")


def test_too_many_members_are_refused(tmp_path: Path) -> None:
    members = _workbook_members()
    rows = [(n, _deflated(d), 8, zlib.crc32(d), len(d)) for n, d in members.items()]
    empty = _deflated(b"")
    rows += [(f"xl/media/pad{i}.bin", empty, 8, 0, 0) for i in range(20_000)]
    path = tmp_path / "members.xlsx"
    path.write_bytes(_zip(rows))
    _refused(path, f"{len(rows):,} members (at most 10,000)".replace(",", "\u202f"))  # thin-space grouping


def test_nested_zip_bomb_is_left_packed(tmp_path: Path) -> None:
    """A zip bomb stored inside the workbook is one more member: copied, never opened; the sheet reads."""
    inner = _zip([("bomb.xml", _repeated_deflate(_BLOCK, _BOMB_TIMES), 8, 0, len(_BLOCK) * _BOMB_TIMES)])
    members = _workbook_members()
    members["xl/embeddings/oleObject1.bin"] = inner
    path = tmp_path / "nested.xlsx"
    path.write_bytes(_members_zip(members))
    out = _import_in_child(path)
    assert out["ok"], out
    assert out["channels"]["ts"] == [100.0 + i for i in range(20)]


def test_duplicate_member_names_are_refused(tmp_path: Path) -> None:
    members = _workbook_members()
    rows = [(n, _deflated(d), 8, zlib.crc32(d), len(d)) for n, d in members.items()]
    sheet = b'<worksheet xmlns="http://schemas.openxmlformats.org/spreadsheetml/2006/main"><sheetData/></worksheet>'
    rows.append(("xl/worksheets/sheet1.xml", _deflated(sheet), 8, zlib.crc32(sheet), len(sheet)))
    path = tmp_path / "twice.xlsx"
    path.write_bytes(_zip(rows))
    _refused(path, "names a member twice")


def _sheet_xml(body: str) -> bytes:
    return (
        '<?xml version="1.0" encoding="UTF-8"?>'
        '<worksheet xmlns="http://schemas.openxmlformats.org/spreadsheetml/2006/main"><sheetData>'
        + body
        + "</sheetData></worksheet>"
    ).encode()


def _rows_xml(n: int, refs: bool = True) -> str:
    out = []
    for i in range(1, n + 1):
        vals = (f"{(i - 1) * 0.5}", f"{99.0 + i}", f"{99.5 + i}")
        if refs:
            cells = "".join(f'<c r="{c}{i + 1}"><v>{v}</v></c>' for c, v in zip("ABC", vals, strict=True))
            out.append(f'<row r="{i + 1}">{cells}</row>')
        else:
            out.append("<row>" + "".join(f"<c><v>{v}</v></c>" for v in vals) + "</row>")
    header = '<row r="1">' + "".join(
        f'<c r="{c}1" t="inlineStr"><is><t>{n}</t></is></c>'
        for c, n in zip("ABC", ("t", "ts", "rs"), strict=True)
    )
    header += "</row>"
    if not refs:
        header = (
            header.replace(' r="1"', "").replace(' r="A1"', "").replace(' r="B1"', "").replace(' r="C1"', "")
        )
    return header + "".join(out)


@pytest.mark.slow  # a big workbook read in its own interpreter
@pytest.mark.parametrize(
    ("extra", "read"),
    [
        ('<row r="1048576"><c r="XFD1048576"><v>1</v></c></row>', False),  # Excel's last cell
        ('<row r="30"><c r="AAAA30"><v>1</v></c></row>', True),  # 30 x 18,279 cells: past XFD, small
        ('<row r="99999999"><c r="A99999999"><v>1</v></c></row>', False),
    ],
)
def test_far_away_cell_is_bounded(tmp_path: Path, extra: str, read: bool) -> None:
    """One cell far away makes the reader allocate every cell up to it (32 bytes each): beyond the
    reader's memory, refused; within it, read like any sheet (Excel's last column is no bound)."""
    members = _workbook_members()
    members["xl/worksheets/sheet1.xml"] = _sheet_xml(_rows_xml(20) + extra)
    path = tmp_path / "far.xlsx"
    path.write_bytes(_members_zip(members))
    if not read:
        _refused(path, _OVER_MEMORY)
        return
    out = _import_in_child(path)
    assert out["ok"], out
    assert out["channels"]["ts"] == [100.0 + i for i in range(20)]


@pytest.mark.slow  # a big workbook read in its own interpreter
def test_cells_without_references_far_away_are_bounded(tmp_path: Path) -> None:
    """Cells and rows without r="..." take the next position: one far row, then 2,000 cells on it
    (40 M cells); the same sheet without that row, and without any reference at all, reads."""
    members = _workbook_members()
    far = '<row r="20000">' + "<c><v>1</v></c>" * 2_000 + "</row>"
    members["xl/worksheets/sheet1.xml"] = _sheet_xml(_rows_xml(20) + far)
    path = tmp_path / "noref.xlsx"
    path.write_bytes(_members_zip(members))
    _refused(path, _OVER_MEMORY)
    # The same sheet without that row, and without any reference at all, reads as it should.
    members["xl/worksheets/sheet1.xml"] = _sheet_xml(_rows_xml(20, refs=False))
    path.write_bytes(_members_zip(members))
    out = _import_in_child(path)
    assert out["ok"], out
    assert out["channels"]["rs"] == [100.5 + i for i in range(20)]


@pytest.mark.slow  # a big workbook read in its own interpreter
def test_xls_far_away_cell_is_refused(tmp_path: Path) -> None:
    """An .xls (not compressed) whose one cell sits at row 65536, column 65536: 4.3 G cells, over the
    reader's memory; the same file with the cell where xlwt put it reads."""
    import xlwt

    wb = xlwt.Workbook()
    ws = wb.add_sheet("Run")
    for c, name in enumerate(("t", "ts", "rs")):
        ws.write(0, c, name)
    for r in range(1, 21):
        for c, v in enumerate((r * 0.5, 100.0 + r, 100.5 + r)):
            ws.write(r, c, v)
    ws.write(200, 200, 1.5)
    buf = io.BytesIO()
    wb.save(buf)
    data = bytearray(buf.getvalue())
    cells = [
        data.find(struct.pack("<HHHH", rtype, size, 200, 200)) for rtype, size in ((0x027E, 10), (0x0203, 14))
    ]
    at = max(cells)
    assert at > 0, "the far cell's record was not found"
    struct.pack_into("<HH", data, at + 4, 0xFFFF, 0xFFFF)
    path = tmp_path / "far.xls"
    path.write_bytes(bytes(data))
    _refused(path, _OVER_MEMORY)
    struct.pack_into("<HH", data, at + 4, 200, 200)  # the cell where xlwt put it: read
    path.write_bytes(bytes(data))
    out = _import_in_child(path)
    assert out["ok"], out


def _ods(extra_rows: str) -> bytes:
    from odf.opendocument import OpenDocumentSpreadsheet
    from odf.table import Table, TableCell, TableRow
    from odf.text import P

    doc = OpenDocumentSpreadsheet()
    table = Table(name="Run")
    doc.spreadsheet.addElement(table)
    for r, row in enumerate([["t", "ts", "rs"], *[[i * 0.5, 100.0 + i, 100.5 + i] for i in range(20)]]):
        tr = TableRow()
        table.addElement(tr)
        for v in row:
            cell = TableCell(valuetype="string") if r == 0 else TableCell(valuetype="float", value=v)
            cell.addElement(P(text=str(v)))
            tr.addElement(cell)
    buf = io.BytesIO()
    doc.write(buf)
    z = zipfile.ZipFile(buf)
    members = {n: z.read(n) for n in z.namelist()}
    members["content.xml"] = members["content.xml"].replace(
        b"</table:table>", extra_rows.encode() + b"</table:table>"
    )
    rows = [
        (n, d, 0, zlib.crc32(d), len(d)) if n == "mimetype" else (n, _deflated(d), 8, zlib.crc32(d), len(d))
        for n, d in members.items()
    ]
    return _zip(rows)


@pytest.mark.slow  # a big workbook read in its own interpreter
@pytest.mark.parametrize(
    "extra",
    [
        '<table:table-row table:number-rows-repeated="1000000"><table:table-cell '
        'table:number-columns-repeated="1000" office:value-type="float" office:value="1"/>'
        "</table:table-row>",
        '<table:table-row table:number-rows-repeated="100000"><table:table-cell '
        'table:number-columns-repeated="10" office:value-type="string"><text:p>'
        + "x" * 1000
        + "</text:p></table:table-cell></table:table-row>",
        '<table:table-row><table:table-cell office:value-type="string"><text:p>'
        '<text:s text:c="900000000"/></text:p></table:table-cell></table:table-row>',
    ],
    ids=["repeated-cells", "repeated-text", "repeated-spaces"],
)
def test_ods_repeat_bombs_are_refused(tmp_path: Path, extra: str) -> None:
    """A billion cells or characters once repeats are expanded: over the reader's memory, or
    refused by calamine itself."""
    path = tmp_path / "repeat.ods"
    path.write_bytes(_ods(extra))
    message = _refused(path)
    assert _OVER_MEMORY in message or "corrupt or unreadable .ods file" in message, message


@pytest.mark.slow  # a big workbook read in its own interpreter
def test_ods_with_the_usual_empty_repeats_reads(tmp_path: Path) -> None:
    """LibreOffice ends a sheet with a million repeated empty rows and columns: not cells."""
    path = tmp_path / "libre.ods"
    path.write_bytes(
        _ods(
            '<table:table-row table:number-rows-repeated="1048555"><table:table-cell '
            'table:number-columns-repeated="1024"/></table:table-row>'
        )
    )
    out = _import_in_child(path)
    assert out["ok"], out
    assert out["channels"]["ts"] == [100.0 + i for i in range(20)]


def _xlsb_far_cell(row: int, col: int, part: str = "worksheets/sheet1.bin") -> bytes:
    """A minimal .xlsb (records written by hand: type and size as 7-bit varints) with cells A1:C3
    and one number at (row, col), 0-based, in the sheet part ``part`` (relative to xl/)."""

    def rec(rtype: int, payload: bytes = b"") -> bytes:
        out = bytearray()
        for v in (rtype, len(payload)):
            while True:
                b, v = v & 0x7F, v >> 7
                out.append(b | (0x80 if v else 0))
                if not v:
                    break
        return bytes(out) + payload

    def wide(text: str) -> bytes:
        return struct.pack("<I", len(text)) + text.encode("utf-16-le")

    book = (
        rec(131)
        + rec(143)
        + rec(156, struct.pack("<II", 0, 1) + wide("rId1") + wide("Run"))
        + rec(144)
        + rec(132)
    )
    sheet = rec(129) + rec(148, struct.pack("<IIII", 0, 1, 0, 2)) + rec(145)
    for r, vals in ((0, (0.0, 1.0, 2.0)), (1, (1.0, 2.0, 3.0)), (2, (2.0, 3.0, 4.0)), (row, None)):
        sheet += rec(0, struct.pack("<IIHBBBI", r, 0, 300, 0, 0, 0, 0))
        for c, v in enumerate(vals) if vals else [(col, 9.0)]:
            sheet += rec(5, struct.pack("<IId", c, 0, v))
    sheet += rec(146) + rec(130)
    rels = (
        '<?xml version="1.0"?><Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships">'
        '<Relationship Id="rId1" Type="http://schemas.openxmlformats.org/officeDocument/2006/relationships/{0}"'
        ' Target="{1}"/></Relationships>'
    )
    members = {
        "[Content_Types].xml": b'<?xml version="1.0"?><Types xmlns="http://schemas.openxmlformats.org/package/'
        b'2006/content-types"><Default Extension="bin" ContentType="application/vnd.ms-excel.sheet.binary.'
        b'macroEnabled.main"/></Types>',
        "_rels/.rels": rels.format("officeDocument", "xl/workbook.bin").encode(),
        "xl/workbook.bin": book,
        "xl/_rels/workbook.bin.rels": rels.format("worksheet", part).encode(),
        "xl/" + part: sheet,
    }
    return _members_zip(members)


@pytest.mark.slow  # a big workbook read in its own interpreter
def test_xlsb_far_away_cell_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "far.xlsb"
    path.write_bytes(_xlsb_far_cell(1_048_575, 16_383))
    _refused(path, _OVER_MEMORY)
    path.write_bytes(_xlsb_far_cell(1_048_575, 16_383, part="data/part7.bin"))
    message = _refused(path)  # a sheet part outside xl/worksheets/: calamine finds no workbook
    assert _OVER_MEMORY in message or "corrupt or unreadable .xlsb file" in message, message
    path.write_bytes(_xlsb_far_cell(9, 2))  # the same workbook with a near cell reads
    out = _import_in_child(path)
    assert out["ok"], out
    assert out["channels"]["col2"] == [1.0, 2.0, 3.0]


@posix_only
def test_import_dialog_preview_refuses_a_fifo(tmp_path: Path) -> None:
    """The preview reads the first bytes on its own: it must not wait on a FIFO either."""
    from heading_gui.ui.dialogs import _read_head

    fifo = tmp_path / "gyro.log"
    os.mkfifo(fifo)
    text = _without_hanging(_read_head, fifo)
    assert text == "(cannot read gyro.log: is a FIFO (named pipe), not a regular file: refused)"


def _strings_bomb(millions: int, seed: int = 1) -> tuple[bytes, int]:
    """A workbook whose sharedStrings.xml holds ``millions`` million one-letter strings (17 bytes
    each, one in eight not an 'a'): it unpacks about 65 times its size, so every bound the app checks
    on the archive passes, and calamine makes a String of each. (bytes, unpacked size)"""
    rng = np.random.default_rng(seed)
    letters = np.where(
        rng.random(1_000_000) < 0.12, rng.integers(ord("b"), ord("z") + 1, 1_000_000), ord("a")
    )
    block = "".join(f"<si><t>{chr(c)}</t></si>" for c in letters).encode()
    head = b'<?xml version="1.0" encoding="UTF-8"?><sst xmlns="http://schemas.openxmlformats.org/spreadsheetml/2006/main">'
    c = zlib.compressobj(9, zlib.DEFLATED, -15)
    first = c.compress(head) + c.flush(zlib.Z_FULL_FLUSH)
    unit = c.compress(block) + c.flush(zlib.Z_FULL_FLUSH)  # after a full flush each copy compresses alike
    stream = first + unit * millions + c.compress(b"</sst>") + c.flush(zlib.Z_FINISH)
    crc = zlib.crc32(head)
    for _ in range(millions):
        crc = zlib.crc32(block, crc)
    crc = zlib.crc32(b"</sst>", crc)
    size = len(head) + len(block) * millions + len(b"</sst>")
    return _members_zip(_workbook_members(), {"xl/sharedStrings.xml": (stream, crc, size)}), size


_PEAK_OF_CHILDREN = r"""
import json, resource, subprocess, sys
proc = subprocess.run(sys.argv[1:], capture_output=True, text=True, timeout=300)
scale = 1024 if sys.platform != "darwin" else 1024 * 1024
peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * scale  # bytes, the largest process
print(json.dumps({"status": proc.returncode, "stderr": proc.stderr, "peak_bytes": peak}))
"""


@pytest.mark.slow  # a big workbook read in its own interpreter
def test_shared_strings_bomb_exits_2_naming_the_file_and_the_limit(tmp_path: Path) -> None:
    """20 M shared strings (340 MB of XML in 5 MB) pass the archive's bounds; with the reader's
    memory set to 700 MB the CLI exits 2 naming the file and that limit, and no process of the
    whole tree (CLI, reader, its child) ever had 700 MB."""
    from heading_gui.io.excel_limits import MAX_RATIO, MAX_UNPACKED_BYTES

    data, size = _strings_bomb(20)
    assert size < MAX_UNPACKED_BYTES and size < MAX_RATIO * len(data), "the bomb must pass the bounds"
    path = tmp_path / "strings.xlsx"
    path.write_bytes(data)
    env = dict(os.environ, HEADING_GUI_WORKBOOK_MEMORY_MB="700")
    cli = [sys.executable, "-m", "heading_gui", "analyze", str(path), "--sigma-max", "0.1"]
    proc = subprocess.run(
        [sys.executable, "-c", _PEAK_OF_CHILDREN, *cli], capture_output=True, text=True, timeout=320, env=env
    )
    out = json.loads(proc.stdout)
    assert out["status"] == 2, out
    assert "strings.xlsx: " in out["stderr"] and "needs more than the 700 MB of memory" in out["stderr"], out
    assert "Traceback" not in out["stderr"], out
    assert 0 < out["peak_bytes"] < 700e6, out
    # The control: the same workbook without the strings reads within the same limit.
    from heading_gui.io.excel import read_excel
    from heading_gui.io.excel_child import ReaderLimits

    path.write_bytes(_members_zip(_workbook_members()))
    fi = read_excel(path, limits=ReaderLimits(memory_bytes=700_000_000))
    assert fi.channel("ts").heading.tolist() == [100.0 + i for i in range(20)]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_AS is enforced on Linux")
def test_demo_analyses_within_a_3_gb_address_space(tmp_path: Path) -> None:
    """Every read once reserved 4 GiB + 1 bytes (a read of n bytes allocates n first): under a 3 GB
    address space even a 100-line CSV was 'not enough memory to read this file'."""
    import resource

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (3_000_000_000, 3_000_000_000))

    folder = tmp_path / "d"
    cli = [sys.executable, "-m", "heading_gui"]
    made = subprocess.run(
        [*cli, "demo-data", str(folder)], capture_output=True, text=True, timeout=300, preexec_fn=limit
    )
    assert made.returncode == 0, made.stderr
    done = subprocess.run(
        [*cli, "analyze", str(folder / "demo.hgtrial"), "--json", "-"],
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=limit,
    )
    assert done.returncode == 0, done.stderr
    verdicts = [r["verdict"] for r in json.loads(done.stdout)["runs"]]
    assert verdicts == ["good", "undecided", "bad", "good"]


def test_a_read_takes_the_size_it_finds_and_reads_on_if_the_file_grew(tmp_path: Path, monkeypatch) -> None:
    """The read is of the size fstat gives (not of the 4 GB limit); a file with more bytes than that
    (it grew, or says 0 as in /proc) is read on to its end, and still refused past the limit."""
    path = tmp_path / "run.csv"
    payload = _csv(0.5, 3000)
    path.write_bytes(payload)
    real_fstat = os.fstat

    class Shrunk:
        def __init__(self, st: os.stat_result) -> None:
            self._st = st
            self.st_size = 100  # as if 100 bytes when opened

        def __getattr__(self, name: str):
            return getattr(self._st, name)

    monkeypatch.setattr(model.os, "fstat", lambda fd: Shrunk(real_fstat(fd)))
    assert model.read_input("run.csv", path).data == payload
    with pytest.raises(HeadingImportError, match=r"run\.csv: larger than the"):
        model.read_input("run.csv", path, max_bytes=len(payload) - 1)
    monkeypatch.undo()
    assert model.read_input("run.csv", path).data == payload
