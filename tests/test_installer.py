"""The Linux bundle, built and used as a test engineer would: installer/build_linux.sh builds it and
packs the .tar.gz, the archive is unpacked into a fresh read-only folder, and the bundled executable
runs headless with an empty home and none of the developer's environment (no Python, no venv).

Building takes one to two minutes, so the module runs in CI (CI=true) and, on a developer machine,
only with HEADING_GUI_TEST_BUNDLE=1. The measured build time and sizes are printed in the summary.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import stat
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from heading_gui import __version__

ROOT = Path(__file__).resolve().parent.parent
BUILD_TIMEOUT_S = 30 * 60  # a third of CI's 90 minutes
RUN_TIMEOUT_S = 180
# The issue asks for an unpacked bundle under 250 MB. It is ~240 MB after the trims in
# installer/bundle_filter.py and installer/icu_data.py, with scipy.special the only part of scipy
# the app imports (heading_gui/analysis/numerics.py).
TARGET_MB = 250

pytestmark = [
    pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the Linux bundle builds on Linux only"),
    pytest.mark.skipif(
        os.environ.get("CI", "").lower() not in ("true", "1")
        and os.environ.get("HEADING_GUI_TEST_BUNDLE") != "1",
        reason="builds the bundle (1-2 min): runs in CI (CI=true) or with HEADING_GUI_TEST_BUNDLE=1",
    ),
]


@dataclass
class Bundle:
    folder: Path  # the unpacked heading-gui/ folder
    exe: Path
    tarball: Path
    home: Path  # an empty home for the runs
    work: Path  # where the runs may write
    build_s: float
    unpacked_bytes: int

    def env(self) -> dict[str, str]:
        """A new user's environment: an empty home, no Python anywhere, no display."""
        return {
            "HOME": str(self.home),
            "PATH": "/usr/bin:/bin",
            "LANG": "C.UTF-8",
            "QT_QPA_PLATFORM": "offscreen",
        }

    def run(
        self, *args: str, timeout: float = RUN_TIMEOUT_S
    ) -> tuple[subprocess.CompletedProcess[str], float]:
        t0 = time.monotonic()
        proc = subprocess.run(
            [str(self.exe), *args],
            cwd=self.work,
            env=self.env(),
            capture_output=True,
            text=True,
            timeout=timeout,
        )
        return proc, time.monotonic() - t0


def _tree_bytes(folder: Path) -> int:
    """Unpacked size: the files' bytes, symbolic links not followed (as du -sb counts them)."""
    return sum(p.lstat().st_size for p in folder.rglob("*") if not p.is_dir() or p.is_symlink())


def _say(request: pytest.FixtureRequest, line: str) -> None:
    """Print past pytest's output capture, so that CI's log shows the measured times."""
    capman = request.config.pluginmanager.getplugin("capturemanager")
    if capman is None:
        print(f"[test_installer] {line}")
        return
    with capman.global_and_fixture_disabled():
        print(f"\n[test_installer] {line}", flush=True)


def _set_writable(folder: Path, writable: bool) -> None:
    for p in [folder, *folder.rglob("*")]:
        if p.is_symlink():
            continue
        mode = p.stat().st_mode
        bits = stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH
        os.chmod(p, (mode | stat.S_IWUSR) if writable else (mode & ~bits))


@pytest.fixture(scope="module")
def bundle(tmp_path_factory: pytest.TempPathFactory, request: pytest.FixtureRequest):
    base = tmp_path_factory.mktemp("bundle")
    out = base / "dist"
    env = {**os.environ, "PYTHON": sys.executable}
    t0 = time.monotonic()
    proc = subprocess.run(
        ["bash", str(ROOT / "installer" / "build_linux.sh"), "--out", str(out), "--work", str(base / "work")],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=BUILD_TIMEOUT_S,
    )
    build_s = time.monotonic() - t0
    assert proc.returncode == 0, f"build_linux.sh failed:\n{proc.stdout[-4000:]}\n{proc.stderr[-8000:]}"
    (tarball,) = out.glob(f"heading-gui-{__version__}-linux-*.tar.gz")

    # As a user: unpack the download into a fresh folder, which then is read-only.
    user = base / "user"
    user.mkdir()
    subprocess.run(["tar", "-xzf", str(tarball), "-C", str(user)], check=True, timeout=600)
    folder = user / "heading-gui"
    home, work = base / "home", base / "work-dir"
    home.mkdir()
    work.mkdir()
    b = Bundle(folder, folder / "heading-gui", tarball, home, work, build_s, _tree_bytes(folder))
    _say(
        request,
        f"build_linux.sh took {build_s:.0f} s; bundle {b.unpacked_bytes / 1e6:.0f} MB unpacked, "
        f"{tarball.stat().st_size / 1e6:.0f} MB as {tarball.name}",
    )
    _set_writable(folder, False)
    yield b
    _set_writable(folder, True)  # so that pytest can remove its temporary folders


