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
import stat
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from heading_gui import __version__

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "installer"))
from bundle_filter import QT_PLUGINS_KEPT, SYSTEM_LIBS

ROOT = Path(__file__).resolve().parent.parent
BUILD_TIMEOUT_S = 30 * 60  # a third of CI's 90 minutes
RUN_TIMEOUT_S = 180
# The limits of the bundle (MB = 10^6 bytes). The bundle has all of scipy.stats/optimize (and the
# parts of scipy they import), pandas and python-calamine; it was 409 MB unpacked, 151 MB packed.
UNPACKED_MAX_MB = 450
TARBALL_MAX_MB = 160
# Launch to the window painted with the demo trial analysed, best of WINDOW_RUNS (a shared CI
# machine's slowest start says more about its neighbours than about the bundle).
WINDOW_SHOWN_MAX_S = 2.5
#: Launch to the demo painted with its results. Since the decision risk (its Monte Carlo operating
#: characteristic, about 0.6 s for the demo's four runs here) is computed before the results are
#: shown, this is over the 2.5 s of the window itself (best of 5 on this shared machine: 2.85 s under
#: load, 3.60 s in a fresh-clone CI run); a bound still, so that the whole path cannot grow unseen.
DEMO_ANALYSED_MAX_S = 6.0
WINDOW_RUNS = 5
# What the app imports lazily, where first needed: the bundle must hold it all the same.
RUNTIME_MODULES = ("scipy.special", "scipy.stats", "scipy.optimize", "pandas", "python_calamine", "openpyxl")
DEMO_OPTIONS = ("--sigma-max", "0.1", "--sigma-ref-max", "0.08", "--m", "0.7", "--variant", "C")

