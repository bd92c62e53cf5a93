"""What the PyInstaller spec leaves out of the heading-gui bundle, and why.

The spec hands its Analysis TOCs (lists of ``(dest_name, src_name, typecode)``) to ``trim``; every
rule below names what it drops, and no binary is edited. Three kinds of rules:

1. Qt plugins: an allow-list per plugin folder (the platforms, themes and image formats the app
   uses); whole folders not listed (eglfs, evdev, tls, sql drivers...) go.
2. Names: the Qt translations (the app is not translated, so Qt's own strings are never looked
   up), pyarrow's Flight, S3 and Parquet-encryption libraries and its C++ headers and sources,
   duplicate copies of the same library under an unversioned name.
3. Linux only: a shared library that the binary-dependency analysis collected *because* a binary
   needed it is dropped when none of the binaries still in the bundle needs it - so the
   GTK/cairo/pango chain of the dropped GTK theme plugin goes with the plugin. Libraries nothing
   needs (Python extensions, Qt plugins, libpython, anything loaded with dlopen) are roots and are
   kept unless a rule above drops them. What a binary needs is read with ``objdump -p``.

``SYSTEM_LIBS`` are taken from the user's system on purpose, because they must match services or
configuration of that system: libcups its CUPS service (printing; bundling the build machine's copy
would drag in its gnutls, krb5 and avahi too; without libcups Qt's CUPS plugin is simply not
loaded), fontconfig and FreeType the system's fonts.conf (an older bundled fontconfig cannot read
a newer system's configuration and finds no fonts), libdbus its D-Bus daemon (bundling it dragged
in the build machine's libsystemd, libgcrypt, liblz4, libzstd), libX11 the X server. Every
desktop Linux has them; they are the libraries AppImage's exclude list leaves to the system too.
"""

from __future__ import annotations

import functools
import os
import posixpath
import re
import subprocess
from collections.abc import Callable, Iterable
from pathlib import PurePosixPath

Entry = tuple[str, str, str]

# --- Qt plugins ---------------------------------------------------------------------------------------

# Plugin folder -> kept plugin names (file name without "lib" and suffix); None keeps the whole folder.
QT_PLUGINS_KEPT: dict[str, frozenset[str] | None] = {
    # xcb (X11), wayland, offscreen (headless reports, tests), windows.
    "platforms": frozenset(
        {"qxcb", "qwayland", "qwayland-generic", "qwayland-egl", "qoffscreen", "qwindows"}
    ),
    # Desktop portal: native file dialogs under GNOME/KDE/Flatpak. Not qgtk3 (drags in GTK, cairo, pango).
    "platformthemes": frozenset({"qxdgdesktopportal"}),
    # PNG is built into QtGui; SVG and ICO for the icon.
    "imageformats": frozenset({"qsvg", "qico"}),
    "iconengines": frozenset({"qsvgicon"}),
    "platforminputcontexts": frozenset(
        {"composeplatforminputcontextplugin", "ibusplatforminputcontextplugin"}
    ),
    "xcbglintegrations": None,
    "wayland-decoration-client": None,
    "wayland-graphics-integration-client": None,
    "wayland-shell-integration": None,
    "printsupport": None,  # File → Print… (CUPS on Linux, the Windows spooler)
    "styles": None,  # the native Windows style
}

SYSTEM_LIBS = frozenset(
    {
        "libcups.so.2",
        "libfontconfig.so.1",
        "libfreetype.so.6",
        "libdbus-1.so.3",
        "libX11.so.6",
        "libX11-xcb.so.1",
    }
)

_DROPPED_NAMES: list[tuple[re.Pattern[str], str]] = [
    (re.compile(r"(^|/)PySide6/(Qt/)?translations/"), "Qt translations (the app is not translated)"),
    (
        re.compile(r"(^|/)(lib)?arrow(_python)?_flight[^/]*$|(^|/)pyarrow/_flight\."),
        "Arrow Flight (network RPC)",
    ),
    (re.compile(r"(^|/)(lib)?arrow_s3[^/]*$"), "Arrow S3 filesystem"),
    (re.compile(r"(^|/)(lib)?arrow_python_parquet_encryption[^/]*$"), "Parquet encryption"),
    (re.compile(r"(^|/)pyarrow/(include|src|tests|includes)/"), "pyarrow C++/Cython headers, sources, tests"),
    (re.compile(r"(^|/)pyarrow/[^/]*\.(pxd|pyx|pxi|h|cc|cpp)$"), "pyarrow Cython/C++ sources"),
    (re.compile(r"(^|/)pyarrow/[^/]*\.lib$"), "pyarrow import libraries (Windows, for linking only)"),
    # Windows: Mesa's software OpenGL (20 MB), a fallback for machines without an OpenGL driver;
    # the app paints with Qt's raster engine and never asks for OpenGL.
    (re.compile(r"(^|/)opengl32sw\.dll$"), "software OpenGL (the app draws without OpenGL)"),
    # The wheel holds libarrow_python.so, .so.2600 and .so.2600.1.0 as three copies; the loader
    # looks for the SONAME (.so.2600) only.
    (re.compile(r"(^|/)pyarrow/lib[^/]*\.so(\.\d+){3}$"), "duplicate of the library under its SONAME"),
    (re.compile(r"(^|/)pyarrow/lib[^/.]*\.so$"), "duplicate of the library under its SONAME"),
]


