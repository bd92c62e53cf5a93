"""Hostile input and races: special files, oversized files, an input swapped while it is imported.

Each test is bounded in time (the special files would hang a reader that waits on them), so CI
keeps them.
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
from heading_gui.io.loader import load_run
from heading_gui.io.model import HeadingImportError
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


def _elapsed_under(limit: float):
    class _Timer:
        def __enter__(self):
            self.t0 = time.perf_counter()
            return self

        def __exit__(self, *exc):
            self.dt = time.perf_counter() - self.t0
            assert self.dt < limit, f"took {self.dt:.2f} s (limit {limit} s)"
            return False

    return _Timer()


# -- special and oversized files ---------------------------------------------------------------


@posix_only
def test_fifo_is_refused_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "run.csv"
    os.mkfifo(fifo)
    with _elapsed_under(2.0), pytest.raises(HeadingImportError, match=r"run\.csv: is a FIFO"):
        load_run([fifo])


@posix_only
@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom"])
def test_symlink_to_a_device_is_refused(tmp_path: Path, device: str) -> None:
    if not os.path.exists(device):
        pytest.skip(f"{device} missing")
    link = tmp_path / "gyro.log"
    link.symlink_to(device)
    with _elapsed_under(2.0), pytest.raises(HeadingImportError, match=r"gyro\.log: is a device"):
        load_run([link])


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
    with _elapsed_under(2.0), pytest.raises(HeadingImportError, match=r"huge\.csv: is 1024\.0 GB"):
        load_run([big])
    # The project's hash check goes through the same guard.
    p = Project(path=tmp_path / "t.hgtrial")
    p.runs.append(RunEntry("big", ["huge.csv"], ["0" * 64]))
    with _elapsed_under(2.0), pytest.raises(HeadingImportError, match="GB"):
        p.load_run(p.runs[0])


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
    t0 = time.perf_counter()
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
    assert time.perf_counter() - t0 < 60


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
            "demo-data": ["demo-data", str(target.parent)],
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
