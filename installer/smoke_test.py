"""Smoke test of a built bundle, run by the release workflow on Linux and Windows:

    uv run python installer/smoke_test.py dist/heading-gui/heading-gui          (Linux)
    uv run python installer/smoke_test.py dist\\heading-gui\\heading-gui-cli.exe  (Windows)

With an empty home and no Python on the PATH, the bundle must say its version, import the modules
the app imports lazily (installer/launcher.py, HEADING_GUI_BUNDLE_IMPORTS), write the protocol of
its demo trial with as many pages as the source tree writes, and show its window on the demo
(offscreen, HEADING_GUI_EXIT_AFTER_SHOWN). Exits 1 with the reason on the first failure.
tests/test_installer.py checks the Linux bundle more closely.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from heading_gui import __version__  # noqa: E402

MODULES = ("scipy.special", "scipy.stats", "scipy.optimize", "pandas", "python_calamine", "openpyxl")
TIMEOUT_S = 300


class SmokeError(Exception):
    pass


def _run(exe: Path, *args: str, home: Path, cwd: Path, **extra: str) -> subprocess.CompletedProcess[str]:
    env = {
        "HOME": str(home),
        "USERPROFILE": str(home),
        "APPDATA": str(home / "AppData" / "Roaming"),
        "LOCALAPPDATA": str(home / "AppData" / "Local"),
        "LANG": "C.UTF-8",
        "QT_QPA_PLATFORM": "offscreen",
        **extra,
    }
    # The system's folders only (Windows needs SystemRoot for its own DLLs); no Python, no venv.
    for name in ("SystemRoot", "SYSTEMROOT", "windir", "TEMP", "TMP"):
        if name in os.environ:
            env[name] = os.environ[name]
    env["PATH"] = os.pathsep.join(
        p for p in ("/usr/bin", "/bin", os.environ.get("SystemRoot", "") + "\\System32") if os.path.isdir(p)
    )
    return subprocess.run(
        [str(exe), *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        errors="replace",
        timeout=TIMEOUT_S,
    )


def _check(proc: subprocess.CompletedProcess[str], what: str) -> None:
    if proc.returncode != 0:
        raise SmokeError(f"{what}: status {proc.returncode}\n{proc.stdout[-3000:]}\n{proc.stderr[-6000:]}")


def smoke_test(exe: Path, work: Path) -> list[str]:
    """Run the checks; returns what was measured, one line each."""
    import pypdf

    lines = []
    home = work / "home"
    home.mkdir()
    proc = _run(exe, "--version", home=home, cwd=work)
    _check(proc, "--version")
    if proc.stdout.strip() != f"heading-gui {__version__}":
        raise SmokeError(f"--version says {proc.stdout.strip()!r}, expected 'heading-gui {__version__}'")
    lines.append(proc.stdout.strip())

    proc = _run(exe, home=home, cwd=work, HEADING_GUI_BUNDLE_IMPORTS=" ".join(MODULES))
    _check(proc, "imports")
    inside = os.path.normcase(str(exe.parent))
    outside = [line for line in proc.stdout.splitlines() if inside not in os.path.normcase(line)]
    if outside or len(proc.stdout.splitlines()) != len(MODULES):
        raise SmokeError(f"modules not imported from the bundle: {outside or proc.stdout}")
    lines.append("imports: " + ", ".join(MODULES))

    demo = exe.parent / "_internal" / "resources" / "demo" / "demo.hgtrial"
    pdf, ref = work / "protocol.pdf", work / "protocol-source.pdf"
    proc = _run(exe, "report", str(demo), "-o", str(pdf), home=home, cwd=work)
    _check(proc, "report on the bundled demo")
    if "overall verdict BAD, 3 runs" not in proc.stdout:
        raise SmokeError(f"report: unexpected summary {proc.stdout!r}")
    source = subprocess.run(
        [
            sys.executable,
            "-m",
            "heading_gui",
            "report",
            str(ROOT / "resources/demo/demo.hgtrial"),
            "-o",
            str(ref),
        ],
        env={**os.environ, "QT_QPA_PLATFORM": "offscreen"},
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )
    _check(source, "report from the source tree")
    pages, want = len(pypdf.PdfReader(pdf).pages), len(pypdf.PdfReader(ref).pages)
    first = " ".join(pypdf.PdfReader(pdf).pages[0].extract_text().split())
    if pages != want or "Test protocol" not in first:
        raise SmokeError(
            f"protocol: {pages} pages (the source tree writes {want}); first page: {first[:200]}"
        )
    lines.append(f"protocol of the demo: {pages} pages, as from the source tree")

    t0 = time.monotonic()
    proc = _run(exe, "--demo", home=work / "home-window", cwd=work, HEADING_GUI_EXIT_AFTER_SHOWN="1")
    _check(proc, "window on the demo")
    marks = dict(line.split() for line in proc.stdout.splitlines() if line.startswith(("window-", "demo-")))
    if "demo-shown" not in marks:
        raise SmokeError(f"window on the demo: not shown\n{proc.stdout}\n{proc.stderr[-4000:]}")
    lines.append(f"window on the demo shown after {float(marks['demo-shown']) - t0:.2f} s")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("exe", type=Path, help="the bundle's executable (Windows: heading-gui-cli.exe)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="heading-gui-smoke-") as tmp:
        try:
            for line in smoke_test(args.exe.resolve(), Path(tmp)):
                print(f"smoke test: {line}", flush=True)
        except (SmokeError, subprocess.TimeoutExpired) as exc:
            print(f"smoke test FAILED: {exc}", file=sys.stderr)
            return 1
    print("smoke test: passed")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
