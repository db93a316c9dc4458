"""Shared test set-up.

Collective PETSc objects are destroyed by the garbage collector; collecting and then waiting
at a barrier after each test keeps the ranks of an ``mpirun -n 2`` run in lock-step.
"""

import gc
import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(autouse=True)
def _mpi_lockstep():
    yield
    gc.collect()
    try:
        from mpi4py import MPI
    except ImportError:
        return
    MPI.COMM_WORLD.Barrier()


@pytest.fixture
def comm():
    from mpi4py import MPI

    return MPI.COMM_WORLD


@pytest.fixture
def shared_tmp(tmp_path, comm):
    """A temporary directory that every rank sees (rank 0's ``tmp_path``)."""
    path = comm.bcast(str(tmp_path) if comm.rank == 0 else None, root=0)
    from pathlib import Path

    return Path(path)
