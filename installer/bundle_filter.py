"""What the PyInstaller spec leaves out of the heading-gui bundle, and why.

The spec hands its Analysis TOCs (lists of ``(dest_name, src_name, typecode)``) to ``trim``; every
rule below names what it drops. Three kinds of rules:

1. Qt plugins: an allow-list per plugin folder (the platforms, themes and image formats the app
   uses); whole folders not listed (eglfs, evdev, tls, sql drivers...) go.
2. Names: the Qt translations (the app is not translated, so Qt's own strings are never looked
   up), pyarrow's Flight, S3 and Parquet-encryption libraries and its C++ headers and sources,
   duplicate copies of the same library under an unversioned name.
3. Linux only: a shared library that the binary-dependency analysis collected *because* a binary
   needed it (DT_NEEDED) is dropped when none of the binaries still in the bundle needs it - so
   the GTK/cairo/pango chain of the dropped GTK theme plugin goes with the plugin, and so on.
   Libraries nothing needed (Python extensions, Qt plugins, libpython, anything loaded with
   dlopen) are roots and are kept unless a rule above drops them.

``SYSTEM_LIBS`` are taken from the user's system on purpose, because they must match services or
configuration of that system: libcups its CUPS service (printing; bundling the build machine's copy
would drag in its gnutls, krb5 and avahi too; without libcups Qt's CUPS plugin is simply not
loaded), fontconfig and FreeType the system's fonts.conf (an older bundled fontconfig cannot read
a newer system's configuration and finds no fonts), libdbus its D-Bus daemon (bundling it dragged
in the build machine's libsystemd, libgcrypt, liblz4, libzstd), libX11 the X server. Every
desktop Linux has them; they are the libraries AppImage's exclude list leaves to the system too.

Only the standard library is used: the spec imports this module inside PyInstaller's process.
"""

from __future__ import annotations

import mmap
import os
import posixpath
import re
import shutil
import struct
import subprocess
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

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


# --- ELF files ------------------------------------------------------------------------------------


@dataclass
class ElfInfo:
    needed: list[str]
    has_symtab: bool  # a symbol table that strip can remove
    loads: list[tuple[int, int, int]]  # PT_LOAD (file offset, virtual address, alignment)
    dynamic: tuple[int, int] | None = None  # PT_DYNAMIC (file offset, size)
    dyn_fmt: str = "<qQ"
    needed_by_offset: dict[int, str] = field(default_factory=dict)  # DT_NEEDED value -> name

    @property
    def loads_aligned(self) -> bool:
        """What the dynamic loader checks ("ELF load command address/offset not page-aligned")."""
        return all(align <= 1 or (vaddr - offset) % align == 0 for offset, vaddr, align in self.loads)


def elf_info(path: str | os.PathLike[str]) -> ElfInfo | None:
    """DT_NEEDED, symbol table and load segments of an ELF file; None when it is not one."""
    try:
        with open(path, "rb") as f:
            head = f.read(64)
            if len(head) < 52 or head[:4] != b"\x7fELF":
                return None
            with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as m:
                return _parse_elf(m, head)
    except (OSError, ValueError, struct.error):
        return None


def elf_needed(path: str | os.PathLike[str]) -> list[str] | None:
    info = elf_info(path)
    return None if info is None else info.needed


