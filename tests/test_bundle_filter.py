"""installer/bundle_filter.py's ELF editing, on the real pyarrow wheel of the environment: the
DT_NEEDED entries it removes, the libraries it refuses to drop, and a pyarrow that still reads CSV
without Parquet, Dataset, Acero and Substrait."""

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

pytestmark = [
    pytest.mark.skipif(not sys.platform.startswith("linux"), reason="ELF files: Linux only"),
    pytest.mark.skipif(shutil.which("nm") is None, reason="needs binutils (nm)"),
]

pyarrow = pytest.importorskip("pyarrow")
PA = Path(pyarrow.__file__).parent
SO = next(p.name for p in PA.glob("libarrow.so.*") if p.name.count(".") == 2)[len("libarrow") :]
OVERLINKED = [f"lib{n}{SO}" for n in ("parquet", "arrow_dataset", "arrow_acero", "arrow_substrait")]


# What the bundle holds of pyarrow (the spec excludes Parquet, Dataset, Flight... modules).
BUNDLED_MODULES = ("lib.", "_csv.", "_compute.", "_fs.", "_json.")


def _toc(folder: Path, prefix: str = "pyarrow") -> list[bf.Entry]:
    libs = ("libarrow", "libparquet")
    return [
        (f"{prefix}/{p.name}", str(p), "BINARY")
        for p in sorted(folder.iterdir())
        if p.is_file()
        and (p.name.startswith(BUNDLED_MODULES) or (p.name.startswith(libs) and p.name.endswith(SO)))
        and "flight" not in p.name
        and "encryption" not in p.name
        and bf.elf_info(p)
    ]


def test_remove_needed_rewrites_only_the_dynamic_section(tmp_path: Path) -> None:
    src = next(PA.glob("_csv.*.so"))
    before = bf.elf_info(src)
    assert before is not None and f"libparquet{SO}" in before.needed
    out = tmp_path / src.name
    bf.remove_needed(src, out, [f"libparquet{SO}", f"libarrow_acero{SO}"])
    after = bf.elf_info(out)
    assert after is not None
    assert after.needed == [n for n in before.needed if n not in (f"libparquet{SO}", f"libarrow_acero{SO}")]
    a, b = src.read_bytes(), out.read_bytes()
    assert len(a) == len(b)
    offset, size = before.dynamic
    changed = [i for i in range(len(a)) if a[i] != b[i]] if len(a) < 50_000_000 else []
    assert changed and offset <= min(changed) and max(changed) < offset + size
    with pytest.raises(ValueError, match="not found"):
        bf.remove_needed(src, tmp_path / "x.so", ["libnot-there.so.1"])


def test_drop_overlinked_drops_the_four_libraries_nothing_uses(tmp_path: Path) -> None:
    toc = _toc(PA)
    new, dropped, saved = bf.drop_overlinked(toc, tmp_path / "cache")
    assert sorted(Path(d).name for d, _ in dropped) == sorted(OVERLINKED)
    assert saved == sum((PA / n).stat().st_size for n in OVERLINKED)
    names = {Path(d).name for d, _, _ in new}
    assert not names & set(OVERLINKED)
    for dest, src, _ in new:
        needed = bf.elf_needed(src) or []
        assert not set(needed) & set(OVERLINKED), dest
        if Path(dest).name.startswith(("lib.", "_csv.", f"libarrow_python{SO}")):
            assert Path(src).is_relative_to(tmp_path)  # rewritten copies, the wheel untouched
    assert f"libparquet{SO}" in (bf.elf_needed(next(PA.glob("lib.*.so"))) or [])


def test_a_library_really_used_is_kept(tmp_path: Path) -> None:
    """libarrow_dataset uses Parquet's symbols: when only Parquet is a candidate it stays; and so
    does everything when the wheel's own Parquet module is bundled too."""
    import re

    pattern = re.compile(rf"(^|/)pyarrow/libparquet{re.escape(SO)}$")
    toc = _toc(PA)
    new, dropped, saved = bf.drop_overlinked(toc, tmp_path / "cache", pattern)
    assert dropped == [] and saved == 0
    assert {Path(d).name for d, _, _ in new} == {Path(d).name for d, _, _ in toc}
    with_parquet = [*toc, ("pyarrow/_parquet.so", str(next(PA.glob("_parquet.*.so"))), "BINARY")]
    _, dropped, _ = bf.drop_overlinked(with_parquet, tmp_path / "cache2")
    assert f"libparquet{SO}" not in {Path(d).name for d, _ in dropped}


def test_pyarrow_without_the_dropped_libraries_reads_csv(tmp_path: Path) -> None:
    """The real check: a copy of pyarrow with the four libraries deleted and the DT_NEEDED entries
    removed imports in a fresh interpreter and parses a CSV with pyarrow.csv and pyarrow.compute."""
    pkg = tmp_path / "site" / "pyarrow"
    shutil.copytree(PA, pkg, ignore=shutil.ignore_patterns("tests", "include", "src", "*.pxd", "*.pyx"))
    new, dropped, _ = bf.drop_overlinked(_toc(pkg), tmp_path / "cache")
    assert len(dropped) == len(OVERLINKED)
    for name in OVERLINKED:
        (pkg / name).unlink()
        for twin in pkg.glob(name.split(".so")[0] + ".so*"):
            twin.unlink()
    for dest, src, _ in new:
        if Path(src).is_relative_to(tmp_path / "cache"):
            os.replace(src, pkg / Path(dest).name)
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]); import pyarrow, pyarrow.csv as c, "
        "pyarrow.compute as pc, io; "
        "assert pyarrow.__file__.startswith(sys.argv[1]), pyarrow.__file__; "
        "t = c.read_csv(io.BytesIO(b'time,ts\\n0,1.5\\n1,359.25\\n')); "
        "print(pc.sum(t['ts']).as_py(), pc.utf8_upper(pyarrow.array(['a'])).to_pylist())"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, str(pkg.parent)], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["360.75", "['A']"]
    maps_check = (
        "import sys; sys.path.insert(0, sys.argv[1]); import pyarrow.csv; "
        "print(sum('libparquet' in l for l in open('/proc/self/maps')))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", maps_check, str(pkg.parent)], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "0"
