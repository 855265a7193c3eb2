"""One BLAS thread while a run computes: its dense solves are small (at most a few hundred unknowns).

The banded Cholesky of the descent, the banded eigenvalue problems and the sparse LU where the bordered band
kernel does not reach roundoff (discrete/bordered.py) go through LAPACK and BLAS, whose OpenBLAS threads gain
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
