"""What importing heading_gui sets for the process before numpy loads (issue 14), and that a
user's own setting wins."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

PROBE = (
    "import heading_gui, numpy, os; "
    "print(numpy._core.multiarray._get_madvise_hugepage(), os.environ['OPENBLAS_NUM_THREADS'])"
)


@pytest.mark.parametrize(("given", "want"), [(None, "False 1"), ("1", "True 1")])
def test_no_huge_page_advice_unless_asked(given: str | None, want: str) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMPY_MADVISE_HUGEPAGE", "OPENBLAS_NUM_THREADS")}
    if given is not None:
        env["NUMPY_MADVISE_HUGEPAGE"] = given
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == want.split()
