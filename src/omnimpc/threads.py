"""One core's worth of CPU: no BLAS or OpenMP thread running beside a run or a sweep worker.

numpy and scipy each load an OpenBLAS with a pool of one thread per core.  Building a
controller (discretisation, the observer's Riccati equation, the condensed QP: many
small LAPACK calls) wakes them: measured with /proc/self/task, the pool's workers
burn as much CPU as the thread building (25 against 23 clock ticks for 20 MPC-COMP-OF
controllers), and they busy-wait for the next call (OpenBLAS's ``THREAD_TIMEOUT``)
instead of sleeping, so a closed-loop batch started right after shares its core with
them, and two sweep workers on two cores ask for four.  The runs here are single-threaded C
and numpy on 3x3 matrices, so every pool is limited to one thread (no worker is
woken, none spins) for as long as :func:`one_core` is active, through
threadpoolctl, which finds each loaded BLAS/OpenMP library and calls its own
``set_num_threads``.  Entering costs milliseconds (threadpoolctl looks the libraries
up), so it wraps batches and sweep workers, not single controller builds.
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
