"""Run outputs: the output directory, series.csv, profiles, summary.json, fields.xdmf.

Ownership.  A run claims its output directory DIR (`claim_new`, `claim_resume`): it takes an OS
lock `.<name>.lock` beside DIR for the whole run (a second run on DIR is refused, naming the
first), writes into a staging directory `.<name>.partial` beside DIR that carries the marker
file MARKER, and renames it to DIR when it ends (`Claim.publish`), so DIR never holds
half-written results.  fem_gouge deletes or replaces only directories holding its marker, never
a symlink, the working directory or one of its ancestors, and never a staging directory that
holds a checkpoint unless forced.  Only rank 0 touches these files (the fields' HDF5 data is
written by every rank, through dolfinx).
"""
from __future__ import annotations

import contextlib
import csv
import fcntl
import json
import math
import os
import platform
import shutil
import socket
import sys
import time
from pathlib import Path

from .params import ParameterError

# Units of every column any problem writes (SI).
UNITS = {
    "time": "s", "strain": "1", "stress": "Pa", "chi": "1", "a": "m", "gdot_pl": "1/s",
    "chi_center": "1", "a_center": "m", "gdot_pl_center": "1/s", "a_edge": "m",
    "Lambda": "1", "m": "1",
    "mean_gdot_pl": "1/s", "band_width": "m", "comminuted_width": "m",
    "plastic_work": "J/m^3", "fracture_energy": "J/m^3", "compaction_work": "J/m^3", "heat": "J/m^3",
    "diffusion_work": "J/m^3", "first_law_residual": "J/m^3",
    "dt": "s", "newton_its": "1", "y": "m", "x": "m",
    "elastic_energy": "J/m^3", "boundary_work": "J/m^3", "tau_norm": "Pa",
    "tip": "m", "integral_band_width": "m",
}


MARKER = ".fem_gouge-run"     # in every directory fem_gouge created: only those it deletes
NAME_MAX = 255                 # longest file name on the file systems we know
LONGEST_NAME = NAME_MAX - len("..partial")    # so that .<name>.partial still fits


def staging_dir(out: Path) -> Path:
    return out.parent / f".{out.name}.partial"


def lock_path(out: Path) -> Path:
    return out.parent / f".{out.name}.lock"


def is_ours(directory: Path) -> bool:
    """True if directory (not a symlink) was created by fem_gouge: it holds the marker file."""
    return directory.is_dir() and not directory.is_symlink() and (directory / MARKER).is_file()


def has_checkpoint(directory: Path) -> bool:
    return (directory / "checkpoint" / "meta.json").is_file()


def _check_path(out: Path, what: str = "output directory"):
    """Refuse output paths fem_gouge must never write or replace: symlinks, the working
    directory and its ancestors, over-long names."""
    if not out.name or out.name in (".", ".."):
        raise ParameterError(f"{what} {out}: the working directory or one of its ancestors; "
                             "give a new directory name")
    if len(out.name.encode()) > LONGEST_NAME:
        raise ParameterError(f"{what} {out}: the name is too long ({len(out.name)} characters; "
                             f"at most {LONGEST_NAME})")
    if out.is_symlink():
        raise ParameterError(f"{what} {out} is a symbolic link; give the directory it points "
                             "to, or a new name")
    real, cwd = Path(os.path.realpath(out)), Path(os.path.realpath(os.getcwd()))
    if real == cwd or real in cwd.parents or real == Path(real.anchor):
        raise ParameterError(f"{what} {out} is the working directory or one of its ancestors; "
                             "fem_gouge never replaces it: give a new directory name")
    if out.exists() and not out.is_dir():
        raise ParameterError(f"{what} {out} exists and is not a directory")