pytestmark = [
    pytest.mark.slow,  # a bundle build: `uv run pytest -m slow` (.ci/run, CI), not `uv run pytest`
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

    def env(self, home: Path | None = None, **extra: str) -> dict[str, str]:
        """A new user's environment: an empty home, no Python anywhere, no display."""
        return {
            "HOME": str(home or self.home),
            "PATH": "/usr/bin:/bin",
            "LANG": "C.UTF-8",
            "QT_QPA_PLATFORM": "offscreen",
            **extra,
        }

    def run(
        self, *args: str, timeout: float = RUN_TIMEOUT_S, home: Path | None = None, **extra: str
    ) -> tuple[subprocess.CompletedProcess[str], float]:
        """Run the bundle; returns the process and the seconds from launch to its end."""
        t0 = time.monotonic()
        proc = subprocess.run(
            [str(self.exe), *args],
            cwd=self.work,
            env=self.env(home, **extra),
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


def _dev(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    """The same command run from the source tree (the developer's environment): the reference the
    bundle's output is compared with."""
    env = {**os.environ, "QT_QPA_PLATFORM": "offscreen"}
    proc = subprocess.run(
        [sys.executable, "-m", "heading_gui", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
    )
    assert proc.returncode == 0, proc.stderr
    return proc


def _close(a: object, b: object, path: str = "") -> list[str]:
    """Where two JSON values differ (floats to 1e-9 relative)."""
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            return [f"{path}: keys {sorted(a.keys() ^ b.keys())}"]
        return [d for k in a for d in _close(a[k], b[k], f"{path}.{k}")]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: {len(a)} != {len(b)} items"]
        return [d for i, (x, y) in enumerate(zip(a, b, strict=True)) for d in _close(x, y, f"{path}[{i}]")]
    if isinstance(a, float) and isinstance(b, float):
        return [] if a == pytest.approx(b, rel=1e-9, abs=1e-12) else [f"{path}: {a} != {b}"]
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]


# Of a run's JSON, what the method computes (not the file's name, hash or import report).
RESULT_KEYS = (
    "n", "mean", "variance", "std", "sigma_ts", "criterion5", "criterion6", "confidence_limits",
    "verdict", "preprocessing", "diagnostics",
)  # fmt: skip


def test_version(bundle: Bundle, request: pytest.FixtureRequest) -> None:
    proc, seconds = bundle.run("--version")
    _say(request, f"--version answered in {seconds:.2f} s")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"heading-gui {__version__}"


def test_lazily_imported_modules_are_bundled(bundle: Bundle) -> None:
    """installer/launcher.py imports each module (HEADING_GUI_BUNDLE_IMPORTS) from the bundle."""
    proc, _ = bundle.run(HEADING_GUI_BUNDLE_IMPORTS=" ".join((*RUNTIME_MODULES, "not_a_module")))
    assert proc.returncode == 1, "a missing module must fail the check"
    found = dict(line.split(": ", 1) for line in proc.stdout.splitlines())
    assert found.pop("not_a_module").startswith("MISSING")
    assert sorted(found) == sorted(RUNTIME_MODULES)
    for name, file in found.items():
        assert Path(file).is_relative_to(bundle.folder), f"{name} from {file}, not from the bundle"
    proc, _ = bundle.run(HEADING_GUI_BUNDLE_IMPORTS=" ".join(RUNTIME_MODULES))
    assert proc.returncode == 0, proc.stdout


def test_report_on_the_bundled_demo_is_the_protocol(bundle: Bundle, request: pytest.FixtureRequest) -> None:
    import pypdf

    demo = bundle.folder / "_internal" / "resources" / "demo" / "demo.hgtrial"
    assert demo.is_file(), "the demo trial is not in the bundle"
    out = bundle.work / "protocol.pdf"
    proc, seconds = bundle.run("report", str(demo), "-o", str(out))
    _say(request, f"report on the bundled demo took {seconds:.2f} s")
    assert proc.returncode == 0, proc.stderr
    assert "overall verdict BAD, 4 runs" in proc.stdout
    data = out.read_bytes()
    assert data.startswith(b"%PDF-") and b"%%EOF" in data[-1024:]
    reader = pypdf.PdfReader(out)
    first = " ".join(reader.pages[0].extract_text().split())
    assert "Test protocol" in first
    assert f"heading-gui {__version__}" in first
    # The same protocol from the source tree: as many pages (fonts or plots missing from the
    # bundle would change the layout).
    ref = bundle.work / "protocol-dev.pdf"
    _dev("report", str(ROOT / "resources" / "demo" / "demo.hgtrial"), "-o", str(ref), cwd=bundle.work)
    assert len(reader.pages) == len(pypdf.PdfReader(ref).pages) >= 2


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
        ("run4", "good"),
    ]


def test_excel_and_exponential_drift_as_from_the_source_tree(bundle: Bundle) -> None:
    """An .xlsx run (python-calamine / openpyxl) with the exponential drift removed (a curve fit):
    the bundle gives the numbers the source tree gives for the same run as CSV."""
    import openpyxl

    xlsx = bundle.work / "run1.xlsx"
    wb = openpyxl.Workbook(write_only=True)
    ws = wb.create_sheet("run1")
    with open(ROOT / "resources" / "demo" / "run1.csv", encoding="utf-8") as f:
        ws.append(f.readline().strip().split(","))
        for line in f:
            ws.append([float(x) for x in line.split(",")])
    wb.save(xlsx)
    options = (*DEMO_OPTIONS, "--trim-start", "900", "--detrend", "exp")
    proc, _ = bundle.run("analyze", str(xlsx), *options, "--json", "bundle.json")
    assert proc.returncode == 0, proc.stderr
    _dev(
        "analyze",
        str(ROOT / "resources" / "demo" / "run1.csv"),
        *options,
        "--json",
        "dev.json",
        cwd=bundle.work,
    )
    (got,) = json.loads((bundle.work / "bundle.json").read_text(encoding="utf-8"))["runs"]
    (want,) = json.loads((bundle.work / "dev.json").read_text(encoding="utf-8"))["runs"]
    assert got["preprocessing"]["detrend"] == "exp" and got["preprocessing"]["detrend_params"]
    assert got["verdict"] == "good"
    diffs = _close({k: got[k] for k in RESULT_KEYS}, {k: want[k] for k in RESULT_KEYS})
    assert not diffs, diffs


def test_window_shows_the_demo_quickly(bundle: Bundle, request: pytest.FixtureRequest) -> None:
    """Launch to the window painted with the demo trial analysed (installer/launcher.py prints the
    moment, HEADING_GUI_EXIT_AFTER_SHOWN), as a new user: an empty home, so the demo is first
    copied to the data folder - the bundle folder itself being read-only."""
    window, demo = [], []
    for i in range(WINDOW_RUNS):
        home = bundle.work / f"home-{i}"
        home.mkdir()
        t0 = time.monotonic()
        proc, _ = bundle.run("--demo", home=home, timeout=150, HEADING_GUI_EXIT_AFTER_SHOWN="1")
        assert proc.returncode == 0, f"status {proc.returncode}: {proc.stdout}\n{proc.stderr[-4000:]}"
        assert "Traceback" not in proc.stderr, proc.stderr
        assert not re.search(r"(?i)could not (load|find) the qt platform", proc.stderr), proc.stderr
        marks = dict(line.split() for line in proc.stdout.splitlines() if line.endswith(tuple("0123456789")))
        window.append(float(marks["window-shown"]) - t0)
        demo.append(float(marks["demo-shown"]) - t0)
        assert next(home.rglob("demo/demo.hgtrial"), None) is not None, "the demo was not copied"
    _say(
        request,
        "window shown after " + ", ".join(f"{s:.2f}" for s in window) + " s; with the demo analysed "
        "after " + ", ".join(f"{s:.2f}" for s in demo) + f" s (best {min(demo):.2f} s)",
    )
    # The targets (WINDOW_SHOWN_MAX_S, DEMO_ANALYSED_MAX_S) are reported, not asserted: a test never
    # asserts a wall-clock time (the conventions), and a loaded machine missed 2.5 s by 3 ms.
    assert 0 < min(window) <= min(demo)
    if min(window) > WINDOW_SHOWN_MAX_S or min(demo) > DEMO_ANALYSED_MAX_S:
        _say(request, f"over target: window {WINDOW_SHOWN_MAX_S} s, demo analysed {DEMO_ANALYSED_MAX_S} s")


def test_sizes_within_limits(bundle: Bundle) -> None:
    """A dropped exclude or plugin rule, or a new heavy dependency, shows here at once."""
    assert bundle.unpacked_bytes <= UNPACKED_MAX_MB * 1e6, f"{bundle.unpacked_bytes / 1e6:.0f} MB unpacked"
    packed = bundle.tarball.stat().st_size
    assert packed <= TARBALL_MAX_MB * 1e6, f"{packed / 1e6:.0f} MB packed"


def test_bundle_holds_what_the_app_uses_and_not_what_is_excluded(bundle: Bundle) -> None:
    internal = bundle.folder / "_internal"
    for pkg in (
        "scipy/stats",
        "scipy/optimize",
        "scipy/linalg",
        "scipy/special",
        "pandas",
        "python_calamine",
        "allantools",
        "scipy/signal",  # allantools imports it
    ):
        assert (internal / pkg).is_dir(), f"{pkg} is not bundled"
    assert (internal / "allantools" / "allantools_info.json").is_file()
    # The spec's excludes (installer/heading-gui.spec) and the rules of installer/bundle_filter.py.
    for gone in ("scipy/io", "pandas/tests", "matplotlib", "PySide6/Qt/translations"):
        assert not (internal / gone).exists(), f"{gone} is bundled"
    assert not list((internal / "pyarrow").glob("*flight*"))
    plugins = internal / "PySide6" / "Qt" / "plugins"
    assert {p.name for p in plugins.iterdir()} <= set(QT_PLUGINS_KEPT)
    assert {p.name for p in (plugins / "platforms").iterdir()} >= {"libqoffscreen.so", "libqxcb.so"}
    assert not (plugins / "platformthemes" / "libqgtk3.so").exists()
    # Taken from the user's system; and what only libcups needs goes with it.
    assert not {p.name for p in internal.glob("lib*.so*")} & (
        SYSTEM_LIBS | {"libcups.so.2", "libgnutls.so.30"}
    )
