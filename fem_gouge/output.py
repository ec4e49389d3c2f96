"""Run outputs: the output directory, series.csv, profiles, summary.json.

A run writes into a staging directory `.<name>.partial` beside DIR and renames it to DIR when it
finishes, so DIR never holds half-written results.  Only rank 0 touches these files.
"""
from __future__ import annotations

import csv
import json
import math
import os
import platform
import shutil
import sys
from pathlib import Path

from .params import ParameterError

# Units of every column any problem writes (SI).
UNITS = {
    "time": "s", "strain": "1", "stress": "Pa", "chi": "1", "a": "m", "gdot_pl": "1/s",
    "chi_center": "1", "a_center": "m", "gdot_pl_center": "1/s", "a_edge": "m",
    "mean_gdot_pl": "1/s", "band_width": "m", "comminuted_width": "m",
    "plastic_work": "J/m^3", "fracture_energy": "J/m^3", "compaction_work": "J/m^3", "heat": "J/m^3",
    "dt": "s", "newton_its": "1", "y": "m", "x": "m",
}


def staging_dir(out: Path) -> Path:
    return out.parent / f".{out.name}.partial"


def check_output_dir(out: Path, force: bool):
    """Fail before any work if DIR cannot be written (exists without --force, unwritable parent)."""
    out = Path(out)
    if out.exists() and not force:
        raise ParameterError(f"output directory {out} exists; pass --force to replace it")
    if out.exists() and not out.is_dir():
        raise ParameterError(f"output path {out} exists and is not a directory")
    parent = out.parent if str(out.parent) else Path(".")
    probe = parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise ParameterError(f"output directory {out} is not writable ({probe} is not a writable "
                             "directory)")


def open_staging(out: Path) -> Path:
    stage = staging_dir(out)
    if stage.exists():
        shutil.rmtree(stage)
    stage.mkdir(parents=True)
    return stage


def finish_staging(stage: Path, out: Path):
    if out.exists():
        shutil.rmtree(out)
    stage.rename(out)


def discard_staging(stage: Path):
    shutil.rmtree(stage, ignore_errors=True)


class SeriesWriter:
    """series.csv: one row per accepted step, flushed after each batch of rows (append=True
    continues a file whose header is already there)."""

    def __init__(self, path: Path, columns, append: bool = False):
        self.columns = list(columns)
        self._file = open(path, "a" if append else "w", newline="")
        self._csv = csv.writer(self._file)
        if not append:
            self._csv.writerow(self.columns)

    def write(self, row: dict, flush: bool = True):
        values = [row[c] for c in self.columns]
        if not all(math.isfinite(float(v)) for v in values):
            bad = [c for c, v in zip(self.columns, values) if not math.isfinite(float(v))]
            raise FloatingPointError(f"non-finite {', '.join(bad)} at t = {row.get('time')}")
        self._csv.writerow([repr(float(v)) if isinstance(v, float) else v for v in values])
        if flush:
            self._file.flush()

    def flush(self):
        self._file.flush()

    def close(self):
        self._file.close()


def read_series(path: Path) -> dict:
    """series.csv as {column: numpy array}."""
    import numpy as np
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    data = np.array(rows[1:], dtype=float).reshape(-1, len(rows[0]))
    return {c: data[:, i] for i, c in enumerate(rows[0])}


def truncate_series(path: Path, n_rows: int):
    """Keep the header and the first n_rows data rows of series.csv (restart from a checkpoint)."""
    with open(path, newline="") as f:
        lines = f.readlines()
    with open(path, "w", newline="") as f:
        f.writelines(lines[:1 + n_rows])


def write_profile(directory: Path, strain: float, profile: dict):
    """profiles/strain_<value>.csv with columns y, chi, a, gdot_pl (and x in 2-D)."""
    cols = list(profile)
    bad = [c for c in cols if not all(math.isfinite(float(v)) for v in profile[c])]
    if bad:      # as SeriesWriter: no NaN or Inf ever reaches an output file
        raise FloatingPointError(f"non-finite {', '.join(bad)} in the profile at strain {strain:g}")
    directory.mkdir(exist_ok=True)
    path = directory / f"strain_{strain:g}.csv"
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for i in range(len(profile[cols[0]])):
            w.writerow([repr(float(profile[c][i])) for c in cols])
    return path


def versions() -> dict:
    """Versions of the software that produced a result."""
    from . import __version__
    out = {"fem_gouge": __version__, "python": sys.version.split()[0],
           "platform": platform.platform()}
    for mod in ("numpy", "scipy", "dolfinx", "ufl", "petsc4py", "mpi4py", "gmsh"):
        if mod in sys.modules:
            out[mod] = getattr(sys.modules[mod], "__version__", "?")
    if "petsc4py" in sys.modules:
        from petsc4py import PETSc
        out["petsc"] = ".".join(map(str, PETSc.Sys.getVersion()))
    return out


def write_json(path: Path, data: dict):
    def default(o):
        if hasattr(o, "tolist"):
            return o.tolist()
        if isinstance(o, Path):
            return str(o)
        raise TypeError(type(o))
    with open(path, "w") as f:
        json.dump(data, f, indent=2, default=default)
        f.write("\n")