class Claim:
    """What one run owns: its output directory `out`, the staging directory `stage` it writes
    into, and (on the process that claimed it) an OS lock held for the whole run, so that a
    second run on the same `out` is refused.  Pickled to other MPI ranks without the lock."""

    def __init__(self, out: Path, stage: Path, lock_fd: int | None, replace: bool,
                 created: tuple = (), was_published: bool = False):
        self.out, self.stage, self.replace = out, stage, replace
        self.created = tuple(created)     # parent directories of out this run created
        self.was_published = was_published   # resume: the run was in DIR (not in staging)
        self._lock_fd = lock_fd

    def __getstate__(self):
        return {**self.__dict__, "_lock_fd": None}

    def publish(self):
        """Make the staging directory DIR by atomic rename (an old DIR of fem_gouge's, which
        --force allowed to replace, is renamed away first and deleted after)."""
        old = None
        if self.out.exists() or self.out.is_symlink():
            if not (self.replace and is_ours(self.out)):
                raise ParameterError(f"{self.out} appeared during the run; the results are "
                                     f"kept in {self.stage}")
            old = self.out.parent / f".{self.out.name}.replaced-{os.getpid()}"
            os.rename(self.out, old)
        os.rename(self.stage, self.out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        self.stage = self.out

    @contextlib.contextmanager
    def publishing(self):
        """For a command that fills its staging directory in one go (sweep, sensitivity, fit):
        yields the staging directory; publishes it when the block ends, discards it if the block
        or the publishing raises, and releases the lock either way."""
        try:
            yield self.stage
            self.publish()
        except BaseException:
            self.discard()
            raise
        finally:
            self.release()

    def put_back(self):
        """A resumed run that ends early goes back where it was: DIR, or the staging directory
        a killed run left (which `fem-gouge run` then still refuses to discard unforced)."""
        if self.was_published:
            self.publish()

    def discard(self):
        """Delete the staging directory (it is ours: it holds the marker)."""
        if is_ours(self.stage):
            shutil.rmtree(self.stage, ignore_errors=True)

    def release(self):
        """Remove the lock file and release the lock; then remove the parent directories this
        run created if nothing else is in them (a run that left nothing leaves no empty
        directories either)."""
        if self._lock_fd is not None:
            _unlock(self.out, self._lock_fd)
            self._lock_fd = None
            _remove_empty(self.created)


def _unlock(out: Path, fd: int):
    """Remove the lock file of out and release the lock held by fd (a run that opened the old
    file before the unlink finds it replaced when it gets the lock, and retries: see _lock)."""
    with contextlib.suppress(FileNotFoundError):
        os.unlink(lock_path(out))
    os.close(fd)        # closing the descriptor releases the flock


def _remove_empty(directories):
    """Remove the directories, deepest first, that are empty (os.rmdir refuses the others)."""
    for d in directories:
        with contextlib.suppress(OSError):
            os.rmdir(d)


def _lock(out: Path) -> int:
    """Take the run lock of out (flock on .<name>.lock beside it); a busy lock is refused
    naming the run that holds it."""
    path = lock_path(out)
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
        except OSError as exc:
            raise ParameterError(f"output directory {out}: cannot write in {out.parent} "
                                 f"({exc.strerror})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 512, 0).decode(errors="replace").strip() or "another process"
            os.close(fd)
            raise ParameterError(f"output directory {out} is being written by another "
                                 f"fem-gouge run ({holder}); wait for it to end or stop it") \
                from None
        try:      # the file may have been replaced between open and flock: lock the current one
            same = os.path.samestat(os.fstat(fd), os.stat(path))
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()}, started "
                  f"{time.strftime('%Y-%m-%d %H:%M:%S')}\n".encode(), 0)
    return fd


def _make_stage(out: Path, identity: dict) -> Path:
    """The staging directory of out, created with its marker holding identity (the write is the
    test: as root, os.access says yes to a read-only file system)."""
    stage = staging_dir(out)
    try:
        stage.mkdir()
        (stage / MARKER).write_text(json.dumps({"created_by": "fem_gouge", "pid": os.getpid(),
                                                "time": time.time(), **identity}) + "\n")
    except OSError as exc:
        shutil.rmtree(stage, ignore_errors=True)
        raise ParameterError(f"output directory {out} is not writable: cannot write {stage} "
                             f"({exc.strerror})") from None
    return stage


