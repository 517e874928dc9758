"""One BLAS thread for the library's one-off linear algebra.

Building a controller (the QP's matrix products, the unconstrained map's solve, the backend's
setup) is a handful of dense products of size 4N. OpenBLAS starts one thread per core for
them; on a loaded machine those threads wait for busy cores, and a horizon change to N = 80
measured 1,323 ms with the default threads against 183 ms with one (``pepper-mpc bench``,
2 cores shared by 8 jobs). One thread is never slower at these sizes.

:func:`single_blas_thread` limits BLAS to one thread for the duration of a call, through
threadpoolctl (per call, no environment variable). The limit is the BLAS library's own
setting, so BLAS calls of other threads meanwhile run on one thread too; it is put back on
return. The per-period work (matrix-vector products) is single-threaded anyway.
threadpoolctl is optional (``pip install threadpoolctl``, in the ``[dev]`` and ``[bench]``
extras): without it the call runs unchanged, with the BLAS library's own thread count, and
:data:`AVAILABLE` is False.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from typing import Any, TypeVar

try:
    from threadpoolctl import ThreadpoolController
except ImportError:  # optional: see the module's docstring
    ThreadpoolController = None

#: Whether threadpoolctl is installed (else BLAS keeps its own thread count).
AVAILABLE = ThreadpoolController is not None

_controller: Any = None
F = TypeVar("F", bound=Callable[..., Any])


def one_thread() -> AbstractContextManager:
    """A context in which BLAS uses one thread (nothing changes without threadpoolctl).

    The libraries are looked up once (about 2 ms); each limit then costs about 15 us.
    """
    global _controller
    if not AVAILABLE:
        return nullcontext()
    if _controller is None:
        _controller = ThreadpoolController()
    return _controller.limit(limits=1, user_api="blas")


def single_blas_thread(function: F) -> F:
    """Decorator: run ``function`` with BLAS limited to one thread (:func:`one_thread`)."""

    @functools.wraps(function)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with one_thread():
            return function(*args, **kwargs)

    return wrapper  # type: ignore[return-value]
