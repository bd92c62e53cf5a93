"""heading-gui: intercomparison of inertial heading sensors after sea trials."""

import os as _os

# One BLAS thread unless the user asks for more: the analysis' BLAS calls are vector dot
# products, which gain nothing from threads, and OpenBLAS's spinning threads make them up to 25x
# slower when the other core is busy (the GUI thread, an import worker, another program).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

from ._version import __version__  # noqa: E402

__all__ = ["__version__"]