def read_marker(directory: Path) -> dict:
    """What the marker of a directory of fem_gouge's says ({} if it cannot be read)."""
    try:
        return json.loads((directory / MARKER).read_text())
    except (OSError, ValueError):
        return {}


def claim_new(out: Path, force: bool, identity: dict | None = None) -> Claim:
    """Claim out for a new run: check it, lock it, clear what a killed run left (only if it is
    ours and holds no checkpoint, or with force) and create the staging directory, whose marker
    records identity (what the run is: see runner).  Every refusal is a ParameterError saying
    why, raised before anything is written."""
    out = Path(out)
    _check_path(out)
    if out.exists():
        if not force:
            raise ParameterError(f"output directory {out} exists; pass --force to replace it")
        if not is_ours(out):
            raise ParameterError(f"output directory {out} exists and was not created by "
                                 f"fem_gouge (no {MARKER} in it); --force replaces only "
                                 "fem_gouge's own output directories: remove it yourself or "
                                 "choose another name")
    created = [p for p in (out.parent, *out.parent.parents) if not os.path.lexists(p)]
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        _remove_empty(created)
        raise ParameterError(f"output directory {out} is not writable: cannot create "
                             f"{out.parent} ({exc.strerror})") from None
    try:
        fd = _lock(out)
    except BaseException:
        _remove_empty(created)
        raise
    try:
        stage = staging_dir(out)
        if stage.is_symlink() or (stage.exists() and not is_ours(stage)):
            raise ParameterError(f"{stage} exists and was not created by fem_gouge; remove it "
                                 f"yourself before writing {out}")
        if stage.exists():
            if has_checkpoint(stage) and not force:
                raise ParameterError(f"{stage} holds the checkpoint of an interrupted run of "
                                     f"{out}: continue it with `fem-gouge resume {out}`, or "
                                     "pass --force to discard it")
            shutil.rmtree(stage)       # what a killed run left (ours), or --force
        stage = _make_stage(out, identity or {})
    except BaseException:
        _unlock(out, fd)               # a refused run leaves no lock file behind
        _remove_empty(created)
        raise
    return Claim(out, stage, fd, replace=force, created=created)


def claim_resume(directory: Path) -> Claim:
    """Claim an interrupted run for resuming: directory is DIR, or its staging directory after
    a hard kill; DIR is moved back into staging (atomic rename) while the run goes on."""
    directory = Path(directory)
    name = directory.name
    out = directory.with_name(name[1:-len(".partial")]) \
        if name.startswith(".") and name.endswith(".partial") else directory
    _check_path(out, "run directory")
    if not directory.exists() and has_checkpoint(staging_dir(out)):
        directory = staging_dir(out)          # DIR of a killed run: its staging directory
    if directory.is_symlink() or not directory.is_dir():
        raise ParameterError(f"{directory} is not a run directory")
    if not is_ours(directory):
        raise ParameterError(f"{directory} was not written by fem_gouge (no {MARKER} in it)")
    if not has_checkpoint(directory):
        raise ParameterError(f"no checkpoint in {directory}: only runs interrupted by a signal, "
                             "or run with --checkpoint-every N, can be resumed")
    fd = _lock(out)
    try:
        stage = staging_dir(out)
        if directory != stage:
            if stage.exists() or stage.is_symlink():
                raise ParameterError(f"{stage} exists beside {out}: a run of {out} was "
                                     "killed after this one was interrupted; resume one of "
                                     f"them (`fem-gouge resume {stage}`) or remove the other")
            os.rename(directory, stage)
    except BaseException:
        _unlock(out, fd)
        raise
    return Claim(out, stage, fd, replace=False, was_published=directory != stage)


