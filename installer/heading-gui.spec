# PyInstaller spec of heading-gui: one folder, windowed; the same file builds on Linux and Windows.
#
#   uv run pyinstaller --noconfirm --clean installer/heading-gui.spec
#
# installer/build_linux.sh wraps this and packs the .tar.gz; installer/heading-gui.iss makes the
# Windows installer from the folder. The version comes from heading_gui/_version.py only.
# Modules are left out with PyInstaller's excludes, files with the rules of installer/bundle_filter.py
# (Qt plugins, translations...); the build prints what went to <workpath>/trimmed.txt. No binary is
# edited (no strip: PyInstaller's breaks the libraries auditwheel patched in numpy.libs/scipy.libs).
import sys
from pathlib import Path

from PyInstaller.depend import dylib
from PyInstaller.utils.hooks import collect_data_files, collect_submodules

ROOT = Path(SPECPATH).resolve().parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "installer"))
from bundle_filter import SYSTEM_LIBS, bundle_size, missing_needed, trim  # noqa: E402

from heading_gui._version import __version__  # noqa: E402

IS_WIN = sys.platform == "win32"
IS_LINUX = sys.platform.startswith("linux")

# Python modules the app never imports (pyqtgraph needs QtOpenGL/QtOpenGLWidgets and QtSvg: kept).
QT_UNUSED = [
    "PySide6.QtQml", "PySide6.QtQuick", "PySide6.QtQuickWidgets", "PySide6.QtQuickControls2",
    "PySide6.QtQuickTest", "PySide6.QtQmlFeatures", "PySide6.QtLabsStyleKit",
    "PySide6.QtNetwork", "PySide6.QtSql", "PySide6.QtTest", "PySide6.QtDesigner", "PySide6.QtUiTools",
    "PySide6.QtHelp", "PySide6.QtDBus", "PySide6.QtConcurrent", "PySide6.QtXml", "PySide6.QtSvgWidgets",
    "PySide6.QtNetworkAuth", "PySide6.QtStateMachine", "PySide6.QtHttpServer", "PySide6.QtWebSockets",
    "PySide6.QtMultimedia", "PySide6.Qt3DCore",
]
# pyarrow: the app uses pyarrow.csv and pyarrow.compute only (heading_gui/io/delimited.py).
PYARROW_UNUSED = [
    "pyarrow.flight", "pyarrow._flight", "pyarrow.parquet", "pyarrow._parquet", "pyarrow._parquet_encryption",
    "pyarrow.dataset", "pyarrow._dataset", "pyarrow._dataset_orc", "pyarrow._dataset_parquet",
    "pyarrow._dataset_parquet_encryption", "pyarrow.substrait", "pyarrow._substrait", "pyarrow.acero",
    "pyarrow._acero", "pyarrow.orc", "pyarrow._orc", "pyarrow.feather", "pyarrow._feather",
    "pyarrow._s3fs", "pyarrow._gcsfs", "pyarrow._azurefs", "pyarrow._hdfs", "pyarrow.cuda", "pyarrow._cuda",
    "pyarrow.gandiva", "pyarrow.tests", "pyarrow.benchmark", "pyarrow.jvm", "pyarrow.interchange",
    "pyarrow._pyarrow_cpp_tests",
]
# scipy: the app uses scipy.special, scipy.stats and scipy.optimize, which import linalg, sparse,
# integrate, interpolate, fft, spatial, ndimage and constants (all kept). No code of those names
# the subpackages below (only their docstrings do); pyqtgraph does, in functions the app never
# calls (affine slices, flowchart filters).
# scipy.signal stays: allantools (the Allan deviation, issue 25) imports it (2.7 MB).
SCIPY_UNUSED = [
    "scipy.io", "scipy.cluster", "scipy.odr", "scipy.datasets", "scipy.misc",
    "scipy.fftpack", "scipy.differentiate",
]
OTHER_UNUSED = [
    "ssl", "_ssl", "readline", "tkinter", "_tkinter", "matplotlib", "IPython", "pytest", "pytestqt",
    "hypothesis", "pypdf", "pynmea2", "odf", "xlwt",
    "pyqtgraph.opengl", "pyqtgraph.examples", "pyqtgraph.jupyter", "OpenGL", "PyQt5", "PyQt6", "PySide2",
    "numpy.tests", "scipy.tests", "pandas.tests", "sqlalchemy", "sqlite3", "PyInstaller",
]
# allantools declares matplotlib and numpydoc (with sphinx, docutils, babel, jinja2, pillow...) as
# dependencies, for its plots and docs; the app uses its statistics only. Installed, they would be
# bundled through the optional imports of scipy's and pyarrow's docscrape and of pyqtgraph (+70 MB).
ALLANTOOLS_DEPS_UNUSED = [
    "numpydoc", "sphinx", "sphinxcontrib", "docutils", "babel", "jinja2", "markupsafe", "alabaster",
    "imagesize", "snowballstemmer", "roman_numerals", "PIL", "contourpy", "cycler", "fontTools",
    "kiwisolver", "pyparsing",
]
# Imported lazily or by name (pandas asks importlib for its Excel engine and for tzdata), so not
# necessarily seen by the analysis: named here so that the bundle can read what the app can.
RUNTIME_IMPORTS = [
    "scipy.special", "scipy.stats", "scipy.optimize", "pandas", "python_calamine", "openpyxl",
    "dateutil", "tzdata", "allantools",
]

