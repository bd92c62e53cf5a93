"""heading-gui: intercomparison of inertial heading sensors after sea trials."""

import os as _os

# One BLAS thread unless the user asks for more: the analysis' BLAS calls are vector dot
# products, which gain nothing from threads, and OpenBLAS's spinning threads make them up to 25x
# slower when the other core is busy (the GUI thread, an import worker, another program).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

# No transparent huge pages for numpy's large arrays unless the user asks for them. numpy marks
# every array of 4 MB or more MADV_HUGEPAGE; where the kernel's THP defrag is "madvise" (a common
# default) each fault in such a region may stall on synchronous compaction once memory is
# fragmented (numpy issue 31590). Measured on a 12 h CSV: `analyze` 5.4 s wall with 2.9 s in the
# kernel, against 2.9 s with 0.45 s without the advice. Read by numpy at import: it must be set
# before numpy is first imported, which the entry points (heading-gui, python -m heading_gui) do.
_os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")

from ._version import __version__  # noqa: E402

__all__ = ["__version__"]