@contextlib.contextmanager
def locked_run(directory: Path):
    """Hold the run lock of a published run directory DIR (yielded as its real path) while files
    are added to it (the figures of `fem-gouge plot`): refused if DIR is not fem_gouge's, or
    while a run, a resume or a --force replacement holds it."""
    directory = Path(os.path.realpath(directory))       # also `.` and a symlink to DIR
    if directory.name.startswith(".") and directory.name.endswith(".partial"):
        raise ParameterError(f"{directory} is the staging directory of a run that has not "
                             "ended: resume it (`fem-gouge resume`) or let it finish first")
    if not is_ours(directory):
        raise ParameterError(f"{directory} is not a run directory of fem_gouge's (no {MARKER} "
                             "in it)")
    fd = _lock(directory)
    try:
        if not is_ours(directory):          # replaced between the check and the lock
            raise ParameterError(f"{directory} was replaced while waiting for its lock")
        yield directory
    finally:
        _unlock(directory, fd)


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


def count_series_rows(path: Path) -> int:
    """Data rows of series.csv (0 if it is missing)."""
    if not path.exists():
        return 0
    with open(path, newline="") as f:
        return max(sum(1 for _ in f) - 1, 0)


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


# --- fields.xdmf ------------------------------------------------------------------------------
class FieldWriter:
    """XDMF time series of P1 fields on a mesh (a band's: fem_gouge.band_outputs.OUTPUT_FIELDS).

    dolfinx's XDMFFile (fem_gouge.compat.XDMFWriter) writes the heavy data (HDF5) and one
    temporal collection per function; close() then rewrites the small XML index on rank 0 into
    one temporal collection whose grids carry all fields of a time (and spells the topology
    names as the XDMF standard does: compat.XDMF_TOPOLOGY_NAMES), the layout meshio's
    TimeSeriesReader and ParaView both read."""

    def __init__(self, comm, mesh, fields, path):
        """fields() -> {name: Function} of the state to write, brought up to date.  Write to
        path; if path exists (a resumed run), write a segment file beside it and append the
        segment's times to path on close()."""
        self.comm, self.mesh, self.fields = comm, mesh, fields
        self.main = Path(path)
        self._xdmf = None
        self._closed = True

    def _open(self):
        self.path = self.main
        if self.main.exists():
            k = 1
            while self.main.with_name(f"{self.main.stem}.part{k}.xdmf").exists():
                k += 1
            self.path = self.main.with_name(f"{self.main.stem}.part{k}.xdmf")
        self.comm.barrier()
        from . import compat
        self._xdmf = compat.XDMFWriter(self.comm, self.path, self.mesh)
        self._closed = False

    def write(self, t: float):
        if self._closed:
            self._open()
        for function in self.fields().values():
            self._xdmf.write_function(function, t)

    def sync(self):
        """Close the current file so that everything written so far survives a hard kill; the
        next write() starts a new segment (called at every checkpoint)."""
        self.close()

    def close(self):
        if self._closed:
            return
        self._closed = True
        self._xdmf.close()
        self.comm.barrier()
        if self.comm.rank == 0:
            merge_xdmf_collections(self.path)
            if self.path != self.main:
                append_xdmf(self.main, self.path)
        self.comm.barrier()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


XINCLUDE = "http://www.w3.org/2001/XInclude"      # the XInclude namespace of the standard


def _include(step):
    """The xi:include element of a time step grid, in whichever namespace dolfinx spelled it
    (compat.XDMF_XINCLUDE_NAMESPACES), moved to the standard one (ParaView's reader knows only
    that one: with dolfinx 0.9's https spelling it finds no mesh and crashes), or None."""
    from .compat import XDMF_XINCLUDE_NAMESPACES
    for namespace in XDMF_XINCLUDE_NAMESPACES:
        include = step.find(f"{{{namespace}}}include")
        if include is not None:
            include.tag = f"{{{XINCLUDE}}}include"
            return include
    return None