def _parse_elf(m: mmap.mmap | bytes | bytearray, head: bytes) -> ElfInfo:
    is64 = head[4] == 2
    e = "<" if head[5] == 1 else ">"
    if is64:
        (phoff,) = struct.unpack_from(e + "Q", head, 32)
        (shoff,) = struct.unpack_from(e + "Q", head, 40)
        phentsize, phnum, shentsize, shnum = struct.unpack_from(e + "HHHH", head, 54)
        ph_fmt, dyn_fmt = e + "IIQQQQQQ", e + "qQ"
    else:
        (phoff,) = struct.unpack_from(e + "I", head, 28)
        (shoff,) = struct.unpack_from(e + "I", head, 32)
        phentsize, phnum, shentsize, shnum = struct.unpack_from(e + "HHHH", head, 42)
        ph_fmt, dyn_fmt = e + "IIIIIIII", e + "iI"
    loads: list[tuple[int, int, int, int]] = []  # (offset, vaddr, align, filesz)
    dynamic: tuple[int, int] | None = None
    for k in range(phnum):
        fields = struct.unpack_from(ph_fmt, m, phoff + k * phentsize)
        if is64:
            p_type, _flags, p_offset, p_vaddr, _paddr, p_filesz, _memsz, p_align = fields
        else:
            p_type, p_offset, p_vaddr, _paddr, p_filesz, _memsz, _flags, p_align = fields
        if p_type == 1:
            loads.append((p_offset, p_vaddr, p_align, p_filesz))
        elif p_type == 2:
            dynamic = (p_offset, p_filesz)
    has_symtab = any(
        struct.unpack_from(e + "I", m, shoff + k * shentsize + 4)[0] == 2  # SHT_SYMTAB
        for k in range(shnum if shoff else 0)
    )
    info = ElfInfo([], has_symtab, [(off, va, al) for off, va, al, _ in loads], dynamic, dyn_fmt)
    if dynamic is None:
        return info
    size = struct.calcsize(dyn_fmt)
    needed_offsets: list[int] = []
    strtab = None
    for k in range(dynamic[1] // size):
        tag, val = struct.unpack_from(dyn_fmt, m, dynamic[0] + k * size)
        if tag == 0:
            break
        if tag == 1:  # DT_NEEDED
            needed_offsets.append(val)
        elif tag == 5:  # DT_STRTAB (a virtual address)
            strtab = val
    if strtab is None:
        return info
    base = next((off + strtab - va for off, va, _, sz in loads if va <= strtab < va + sz), None)
    if base is None:
        return info
    for off in needed_offsets:
        start = base + off
        name = m[start : m.find(b"\0", start)].decode("utf-8", "replace")
        info.needed.append(name)
        info.needed_by_offset[off] = name
    return info


def strip_binaries(
    binaries: list[Entry], cache_dir: str | os.PathLike[str], strip: str = "strip"
) -> tuple[list[Entry], int, list[str]]:
    """Strip the symbol tables of the ELF files that have one, into copies under ``cache_dir``.

    PyInstaller's own ``strip=True`` strips everything and so breaks the libraries auditwheel
    patched (numpy.libs, scipy.libs: "ELF load command address/offset not page-aligned"). Here a
    library vendored by auditwheel (a ``*.libs`` folder) is never touched, and a stripped copy is
    used only when its load segments still pass the dynamic loader's alignment check. Returns the
    new TOC, the bytes saved and the destinations kept unstripped because the check failed.
    """
    out: list[Entry] = []
    saved = 0
    refused: list[str] = []
    cache = Path(cache_dir)
    for dest, src, typecode in binaries:
        info = None if typecode == "SYMLINK" else elf_info(src)
        in_wheel_libs = any(part.endswith(".libs") for part in PurePosixPath(_posix(dest)).parts[:-1])
        if info is None or not info.has_symtab or in_wheel_libs:
            out.append((dest, src, typecode))
            continue
        target = cache / _posix(dest)
        target.parent.mkdir(parents=True, exist_ok=True)
        if not target.exists() or target.stat().st_mtime < os.stat(src).st_mtime:
            tmp = target.with_name(target.name + ".tmp")
            shutil.copyfile(src, tmp)
            subprocess.run([strip, "--strip-unneeded", str(tmp)], check=True, capture_output=True)
            os.replace(tmp, target)
        stripped = elf_info(target)
        if stripped is None or not stripped.loads_aligned or stripped.needed != info.needed:
            refused.append(dest)
            out.append((dest, src, typecode))
            continue
        saved += os.path.getsize(src) - target.stat().st_size
        out.append((dest, str(target), typecode))
    return out, saved, refused


# --- over-linking -----------------------------------------------------------------------------------

# pyarrow's wheel links every extension module against every Arrow library (DT_NEEDED), although
# lib, _csv, _compute and _fs use not one symbol of Parquet, Dataset, Acero or Substrait (18 MB).
# Those libraries are dropped and the needless DT_NEEDED entries removed from copies of the
# binaries - but only after checking symbol by symbol that nothing left refers to them.
OVERLINKED = re.compile(r"(^|/)pyarrow/lib(parquet|arrow_dataset|arrow_acero|arrow_substrait)\.so\.\d+$")

DT_NULL, DT_NEEDED = 0, 1


def remove_needed(src: str | os.PathLike[str], out: str | os.PathLike[str], names: Iterable[str]) -> None:
    """Copy the ELF file ``src`` to ``out`` without the DT_NEEDED entries naming ``names``.

    The dynamic section keeps its size and layout: the remaining entries move up in their order
    and the freed slots become DT_NULL, which ends the section for the loader.
    """
    drop = set(names)
    data = bytearray(Path(src).read_bytes())
    head = bytes(data[:64])
    if head[:4] != b"\x7fELF":
        raise ValueError(f"{src}: not an ELF file")
    info = _parse_elf(data, head)
    if info.dynamic is None:
        raise ValueError(f"{src}: no dynamic section")
    offset, size = info.dynamic
    fmt = info.dyn_fmt
    step = struct.calcsize(fmt)
    entries = []
    for k in range(size // step):
        tag, val = struct.unpack_from(fmt, data, offset + k * step)
        if tag == DT_NULL:
            break
        entries.append((tag, val))
    if not drop <= set(info.needed):
        raise ValueError(f"{src}: DT_NEEDED entries not found: {sorted(drop - set(info.needed))}")
    kept = [(t, v) for t, v in entries if not (t == DT_NEEDED and info.needed_by_offset.get(v) in drop)]
    kept += [(DT_NULL, 0)] * (size // step - len(kept))
    for k, (tag, val) in enumerate(kept):
        struct.pack_into(fmt, data, offset + k * step, tag, val)
    tmp = Path(out).with_name(Path(out).name + ".tmp")
    tmp.write_bytes(data)
    os.chmod(tmp, os.stat(src).st_mode & 0o777)
    os.replace(tmp, out)
    if elf_needed(out) != [n for n in info.needed if n not in drop]:
        raise ValueError(f"{out}: DT_NEEDED not rewritten as expected")


def dynamic_symbols(path: str | os.PathLike[str], *, defined: bool, nm: str = "nm") -> set[str]:
    """The dynamic symbols ``path`` defines (or leaves undefined), without version suffixes."""
    flag = "--defined-only" if defined else "--undefined-only"
    proc = subprocess.run(
        [nm, "-D", flag, "--format=posix", str(path)], check=True, capture_output=True, text=True
    )
    return {line.split()[0].split("@")[0] for line in proc.stdout.splitlines() if line.strip()}


def drop_overlinked(
    binaries: list[Entry], cache_dir: str | os.PathLike[str], pattern: re.Pattern[str] = OVERLINKED
) -> tuple[list[Entry], list[tuple[str, str]], int]:
    """Linux: drop the libraries matching ``pattern`` that no other binary uses a symbol of.

    Returns the new TOC (binaries that listed a dropped library replaced by rewritten copies under
    ``cache_dir``), the (destination, reason) of what was dropped, and the bytes saved. A library
    some kept binary really uses is kept, with its DT_NEEDED entries.
    """
    files = [(d, s, t) for d, s, t in binaries if t != "SYMLINK"]
    candidates = {_name(d): (d, s) for d, s, _ in files if pattern.search(_posix(d))}
    if not candidates:
        return binaries, [], 0
    provided = {lib: dynamic_symbols(src, defined=True) for lib, (_, src) in candidates.items()}
    needs = {d: elf_needed(s) or [] for d, s, _ in files}
    # A candidate used by a kept binary is kept, and so are its own needs among the candidates.
    dropped = set(candidates)
    changed = True
    undefined: dict[str, set[str]] = {}  # per binary, read once however often the loop passes
    while changed:
        changed = False
        for dest, src, _ in files:
            if _name(dest) in dropped or not set(needs[dest]) & dropped:
                continue
            if dest not in undefined:
                undefined[dest] = dynamic_symbols(src, defined=False)
            used = {lib for lib in set(needs[dest]) & dropped if undefined[dest] & provided[lib]}
            if used:
                dropped -= used
                dropped -= {n for lib in used for n in needs[candidates[lib][0]]}
                changed = True
    cache = Path(cache_dir)
    out: list[Entry] = []
    saved = 0
    for dest, src, typecode in binaries:
        if typecode != "SYMLINK" and _name(dest) in dropped and pattern.search(_posix(dest)):
            saved += os.path.getsize(src)
            continue
        if typecode == "SYMLINK" and PurePosixPath(symlink_target(dest, src)).name in dropped:
            continue
        gone = set(needs.get(dest, [])) & dropped
        if typecode != "SYMLINK" and gone:
            target = cache / _posix(dest)
            target.parent.mkdir(parents=True, exist_ok=True)
            remove_needed(src, target, gone)
            src = str(target)
        out.append((dest, src, typecode))
    reasons = [
        (candidates[lib][0], "linked by pyarrow but never used (no symbol of it is referenced)")
        for lib in sorted(dropped)
    ]
    return out, reasons, saved


# --- trimming ---------------------------------------------------------------------------------------


def _name(dest: str) -> str:
    return PurePosixPath(_posix(dest)).name


def prune_unneeded(binaries: list[Entry], dropped: Iterable[str]) -> dict[str, str]:
    """Linux: the shared libraries only needed by binaries that are gone -> reason.

    ``binaries`` is the full TOC, ``dropped`` the destinations already dropped by name.
    """
    gone = set(dropped)
    files = [e for e in binaries if e[2] != "SYMLINK"]
    needs = {dest: elf_needed(src) or [] for dest, src, _ in files}
    needed_by_any = {n for deps in needs.values() for n in deps}
    by_name: dict[str, list[str]] = {}
    for dest, _, _ in files:
        by_name.setdefault(_name(dest), []).append(dest)
    kept = {dest for dest, _, _ in files if dest not in gone and _name(dest) not in needed_by_any}
    todo = list(kept)
    while todo:
        for lib in needs.get(todo.pop(), []):
            for dest in by_name.get(lib, []):
                if dest not in kept and dest not in gone:
                    kept.add(dest)
                    todo.append(dest)
    return {
        dest: "only needed by binaries left out"
        for dest, _, _ in files
        if dest not in kept and dest not in gone
    }


def trim(
    binaries: list[Entry], datas: list[Entry], *, linux: bool
) -> tuple[list[Entry], list[Entry], list[tuple[str, str]]]:
    """The binaries and datas to bundle, and the (destination, reason) of what was left out."""
    reasons: dict[str, str] = {}
    for dest, _, typecode in [*binaries, *datas]:
        if typecode != "SYMLINK":
            why = drop_reason(dest)
            if why:
                reasons[dest] = why
    if linux:
        reasons.update(prune_unneeded(binaries, reasons))

    def keep(entry: Entry) -> bool:
        dest, src, typecode = entry
        if typecode == "SYMLINK":  # a link into the bundle goes with its target
            return symlink_target(dest, src) not in reasons and drop_reason(dest) is None
        return dest not in reasons

    kept_binaries = [e for e in binaries if keep(e)]
    kept_datas = [e for e in datas if keep(e)]
    return kept_binaries, kept_datas, sorted(reasons.items())


def missing_needed(binaries: list[Entry], left_to_system: Callable[[str], bool]) -> list[tuple[str, str]]:
    """Linux: (binary, library) for each DT_NEEDED library that is not in the bundle and that
    ``left_to_system`` does not accept (libc, libGL... which PyInstaller never bundles)."""
    names = {_name(dest) for dest, _, _ in binaries}
    out = []
    for dest, src, typecode in binaries:
        if typecode == "SYMLINK":
            continue
        for lib in elf_needed(src) or []:
            if lib not in names and not left_to_system(lib):
                out.append((dest, lib))
    return out


def symlink_target(dest: str, link: str) -> str:
    """The destination a SYMLINK entry points to (its ``src`` is relative to the link's folder)."""
    return posixpath.normpath(posixpath.join(posixpath.dirname(_posix(dest)), _posix(link)))


def dedupe(binaries: list[Entry]) -> tuple[list[Entry], int]:
    """Identical libraries under the same name in two places (numpy.libs and scipy.libs both
    vendor libgfortran and libquadmath) become one file and a relative symbolic link.
    Returns the new TOC and the bytes saved."""
    first: dict[tuple[str, int], list[Entry]] = {}
    out: list[Entry] = []
    saved = 0
    for dest, src, typecode in binaries:
        if typecode == "SYMLINK" or not os.path.isfile(src):
            out.append((dest, src, typecode))
            continue
        key = (_name(dest), os.path.getsize(src))
        twin = next((e for e in first.get(key, []) if _same_content(e[1], src)), None)
        if twin is None:
            first.setdefault(key, []).append((dest, src, typecode))
            out.append((dest, src, typecode))
            continue
        rel = posixpath.relpath(_posix(twin[0]), posixpath.dirname(_posix(dest)))
        out.append((dest, rel, "SYMLINK"))
        saved += os.path.getsize(src)
    return out, saved


def _same_content(a: str, b: str) -> bool:
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    with open(a, "rb") as fa, open(b, "rb") as fb:
        while True:
            ca, cb = fa.read(1 << 20), fb.read(1 << 20)
            if ca != cb:
                return False
            if not ca:
                return True


def bundle_size(toc: Iterable[Entry]) -> int:
    return sum(
        os.path.getsize(src) for _, src, typecode in toc if typecode != "SYMLINK" and os.path.isfile(src)
    )
