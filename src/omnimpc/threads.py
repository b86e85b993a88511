"""One core's worth of CPU: no BLAS or OpenMP thread running beside a run or a sweep worker.

numpy and scipy each load an OpenBLAS with a pool of one thread per core.  After a
call large enough to use them, the pool's threads busy-wait for the next call
(OpenBLAS's ``THREAD_TIMEOUT``) instead of sleeping: a closed-loop batch started
right after building its controllers then shares its core with them, and two
sweep workers on two cores ask for four.  The runs here are single-threaded C
and numpy on 3x3 matrices, so every pool is limited to one thread (no worker is
woken, none spins) for as long as :func:`one_core` is active, through
threadpoolctl, which finds each loaded BLAS/OpenMP library and calls its own
``set_num_threads``.
"""

from __future__ import annotations

from contextlib import contextmanager

__all__ = ["one_core"]


@contextmanager
def one_core():
    """Limit every BLAS and OpenMP thread pool of the process to one thread inside the
    block (restored after it)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        yield
