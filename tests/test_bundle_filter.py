"""installer/bundle_filter.py: the rules that leave files out of the bundle, on hand-made TOCs with
dependency graphs given by hand, and on the real PySide6 wheel of the environment."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "installer"))

import bundle_filter as bf  # noqa: E402

QT = "PySide6/Qt"


def _graph(edges: dict[str, list[str]]):
    """A needs() for TOC entries whose src is the library's own name."""
    return lambda src: edges.get(Path(src).name, [])


def _toc(*names: str) -> list[bf.Entry]:
    return [(name, Path(name).name, "BINARY") for name in names]


@pytest.mark.parametrize(
    ("dest", "reason"),
    [
        (f"{QT}/plugins/platforms/libqxcb.so", None),
        (f"{QT}/plugins/platforms/libqoffscreen.so", None),
        (f"{QT}/plugins/platforms/libqeglfs.so", "Qt plugin the app does not use"),
        (f"{QT}/plugins/platformthemes/libqgtk3.so", "Qt plugin the app does not use"),
        (f"{QT}/plugins/platformthemes/libqxdgdesktopportal.so", None),
        (f"{QT}/plugins/sqldrivers/libqsqlite.so", "Qt plugin the app does not use"),
        (f"{QT}/plugins/printsupport/libcupsprintersupport.so", None),
        ("PySide6\\plugins\\platforms\\qwindows.dll", None),
        ("PySide6\\plugins\\imageformats\\qjpeg.dll", "Qt plugin the app does not use"),
        (f"{QT}/translations/qtbase_de.qm", "Qt translations (the app is not translated)"),
        ("libfontconfig.so.1", "taken from the user's system"),
        ("pyarrow/libarrow_flight.so.2600", "Arrow Flight (network RPC)"),
        ("pyarrow/include/arrow/api.h", "pyarrow C++/Cython headers, sources, tests"),
        ("pyarrow/libarrow.so.2600.1.0", "duplicate of the library under its SONAME"),
        ("pyarrow/libarrow.so.2600", None),
        ("opengl32sw.dll", "software OpenGL (the app draws without OpenGL)"),
        ("scipy/stats/_stats.cpython-311-x86_64-linux-gnu.so", None),
        ("pandas/_libs/lib.cpython-311-x86_64-linux-gnu.so", None),
    ],
)
def test_drop_reason(dest: str, reason: str | None) -> None:
    assert bf.drop_reason(dest) == reason


def test_a_dropped_plugin_takes_the_libraries_only_it_needs() -> None:
    """qgtk3 goes by name; GTK and cairo only it needs go with it, glib which a kept plugin needs
    too stays, and so does a library nothing needs (a root: loaded with dlopen)."""
    toc = _toc(
        f"{QT}/plugins/platformthemes/libqgtk3.so",
        f"{QT}/plugins/platformthemes/libqxdgdesktopportal.so",
        "libgtk-3.so.0",
        "libcairo.so.2",
        "libglib-2.0.so.0",
        "libdlopened.so.1",
    )
    edges = {
        "libqgtk3.so": ["libgtk-3.so.0", "libglib-2.0.so.0"],
        "libgtk-3.so.0": ["libcairo.so.2", "libglib-2.0.so.0"],
        "libqxdgdesktopportal.so": ["libglib-2.0.so.0"],
    }
    binaries, datas, trimmed = bf.trim(toc, [], linux=True, needs=_graph(edges))
    assert dict(trimmed) == {
        f"{QT}/plugins/platformthemes/libqgtk3.so": "Qt plugin the app does not use",
        "libgtk-3.so.0": "only needed by binaries left out",
        "libcairo.so.2": "only needed by binaries left out",
    }
    assert [d for d, _, _ in binaries] == [
        f"{QT}/plugins/platformthemes/libqxdgdesktopportal.so",
        "libglib-2.0.so.0",
        "libdlopened.so.1",
    ]
    assert datas == []
    # Not on Windows: there the name rules only.
    binaries, _, trimmed = bf.trim(toc, [], linux=False, needs=_graph(edges))
    assert [d for d, _ in trimmed] == [f"{QT}/plugins/platformthemes/libqgtk3.so"]


def test_what_a_system_library_needs_is_not_bundled_for_it() -> None:
    """libcups comes from the user's system: gnutls, which only libcups needs, is left out; libz,
    which a kept module needs too, stays."""
    toc = _toc(
        f"{QT}/plugins/printsupport/libcupsprintersupport.so",
        "libcups.so.2",
        "libgnutls.so.30",
        "libz.so.1",
        "zlib.cpython-311-x86_64-linux-gnu.so",
    )
    edges = {
        "libcupsprintersupport.so": ["libcups.so.2"],
        "libcups.so.2": ["libgnutls.so.30", "libz.so.1"],
        "zlib.cpython-311-x86_64-linux-gnu.so": ["libz.so.1"],
    }
    binaries, _, trimmed = bf.trim(toc, [], linux=True, needs=_graph(edges))
    assert dict(trimmed) == {
        "libcups.so.2": "taken from the user's system",
        "libgnutls.so.30": "only needed by binaries left out",
    }
    assert {d for d, _, _ in binaries} == {toc[0][0], "libz.so.1", toc[4][0]}