def _posix(dest: str) -> str:
    return dest.replace("\\", "/")


def qt_plugin_verdict(dest: str) -> bool | None:
    """True/False for a Qt plugin kept/dropped; None when ``dest`` is not a Qt plugin."""
    parts = PurePosixPath(_posix(dest)).parts
    if "PySide6" not in parts or "plugins" not in parts:
        return None
    i = parts.index("plugins")
    if len(parts) != i + 3:  # plugins/<folder>/<file>
        return None
    folder, name = parts[i + 1], parts[i + 2]
    stem = re.sub(r"\.(so|dll|dylib)$", "", name)
    if stem.startswith("lib"):
        stem = stem[3:]
    if folder not in QT_PLUGINS_KEPT:
        return False
    kept = QT_PLUGINS_KEPT[folder]
    return kept is None or stem in kept


def drop_reason(dest: str) -> str | None:
    """Why ``dest`` is left out of the bundle by name, or None when the name rules keep it."""
    p = _posix(dest)
    verdict = qt_plugin_verdict(p)
    if verdict is False:
        return "Qt plugin the app does not use"
    if verdict is True:
        return None
    if PurePosixPath(p).name in SYSTEM_LIBS:
        return "taken from the user's system"
    for pattern, reason in _DROPPED_NAMES:
        if pattern.search(p):
            return reason
    return None


# --- trimming ---------------------------------------------------------------------------------------

Needs = Callable[[str], Iterable[str]]


@functools.cache
def needed_libraries(src: str) -> frozenset[str]:
    """Linux: the libraries the binary ``src`` names as needed (its DT_NEEDED entries), as
    ``objdump -p`` prints them; none for a file that is not an ELF binary. Not ldd, which lists the
    libraries of those libraries too: then whatever libcups needs would look needed by the print
    plugin although libcups itself comes from the user's system. (PyInstaller needs objdump on
    Linux anyway.)"""
    proc = subprocess.run(["objdump", "-p", src], capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        return frozenset()
    return frozenset(
        fields[1] for fields in map(str.split, proc.stdout.splitlines()) if fields[:1] == ["NEEDED"]
    )


def _name(dest: str) -> str:
    return PurePosixPath(_posix(dest)).name


def prune_unneeded(
    binaries: list[Entry], dropped: Iterable[str], needs: Needs = needed_libraries
) -> dict[str, str]:
    """Linux: the shared libraries only needed by binaries that are gone -> reason.

    ``binaries`` is the full TOC, ``dropped`` the destinations already dropped by name.
    """
    gone = set(dropped)
    files = [e for e in binaries if e[2] != "SYMLINK"]
    deps = {dest: set(needs(src)) for dest, src, _ in files}
    needed_by_any = {n for d in deps.values() for n in d}
    by_name: dict[str, list[str]] = {}
    for dest, _, _ in files:
        by_name.setdefault(_name(dest), []).append(dest)
    kept = {dest for dest, _, _ in files if dest not in gone and _name(dest) not in needed_by_any}
    todo = list(kept)
    while todo:
        for lib in deps.get(todo.pop(), ()):
            for dest in by_name.get(lib, []):
                if dest not in kept and dest not in gone:
                    kept.add(dest)
                    todo.append(dest)
    return {dest: "only needed by binaries left out" for dest, _, _ in files if dest not in kept | gone}


def trim(
    binaries: list[Entry], datas: list[Entry], *, linux: bool, needs: Needs = needed_libraries
) -> tuple[list[Entry], list[Entry], list[tuple[str, str]]]:
    """The binaries and datas to bundle, and the (destination, reason) of what was left out."""
    reasons: dict[str, str] = {}
    for dest, _, typecode in [*binaries, *datas]:
        if typecode != "SYMLINK":
            why = drop_reason(dest)
            if why:
                reasons[dest] = why
    if linux:
        reasons.update(prune_unneeded(binaries, reasons, needs))

    def keep(entry: Entry) -> bool:
        dest, src, typecode = entry
        if typecode == "SYMLINK":  # a link into the bundle goes with its target
            return symlink_target(dest, src) not in reasons and drop_reason(dest) is None
        return dest not in reasons

    kept_binaries = [e for e in binaries if keep(e)]
    kept_datas = [e for e in datas if keep(e)]
    return kept_binaries, kept_datas, sorted(reasons.items())


def missing_needed(
    binaries: list[Entry], left_to_system: Callable[[str], bool], needs: Needs = needed_libraries
) -> set[tuple[str, str]]:
    """(binary, library) for each library a binary needs that is neither in the bundle nor one
    ``left_to_system`` accepts (libc, libGL... which PyInstaller never bundles). The spec compares
    it before and after ``trim``: a rule that drops something still needed stops the build."""
    names = {_name(dest) for dest, _, _ in binaries}
    return {
        (dest, lib)
        for dest, src, typecode in binaries
        if typecode != "SYMLINK"
        for lib in needs(src)
        if lib not in names and not left_to_system(lib)
    }


def symlink_target(dest: str, link: str) -> str:
    """The destination a SYMLINK entry points to (its ``src`` is relative to the link's folder)."""
    return posixpath.normpath(posixpath.join(posixpath.dirname(_posix(dest)), _posix(link)))


def bundle_size(toc: Iterable[Entry]) -> int:
    return sum(
        os.path.getsize(src) for _, src, typecode in toc if typecode != "SYMLINK" and os.path.isfile(src)
    )