def merge_xdmf_collections(path):
    """Rewrite an XDMF file with one temporal collection per function into one collection of
    grids, one per time, each holding every function's attribute at that time; topology names
    as the standard spells them (compat.XDMF_TOPOLOGY_NAMES)."""
    import xml.etree.ElementTree as ET
    from .compat import XDMF_TOPOLOGY_NAMES
    ET.register_namespace("xi", XINCLUDE)
    tree = ET.parse(str(path))
    domain = tree.getroot().find("Domain")
    grids = list(domain)
    collections = [g for g in grids if g.get("GridType") == "Collection"]
    for g in grids:
        topo = g.find("Topology")
        if topo is not None and topo.get("TopologyType") in XDMF_TOPOLOGY_NAMES:
            topo.set("TopologyType", XDMF_TOPOLOGY_NAMES[topo.get("TopologyType")])
    if not collections:
        tree.write(str(path), xml_declaration=True, encoding="utf-8")
        return
    times = {}
    for coll in collections:
        for step in coll.findall("Grid"):
            t = step.find("Time").get("Value")
            entry = times.setdefault(t, {"include": _include(step),
                                         "attributes": []})
            entry["attributes"] += step.findall("Attribute")
        domain.remove(coll)
    merged = ET.SubElement(domain, "Grid", Name="fields", GridType="Collection",
                           CollectionType="Temporal")
    for t in sorted(times, key=float):
        step = ET.SubElement(merged, "Grid", Name="fields", GridType="Uniform")
        if times[t]["include"] is not None:
            step.append(times[t]["include"])
        ET.SubElement(step, "Time", Value=t)
        for att in times[t]["attributes"]:
            step.append(att)
    ET.indent(tree)
    tree.write(str(path), xml_declaration=True, encoding="utf-8")


def _temporal_collection(domain):
    return next(g for g in domain if g.get("GridType") == "Collection")


def append_xdmf(main, segment):
    """Append the time steps of the XDMF file `segment` (same fields, its own mesh copy) to the
    temporal collection of `main`; the segment's steps carry their mesh explicitly, so that
    main's index stays valid whatever order the meshes were written in."""
    import copy
    import xml.etree.ElementTree as ET
    ET.register_namespace("xi", XINCLUDE)
    main_tree, seg_tree = ET.parse(str(main)), ET.parse(str(segment))
    seg_domain = seg_tree.getroot().find("Domain")
    mesh_grid = next(g for g in seg_domain if g.get("GridType") == "Uniform")
    topology, geometry = mesh_grid.find("Topology"), mesh_grid.find("Geometry")
    collection = _temporal_collection(main_tree.getroot().find("Domain"))
    for step in _temporal_collection(seg_domain).findall("Grid"):
        include = _include(step)
        if include is not None:
            step.remove(include)
        step.insert(0, copy.deepcopy(geometry))
        step.insert(0, copy.deepcopy(topology))
        collection.append(step)
    ET.indent(main_tree)
    main_tree.write(str(main), xml_declaration=True, encoding="utf-8")


def truncate_xdmf(path, t_max: float):
    """Drop the time steps after t_max from an XDMF time series (restart from a checkpoint), and
    the segment files of a killed run that its index does not list."""
    import xml.etree.ElementTree as ET
    ET.register_namespace("xi", XINCLUDE)
    path = Path(path)
    listed = path.read_text()
    for segment in path.parent.glob(f"{path.stem}.part*.xdmf"):
        if f"{segment.stem}.h5" not in listed:
            segment.unlink()
            segment.with_suffix(".h5").unlink(missing_ok=True)
    tree = ET.parse(str(path))
    collection = _temporal_collection(tree.getroot().find("Domain"))
    for step in collection.findall("Grid"):
        if float(step.find("Time").get("Value")) > t_max * (1 + 1e-12):
            collection.remove(step)
    tree.write(str(path), xml_declaration=True, encoding="utf-8")