def test_a_link_goes_with_its_target() -> None:
    toc = [
        *_toc("libgtk-3.so.0", f"{QT}/plugins/platformthemes/libqgtk3.so", "libkept.so.1"),
        ("libgtk-3.so", "libgtk-3.so.0", "SYMLINK"),
        ("libkept.so", "libkept.so.1", "SYMLINK"),
    ]
    edges = {"libqgtk3.so": ["libgtk-3.so.0"]}
    binaries, _, _ = bf.trim(toc, [], linux=True, needs=_graph(edges))
    assert [d for d, _, _ in binaries] == ["libkept.so.1", "libkept.so"]


def test_missing_needed() -> None:
    toc = _toc("a.so", "libb.so.1")
    edges = {"a.so": ["libb.so.1", "libc.so.6", "libgone.so.1"], "libb.so.1": ["libgone.so.1"]}
    missing = bf.missing_needed(toc, left_to_system=lambda n: n == "libc.so.6", needs=_graph(edges))
    assert missing == {("a.so", "libgone.so.1"), ("libb.so.1", "libgone.so.1")}


# --- the real wheel -------------------------------------------------------------------------------

linux_only = pytest.mark.skipif(
    not sys.platform.startswith("linux") or shutil.which("objdump") is None,
    reason="ELF binaries: Linux, with objdump (binutils)",
)
PYSIDE = Path(pytest.importorskip("PySide6").__file__).parent


@linux_only
def test_needed_libraries_are_the_direct_ones() -> None:
    """objdump's DT_NEEDED of the CUPS print plugin: libcups, but not what libcups needs, which
    ldd (all the libraries loaded) lists too."""
    plugin = next((PYSIDE / "Qt" / "plugins" / "printsupport").glob("libcupsprintersupport*.so"))
    needed = bf.needed_libraries(str(plugin))
    assert {"libcups.so.2", "libQt6PrintSupport.so.6", "libQt6Core.so.6"} <= needed
    ldd = subprocess.run(["ldd", str(plugin)], capture_output=True, text=True, check=True).stdout
    loaded = {line.split()[0] for line in ldd.splitlines() if "=>" in line}
    assert needed <= loaded
    libcups = next((line.split("=>")[1].split()[0] for line in ldd.splitlines() if "libcups" in line), None)
    if libcups and libcups != "not":  # the machine has CUPS: what it needs is not the plugin's
        assert bf.needed_libraries(libcups) - needed
    assert bf.needed_libraries(str(ROOT / "README.md")) == frozenset()


@linux_only
def test_the_real_qt_plugins_and_libraries() -> None:
    """The wheel's plugins and Qt libraries as PyInstaller's TOC lists them (the Qt libraries ldd
    finds for the plugins and the modules the app imports): the plugins outside the allow-list go,
    with the Qt libraries only they need (Network: the TLS and network-information plugins, Qml:
    the qmltooling ones), and the libraries the window uses stay."""
    qt = PYSIDE / "Qt"
    modules = [PYSIDE / f"Qt{m}.abi3.so" for m in ("Core", "Gui", "Widgets", "OpenGL", "Svg", "PrintSupport")]
    roots = [*qt.glob("plugins/*/*.so"), *modules]
    libs: set[Path] = set()
    for chunk in (roots[i : i + 50] for i in range(0, len(roots), 50)):
        out = subprocess.run(["ldd", *map(str, chunk)], capture_output=True, text=True).stdout
        found = {Path(os.path.normpath(w)) for w in out.split() if w.startswith("/")}
        libs |= {p for p in found if p.parent == qt / "lib"}
    toc = [(f"PySide6/{p.relative_to(PYSIDE).as_posix()}", str(p), "BINARY") for p in [*roots, *sorted(libs)]]
    binaries, _, trimmed = bf.trim(toc, [], linux=True)
    kept = {Path(d).name for d, _, _ in binaries}
    gone = dict(trimmed)
    assert {"libqxcb.so", "libqoffscreen.so", "libqsvg.so", "libcupsprintersupport.so"} <= kept
    assert {"libQt6Core.so.6", "libQt6Gui.so.6", "libQt6Widgets.so.6", "libQt6XcbQpa.so.6"} <= kept
    assert gone["PySide6/Qt/plugins/platformthemes/libqgtk3.so"] == "Qt plugin the app does not use"
    assert gone["PySide6/Qt/lib/libQt6Network.so.6"] == "only needed by binaries left out"
    assert {Path(d).parts[3] for d in gone if "/plugins/" in d} >= {
        "tls",
        "sqldrivers",
        "egldeviceintegrations",
    }
