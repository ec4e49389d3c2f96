"""Checkpoints: everything needed to continue a run exactly where it stopped.

A checkpoint is a folder DIR/checkpoint/ with meta.json (scenario, number of ranks, rows of
series.csv and field snapshots written so far) and one rank<r>.npz per MPI rank holding that
rank's stepper and problem state.  Files are written to temporary names and renamed, so a
checkpoint is either the old one or the new one, never half of each.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from .params import ParameterError
from .stepping import StepperState

FORMAT = 2   # 2: the NDF/BDF difference array and the kept Jacobian (1: BDF2 history)
STEPPER_COUNTERS = ("steps", "rejected", "newton_failures", "newton_its")
STEPPER_FLOATS = ("t", "h", "newton_rate")


def _stepper_arrays(st: StepperState) -> dict:
    out = {"stepper_order": st.order, "stepper_n_equal_steps": st.n_equal_steps,
           "stepper_D": st.D}
    for name in STEPPER_FLOATS:
        out[f"stepper_{name}"] = getattr(st, name)
    for name in STEPPER_COUNTERS:
        out[f"stepper_{name}"] = getattr(st, name)
    return out


def _stepper_state(data) -> StepperState:
    return StepperState(**{name: float(data[f"stepper_{name}"]) for name in STEPPER_FLOATS},
                        order=int(data["stepper_order"]),
                        n_equal_steps=int(data["stepper_n_equal_steps"]),
                        D=np.array(data["stepper_D"]),
                        **{name: int(data[f"stepper_{name}"]) for name in STEPPER_COUNTERS})


def save(directory: Path, comm, stepper, problem, meta: dict):
    """Write the checkpoint of the current accepted step (collective)."""
    directory = Path(directory)
    rank, size = (comm.rank, comm.size) if comm is not None else (0, 1)
    if rank == 0:
        directory.mkdir(exist_ok=True)
    if comm is not None:
        comm.barrier()
    arrays = {**_stepper_arrays(stepper.state), **problem.checkpoint_state()}
    tmp = directory / f"rank{rank}.tmp.npz"
    np.savez(tmp, **arrays)
    if comm is not None:
        comm.barrier()
    os.replace(tmp, directory / f"rank{rank}.npz")
    if rank == 0:
        with open(directory / "meta.tmp.json", "w") as f:
            json.dump({**meta, "format": FORMAT, "ranks": size, "t": stepper.state.t}, f,
                      indent=2)
        os.replace(directory / "meta.tmp.json", directory / "meta.json")
    if comm is not None:
        comm.barrier()


def read_meta(directory: Path) -> dict:
    path = Path(directory) / "meta.json"
    if not path.exists():
        raise FileNotFoundError(path)
    meta = json.loads(path.read_text())
    if meta.get("format", 1) != FORMAT:
        raise ParameterError(f"{path} was written by another version of fem_gouge (checkpoint "
                             f"format {meta.get('format', 1)}, this one reads {FORMAT}); run "
                             "the scenario again")
    return meta


def restore(directory: Path, comm, stepper, problem):
    """Load this rank's state into a freshly built stepper and problem."""
    rank = comm.rank if comm is not None else 0
    with np.load(Path(directory) / f"rank{rank}.npz") as data:
        data = dict(data)
    problem.restore_state(data)
    stepper.state = _stepper_state(data)