a = Analysis(
    [str(ROOT / "installer" / "launcher.py")],
    pathex=[str(ROOT)],
    # allantools reads its allantools_info.json (its version) when imported; README.md: the user
    # guide Help → User guide (F1) shows (heading_gui.ui.help.readme_path)
    datas=[
        (str(ROOT / "resources"), "resources"),
        (str(ROOT / "README.md"), "."),
        *collect_data_files("allantools"),
    ],
    # Every module of the app, also those imported lazily inside functions.
    hiddenimports=collect_submodules("heading_gui") + RUNTIME_IMPORTS,
    excludes=QT_UNUSED + PYARROW_UNUSED + SCIPY_UNUSED + OTHER_UNUSED + ALLANTOOLS_DEPS_UNUSED,
    noarchive=False,
)


def _unresolved(binaries):
    """(binary, library) for the needed libraries neither bundled nor left to the system by PyInstaller."""
    if not IS_LINUX:
        return set()
    return {
        (b, lib)
        for b, lib in missing_needed(binaries, left_to_system=lambda n: not dylib.include_library(n))
        if lib not in SYSTEM_LIBS and not lib.startswith("ld-linux")
    }


unresolved_before = _unresolved(a.binaries)
size_before = bundle_size(a.binaries) + bundle_size(a.datas)
a.binaries, a.datas, trimmed = trim(a.binaries, a.datas, linux=IS_LINUX)
size_after = bundle_size(a.binaries) + bundle_size(a.datas)
report = Path(workpath) / "trimmed.txt"
report.parent.mkdir(parents=True, exist_ok=True)
report.write_text(
    f"left out {len(trimmed)} files, {(size_before - size_after) / 2**20:.1f} MiB "
    f"({size_before / 2**20:.1f} -> {size_after / 2**20:.1f} MiB)\n"
    + "".join(f"{reason}: {dest}\n" for dest, reason in trimmed),
    encoding="utf-8",
)
print(
    f"heading-gui spec: left out {len(trimmed)} files, {(size_before - size_after) / 2**20:.1f} MiB: {report}"
)
unresolved_after = _unresolved(a.binaries)
if unresolved_after - unresolved_before:
    raise SystemExit(
        "heading-gui spec: trimmed too much, these libraries are needed but no longer bundled:\n"
        + "\n".join(f"  {lib} (needed by {b})" for b, lib in sorted(unresolved_after - unresolved_before))
    )
if unresolved_after:
    # Not on the build machine, so not in the bundle: the user's system must have them.
    libs = sorted({lib for _, lib in unresolved_after})
    print(
        "heading-gui spec: WARNING: not found on the build machine, hence not bundled: "
        + ", ".join(libs)
        + " (install them on the build machine, see installer/build_linux.sh)"
    )

pyz = PYZ(a.pure)
icon_file = ROOT / "resources" / "icons" / "heading-gui.ico"


def _version_info():
    """The Windows version resource (Explorer's Details tab; Inno Setup reads the version from it)."""
    if not IS_WIN:
        return None
    from PyInstaller.utils.win32 import versioninfo as vi

    nums = tuple(([int(x) for x in __version__.split("+")[0].split(".") if x.isdigit()] + [0, 0, 0, 0])[:4])
    strings = [
        vi.StringStruct("CompanyName", "heading-gui"),
        vi.StringStruct("FileDescription", "heading-gui: intercomparison of inertial heading sensors"),
        vi.StringStruct("FileVersion", __version__),
        vi.StringStruct("ProductName", "heading-gui"),
        vi.StringStruct("ProductVersion", __version__),
        vi.StringStruct("OriginalFilename", "heading-gui.exe"),
    ]
    return vi.VSVersionInfo(
        ffi=vi.FixedFileInfo(filevers=nums, prodvers=nums),
        kids=[
            vi.StringFileInfo([vi.StringTable("040904B0", strings)]),
            vi.VarFileInfo([vi.VarStruct("Translation", [1033, 1200])]),
        ],
    )


def _exe(name, console):
    return EXE(
        pyz,
        a.scripts,
        [],
        exclude_binaries=True,
        name=name,
        console=console,
        icon=str(icon_file) if IS_WIN and icon_file.exists() else None,
        version=_version_info(),
        strip=False,
        upx=False,
    )


executables = [_exe("heading-gui", console=False)]
if IS_WIN:
    # A windowed .exe has no console: `heading-gui-cli report ...` is the same program for a terminal.
    executables.append(_exe("heading-gui-cli", console=True))

# strip=False: PyInstaller's strip breaks the libraries auditwheel patched (numpy's OpenBLAS).
coll = COLLECT(*executables, a.binaries, a.datas, strip=False, upx=False, name="heading-gui")