def test_version(bundle: Bundle, request: pytest.FixtureRequest) -> None:
    proc, seconds = bundle.run("--version")
    _say(request, f"--version answered in {seconds:.2f} s")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"heading-gui {__version__}"


def test_report_on_the_bundled_demo_is_a_valid_pdf(bundle: Bundle, request: pytest.FixtureRequest) -> None:
    import pypdf

    demo = bundle.folder / "_internal" / "resources" / "demo" / "demo.hgtrial"
    assert demo.is_file(), "the demo trial is not in the bundle"
    out = bundle.work / "protocol.pdf"
    proc, seconds = bundle.run("report", str(demo), "-o", str(out))
    _say(request, f"report on the bundled demo took {seconds:.2f} s")
    assert proc.returncode == 0, proc.stderr
    assert "overall verdict BAD, 3 runs" in proc.stdout
    data = out.read_bytes()
    assert data.startswith(b"%PDF-") and b"%%EOF" in data[-1024:]
    reader = pypdf.PdfReader(out)
    assert len(reader.pages) >= 1
    first = " ".join(reader.pages[0].extract_text().split())
    assert "Test protocol" in first
    assert f"heading-gui {__version__}" in first


def test_analyze_reads_the_bundled_demo_runs(bundle: Bundle) -> None:
    demo = bundle.folder / "_internal" / "resources" / "demo"
    out = bundle.work / "demo.json"
    proc, _ = bundle.run("analyze", str(demo / "demo.hgtrial"), "--json", str(out))
    assert proc.returncode == 0, proc.stderr
    result = json.loads(out.read_text(encoding="utf-8"))
    assert [(r["name"], r["verdict"]) for r in result["runs"]] == [
        ("run1", "good"),
        ("run2", "undecided"),
        ("run3", "bad"),
    ]
    # The CSV reader (pyarrow) on its own, with norms given on the command line.
    proc, _ = bundle.run(
        "analyze",
        *(str(demo / f"run{i}.csv") for i in (1, 2, 3)),
        "--sigma-max",
        "0.1",
        "--sigma-ref-max",
        "0.08",
    )
    assert proc.returncode == 0, proc.stderr
    assert "overall" in proc.stdout


def test_window_starts_offscreen_on_the_demo(bundle: Bundle) -> None:
    """The GUI imports every plot and Qt module it needs, copies the demo to the data folder and
    keeps running (no traceback) - the bundle folder itself being read-only."""
    log = bundle.work / "gui.err"
    with open(log, "w") as err:
        proc = subprocess.Popen(
            [str(bundle.exe), "--demo"],
            cwd=bundle.work,
            env=bundle.env(),
            stdout=subprocess.DEVNULL,
            stderr=err,
        )
        try:
            deadline = time.monotonic() + 60
            copied = None
            while time.monotonic() < deadline and proc.poll() is None:
                copied = next(bundle.home.rglob("demo/demo.hgtrial"), None)
                if copied is not None:
                    break
                time.sleep(0.2)
            time.sleep(5)  # the import and the analysis of the three runs
            assert proc.poll() is None, (
                f"the window ended (status {proc.returncode}): {log.read_text()[-4000:]}"
            )
            assert copied is not None, "the demo was not copied to the data folder"
        finally:
            proc.terminate()
            proc.wait(timeout=30)
    errors = log.read_text()
    assert "Traceback" not in errors and not re.search(
        r"(?i)could not (load|find) the qt platform", errors
    ), errors


def test_unpacked_size_under_target(bundle: Bundle) -> None:
    """Guards the trimming: a dropped rule or a new heavy dependency shows here at once."""
    hint = "" if shutil.which("strip") else " (no binutils here: the bundle was not stripped)"
    assert bundle.unpacked_bytes < TARGET_MB * 1e6, f"{bundle.unpacked_bytes / 1e6:.0f} MB{hint}"


def test_bundle_loads_no_unused_scipy_or_pandas(bundle: Bundle) -> None:
    """What the spec leaves out is really absent, and the bundle still works without it."""
    internal = bundle.folder / "_internal"
    assert not (internal / "pandas").exists()
    assert sorted(p.name for p in (internal / "scipy").iterdir() if p.is_dir()) == ["_lib", "special"]
    assert not list((internal / "pyarrow").glob("libparquet*"))
    icu = internal / "PySide6" / "Qt" / "lib" / "libicudata.so.73"
    assert icu.stat().st_size < 8e6, "the ICU data library was not reduced"
