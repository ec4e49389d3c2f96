"""Decisions that every MPI rank must take alike, and leaving together when something fails.

Under mpirun one rank that leaves early hangs the others in their next collective call.  So:

* a decision that can fail (options, files, the output directory, a checkpoint) is taken once, on
  rank 0, by `agree(comm, fn)`, and its value or its exception is shared: every rank returns the
  same value or raises the same exception, which is marked `collective`;
* errors that every rank raises by construction (the stepper's verdicts are all-reduced) are
  marked by `mark_collective`;
* any other exception, raised on some ranks only, is handled by `leave(code, ...)`: the ranks
  that failed wait a few seconds (a non-blocking barrier on a communicator of its own) for the
  others; if all of them failed, every rank exits with its code; if not, the others are stuck in
  a collective call, and MPI_Abort ends the whole job with that code.

The communicator is mpi4py's COMM_WORLD, imported only when the process was started by an MPI
launcher; otherwise SELF, a serial stand-in with the same interface, so that a serial run of a
homogeneous scenario never loads MPI (MPI_Init alone takes ~0.35 s here, a quarter of such a
run).
"""
from __future__ import annotations

import os
import pickle
import sys
import time

# environment variables set by the MPI launchers we know (Open MPI, MPICH/Hydra, PMIx, Slurm)
_LAUNCHER_VARIABLES = ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK", "PMI_RANK")
LEAVE_TIMEOUT_S = 5.0      # how long failed ranks wait for the others before aborting the job
_error_comm = None         # a duplicate of COMM_WORLD for leave(): never matches a run's collectives


def launched_by_mpi() -> bool:
    return any(v in os.environ for v in _LAUNCHER_VARIABLES)


def launcher_rank() -> int:
    """This process's rank as its MPI launcher tells it (0 if none), without loading MPI."""
    for variable in ("OMPI_COMM_WORLD_RANK", "PMIX_RANK", "PMI_RANK"):
        if variable in os.environ:
            return int(os.environ[variable])
    return 0


class SerialComm:
    """The calls of an mpi4py communicator that fem_gouge makes on a serial problem's comm (the
    checkpoint's gather, bcast and scatter; everything else asks size first), on one process:
    MPI.COMM_SELF without loading MPI."""

    rank, size = 0, 1

    def bcast(self, obj, root=0):
        return obj

    def gather(self, obj, root=0):
        return [obj]

    def scatter(self, parts, root=0):
        return parts[0]


SELF = SerialComm()


def world():
    """COMM_WORLD when started by an MPI launcher (or once mpi4py is loaded), else SELF."""
    if launched_by_mpi() or "mpi4py.MPI" in sys.modules:
        from mpi4py import MPI
        return MPI.COMM_WORLD
    return SELF


def mpi_world():
    """mpi4py's COMM_WORLD (loading MPI): the ranks of a problem on a mesh."""
    from mpi4py import MPI
    return MPI.COMM_WORLD


def prepare_error_handling():
    """Create the communicator that leave() uses (collective: call on every rank at start)."""
    global _error_comm
    comm = world()
    if comm.size > 1 and _error_comm is None:
        _error_comm = comm.Dup()


def mark_collective(exc: BaseException) -> BaseException:
    """Mark exc as raised on every rank alike (so leave() needs no agreement)."""
    exc.collective = True
    return exc


def is_collective(exc: BaseException) -> bool:
    return bool(getattr(exc, "collective", False))


def agree(comm, fn, *args, **kwargs):
    """fn(*args, **kwargs) evaluated on rank 0 only; its value on every rank, or its exception
    raised on every rank (marked collective).  Serial (comm of size 1): just fn()."""
    if comm.size == 1:
        try:
            return fn(*args, **kwargs)
        except Exception as exc:
            raise mark_collective(exc)
    outcome = None
    if comm.rank == 0:
        try:
            outcome = ("value", fn(*args, **kwargs))
        except Exception as exc:
            outcome = ("error", _portable(exc))
    kind, payload = comm.bcast(outcome, root=0)
    if kind == "error":
        raise mark_collective(payload)
    # rank 0 keeps its own object (bcast gives every rank, the root too, an unpickled copy)
    return outcome[1] if comm.rank == 0 else payload


def _portable(exc: Exception) -> Exception:
    """exc itself if it survives pickling (it is sent to the other ranks), else a RuntimeError
    with its message."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:
        return RuntimeError(f"{type(exc).__name__}: {exc}")


def leave(code: int, message: str, collective: bool) -> int:
    """Print message and return the exit code, without stranding another rank.

    collective: every rank has the same error (printed by rank 0 only).  Otherwise the failed
    ranks wait LEAVE_TIMEOUT_S for all ranks to arrive here; if they do, each returns its code
    (rank 0 prints every distinct message); if not, this rank prints its message and aborts
    the job with `code` (MPI_Abort), which ends the ranks waiting in a collective call."""
    comm = world()
    if comm.size == 1:
        _print(message)
        return code
    if collective:
        if comm.rank == 0:
            _print(message)
        return code
    errors = _error_comm if _error_comm is not None else comm
    request = errors.Ibarrier()
    deadline = time.monotonic() + LEAVE_TIMEOUT_S
    while not request.Test():
        if time.monotonic() > deadline:
            _print(f"{message} [rank {comm.rank}; the other ranks cannot go on without it: "
                   "aborting the job]")
            sys.stderr.flush()
            comm.Abort(code)
        time.sleep(0.01)
    messages = errors.gather(message, root=0)
    if comm.rank == 0:
        for text in dict.fromkeys(messages):
            _print(text)
    return code


def _print(message: str):
    print(message, file=sys.stderr, flush=True)
