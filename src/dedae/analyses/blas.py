"""One BLAS thread while a run computes: its dense solves are small (at most a few hundred unknowns).

The arclength leg's fallback to a dense LU (up to DENSE_MAX_STATES states, transient/fold.py; its systems are
otherwise solved by the compiled bordered band kernel), the banded Cholesky of the descent and the banded
eigenvalue problems go through LAPACK, whose OpenBLAS threads gain
nothing at these sizes and lose much when another process shares the cores: a 331 x 331 solve with two
right-hand sides takes about 1.05 ms quiet with either thread count, and with one busy process beside it 2.6 ms
on OpenBLAS's threads against 1.1 ms on one (2 cores; ``dedae bench``, BLAS threads; docs/numerics.md, Speed). Parallel work in dedae is
process-level (a study's dask workers, ``make figures``' pool), each process with one BLAS thread.
"""

from __future__ import annotations

from contextlib import contextmanager

from threadpoolctl import threadpool_limits


@contextmanager
def one_blas_thread():
    """BLAS and LAPACK (numpy's and scipy's OpenBLAS) on one thread inside the block; restored after it."""
    with threadpool_limits(limits=1, user_api="blas"):
        yield
