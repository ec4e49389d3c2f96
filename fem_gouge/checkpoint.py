"""Checkpoints: everything needed to continue a run exactly where it stopped, on any number of
MPI ranks.

A checkpoint is a folder DIR/checkpoint/ with
  meta.json        the scenario, the rows of series.csv written so far, the format number, the
                   sha256 of the resolved options and of the mesh, the name and sha256 of the
                   data file, and the sha256 of all that (so an edited meta.json is noticed);
  state-<h>.npz    the stepper's and the problem's state, one file whatever the number of ranks.

Partition independence.  problem.checkpoint_state() returns plain values (the same on every
rank: t, s, energies, ...) and `Distributed(keys, values)` entries: values along the last axis
belong to the partition-independent integer keys (BandProblem: the mesh's input node index
times the block size plus the component, the stress a key of its own; ElasticLayerProblem: per
dof, the input index of its node (P1 w, chi, a) or of its cell (DG0 gamma) and a component tag;
the kept Jacobian: a key per (row, column) pair).  save() gathers them to rank 0, which writes
each entry sorted by key (ghost copies dropped); restore() asks the freshly built problem for
its own layout (its checkpoint_state() keys), picks the values of each rank's keys on rank 0
and scatters them, so restore_state() receives arrays in its local layout, as if the run had
never stopped.  The stepper's difference array D is laid out as problem.state(), whose keys
are those of the problem's "state" entry.  A serial problem without Distributed entries
(PointProblem) is stored as it is.

Files are written to temporary names and renamed: the data file has a new name per content, and
meta.json, replaced last, names it, so the checkpoint on disk is always the old one or the new
one, never half of each.  restore() verifies everything (json, format, checksums, the data
file, kind, options and mesh against the rebuilt problem, the layout) on rank 0 before loading
anything, and every rank raises the same ParameterError if anything is wrong.
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import weakref
from pathlib import Path

import numpy as np

from .params import ParameterError
from .stepping import StepperState

FORMAT = 3   # 3: one file by mesh node (any number of ranks), checksums (2: per-rank files)
WRITER = "fem_gouge"
STEPPER_COUNTERS = ("steps", "rejected", "newton_failures", "newton_its")
STEPPER_FLOATS = ("t", "h", "newton_rate")
_KEYS, _VALUES = ".keys", ".values"      # npz names of a Distributed entry: name + suffix
_HEADER = ("__format__", "__options_sha256__", "__mesh_sha256__")


class Distributed:
    """Rank-local values (last axis) of partition-independent integer keys; keys may repeat
    across ranks (ghost copies) with equal values."""

    __slots__ = ("keys", "values")

    def __init__(self, keys, values):
        self.keys = np.asarray(keys, dtype=np.int64)
        self.values = np.asarray(values)
        if self.values.shape[-1:] != self.keys.shape:
            raise ValueError(f"values {self.values.shape} do not match keys {self.keys.shape}")


# --- hashes -------------------------------------------------------------------------------------
def _canonical(obj) -> str:
    return json.dumps(json.loads(json.dumps(obj)), sort_keys=True, separators=(",", ":"))


def _sha256_text(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def _meta_digest(meta: dict) -> str:
    return _sha256_text(_canonical({k: v for k, v in meta.items() if k != "meta_sha256"}))


# options added after checkpoints were first written, at the value that reproduces the runs
# before them: left out of scenario_hash at that value, so those checkpoints still resume
HASH_NEUTRAL = {"ends": "free", "columns": False}


def scenario_hash(scn) -> str:
    """sha256 of the resolved options of scn (scenario.to_options, without the HASH_NEUTRAL
    ones at their neutral value): what a checkpoint of a run of scn carries, and what a run
    directory's marker records (fem_gouge.output)."""
    from .scenario import to_options
    record = to_options(scn)
    options = record["options"]
    record["options"] = {k: v for k, v in options.items()
                         if not (k in HASH_NEUTRAL and v == HASH_NEUTRAL[k])}
    return _sha256_text(_canonical(record))


_MESH_HASHES = weakref.WeakKeyDictionary()


def mesh_hash(mesh, comm) -> str:
    """sha256 of the mesh in its input numbering: the node coordinates sorted by input index and
    the cells as sorted lists of input node indices, sorted; the same on any number of ranks
    (collective; cached per mesh)."""
    try:
        return _MESH_HASHES[mesh]
    except (KeyError, TypeError):
        pass
    from . import compat
    n_own = compat.owned_geometry_nodes(mesh)
    index = compat.geometry_original_indices(mesh)
    x = np.ascontiguousarray(compat.geometry_coordinates(mesh)[:n_own, :compat.gdim(mesh)],
                             dtype=np.float64)
    cells = np.sort(index[compat.cell_geometry_nodes(mesh)[:compat.num_cells_local(mesh)]],
                    axis=1)
    parts = comm.gather((index[:n_own], x, cells), root=0)
    digest = None
    if parts is not None:
        idx = np.concatenate([p[0] for p in parts])
        xs = np.concatenate([p[1] for p in parts])
        cs = np.concatenate([p[2] for p in parts])
        order = np.argsort(idx, kind="stable")
        cs = cs[np.lexsort(cs.T[::-1])] if cs.size else cs
        h = hashlib.sha256(f"{compat.cell_name(mesh)}:{xs.shape[1]}:".encode())
        for a in (idx[order].astype("<i8"), xs[order].astype("<f8"), cs.astype("<i8")):
            h.update(np.ascontiguousarray(a).tobytes())
        digest = h.hexdigest()
    digest = comm.bcast(digest, root=0)
    try:
        _MESH_HASHES[mesh] = digest
    except TypeError:
        pass
    return digest


def _problem_mesh_hash(problem, comm) -> str | None:
    mesh = getattr(problem, "mesh", None)
    return None if mesh is None else mesh_hash(mesh, comm)


# --- state <-> arrays ---------------------------------------------------------------------------
def _stepper_arrays(st: StepperState, state_keys) -> dict:
    out = {"stepper_order": st.order, "stepper_n_equal_steps": st.n_equal_steps,
           "stepper_D": st.D if state_keys is None else Distributed(state_keys, st.D)}
    for name in STEPPER_FLOATS:
        out[f"stepper_{name}"] = getattr(st, name)
    for name in STEPPER_COUNTERS:
        out[f"stepper_{name}"] = getattr(st, name)
    return out


def _stepper_state(data) -> StepperState:
    return StepperState(**{name: float(data[f"stepper_{name}"]) for name in STEPPER_FLOATS},
                        order=int(data["stepper_order"]),
                        n_equal_steps=int(data["stepper_n_equal_steps"]),
                        D=np.array(data["stepper_D"], dtype=float),
                        **{name: int(data[f"stepper_{name}"]) for name in STEPPER_COUNTERS})


def _all_entries(stepper, problem) -> dict:
    """{name: plain value or Distributed} of the stepper and the problem (collective)."""
    entries = dict(problem.checkpoint_state())
    state = entries.get("state")
    keys = state.keys if isinstance(state, Distributed) else None
    return {**_stepper_arrays(stepper.state, keys), **entries}


def _gather(comm, obj):
    """[obj of every rank] on rank 0 (None elsewhere)."""
    return comm.gather(obj, root=0)


# --- save ---------------------------------------------------------------------------------------
def save(directory: Path, comm, stepper, problem, meta: dict):
    """Write the checkpoint of the current accepted step (collective): gather the state to rank
    0, which writes one data file and then meta.json."""
    directory = Path(directory)
    rank, size = comm.rank, comm.size
    entries = _all_entries(stepper, problem)
    dist = {k: (v.keys, v.values) for k, v in entries.items() if isinstance(v, Distributed)}
    gathered = _gather(comm, dist)
    options_sha = scenario_hash(problem.scn)
    mesh_sha = _problem_mesh_hash(problem, comm)
    error = None
    if rank == 0:
        try:
            arrays = dict(zip(_HEADER, map(np.array, (FORMAT, options_sha or "",
                                                       mesh_sha or ""))))
            for name, value in entries.items():
                if isinstance(value, Distributed):
                    keys, values = _merge([g[name] for g in gathered])
                    arrays[name + _KEYS], arrays[name + _VALUES] = keys, values
                else:
                    arrays[name] = _plain(name, value)
            _write(directory, arrays, {**meta, "written_by": WRITER, "format": FORMAT,
                                       "ranks": size, "t": float(stepper.state.t),
                                       "options_sha256": options_sha, "mesh_sha256": mesh_sha})
        except Exception as exc:       # every rank must learn that the checkpoint failed
            error = f"{type(exc).__name__}: {exc}"
    error = comm.bcast(error, root=0)
    if error is not None:
        raise OSError(f"cannot write the checkpoint in {directory}: {error}")


def _plain(name, value) -> np.ndarray:
    a = np.asarray(np.nan if value is None else value)
    if a.dtype == object:
        raise TypeError(f"checkpoint entry {name!r} is not numeric")
    return a


def _merge(parts):
    """(sorted unique keys, their values) from the (keys, values) of every rank."""
    keys = np.concatenate([k for k, _ in parts])
    values = np.concatenate([v for _, v in parts], axis=-1)
    keys, first = np.unique(keys, return_index=True)
    return keys, np.ascontiguousarray(values[..., first])


def _write(directory: Path, arrays: dict, meta: dict):
    """The data file under a content name, then meta.json naming it (both atomic), then the
    files of older checkpoints."""
    directory.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    data = buf.getvalue()
    digest = hashlib.sha256(data).hexdigest()
    name = f"state-{digest[:16]}.npz"
    _atomic_write(directory / name, data)
    meta = {**meta, "files": {name: digest}}
    meta["meta_sha256"] = _meta_digest(meta)
    _atomic_write(directory / "meta.json", json.dumps(meta, indent=2).encode())
    for path in directory.iterdir():
        if path.name not in (name, "meta.json") and (path.suffix == ".npz" or ".tmp" in path.name):
            path.unlink(missing_ok=True)


def _atomic_write(path: Path, data: bytes):
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


# --- read and verify ---------------------------------------------------------------------------
def read_meta(directory: Path) -> dict:
    """meta.json of the checkpoint in `directory`, verified (format, writer, its own checksum);
    FileNotFoundError if there is none, ParameterError if it is damaged, foreign or edited."""
    path = Path(directory) / "meta.json"
    if not path.exists():
        raise FileNotFoundError(path)
    try:
        meta = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ParameterError(f"{path} is damaged (not valid JSON: {exc}); resume from another "
                             "copy or run the scenario again") from None
    known = ("written_by", "format", "ranks", "scenario", "series_rows")
    if not isinstance(meta, dict) or not any(k in meta for k in known) \
            or meta.get("written_by", WRITER) != WRITER:
        raise ParameterError(f"{path} is not the meta.json of a fem_gouge checkpoint")
    fmt = meta.get("format", 1)
    if fmt != FORMAT:
        raise ParameterError(f"{path} was written by another version of fem_gouge (checkpoint "
                             f"format {fmt}, this one reads {FORMAT}); run the scenario again")
    if meta.get("written_by") != WRITER:
        raise ParameterError(f"{path} is not the meta.json of a fem_gouge checkpoint")
    if meta.get("meta_sha256") != _meta_digest(meta):
        raise ParameterError(f"{path} was edited or is damaged (its content does not match its "
                             "checksum); resume from an unmodified checkpoint or run the "
                             "scenario again")
    missing = [k for k in ("scenario", "series_rows", "t", "files") if k not in meta]
    if missing or not isinstance(meta["files"], dict) or len(meta["files"]) != 1:
        raise ParameterError(f"{path} lacks {', '.join(missing) or 'its data file'}: not a "
                             "complete fem_gouge checkpoint")
    return meta


def _load_data(directory: Path, meta: dict) -> dict:
    """The verified content of the data file named by meta (rank 0)."""
    (name, digest), = meta["files"].items()
    path = directory / name
    if Path(name).name != name or not path.is_file():
        for other in sorted(directory.glob("state-*.npz")):
            theirs = _peek_options(other.read_bytes())
            if theirs is not None and theirs != meta.get("options_sha256"):
                raise ParameterError(f"checkpoint {directory}: its meta.json belongs to a run "
                                     f"with other options than {other.name} beside it (files "
                                     "mixed between checkpoints)")
        raise ParameterError(f"checkpoint {directory} is incomplete: its data file {name} is "
                             "missing")
    raw = path.read_bytes()
    if hashlib.sha256(raw).hexdigest() != digest:
        other = _peek_options(raw)
        if other is not None and other != meta.get("options_sha256"):
            raise ParameterError(f"checkpoint {directory}: {name} belongs to a run with other "
                                 "options than its meta.json (files mixed between checkpoints)")
        raise ParameterError(f"checkpoint {directory}: {name} is damaged (its sha256 does not "
                             "match meta.json)")
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as npz:
            data = {k: npz[k] for k in npz.files}
    except Exception as exc:
        raise ParameterError(f"checkpoint {directory}: {name} cannot be read ({exc})") from None
    header = [str(data.get(k, "")) for k in _HEADER]
    if header != [str(FORMAT), meta.get("options_sha256") or "", meta.get("mesh_sha256") or ""]:
        raise ParameterError(f"checkpoint {directory}: {name} does not belong to its meta.json "
                             "(format, options or mesh differ)")
    return data


def _peek_options(raw: bytes):
    """The options hash recorded in a data file, or None if it cannot be read."""
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as npz:
            return str(npz["__options_sha256__"])
    except Exception:
        return None


def _check_problem(directory: Path, meta: dict, problem, options_sha, mesh_sha):
    record = meta["scenario"]
    kind = record.get("kind") if isinstance(record, dict) else None
    if kind != problem.scn.kind:
        raise ParameterError(f"checkpoint {directory} is of a run of kind {kind!r}, not of this "
                             f"run's kind {problem.scn.kind!r}")
    if options_sha is not None and meta.get("options_sha256") != options_sha:
        raise ParameterError(f"checkpoint {directory} belongs to a run with other options than "
                             "this one (options hash differs)")
    if (meta.get("mesh_sha256") or None) != mesh_sha:
        raise ParameterError(f"checkpoint {directory} was written on another mesh than this "
                             "run's (mesh hash differs)")


def _pick(directory: Path, data: dict, layout: dict) -> dict:
    """The entries of one rank: plain values as stored, Distributed ones at the rank's keys
    (layout: {name: (keys, shape of values)})."""
    out = {}
    for name, (keys, shape) in layout.items():
        saved_keys, saved = data.get(name + _KEYS), data.get(name + _VALUES)
        if saved_keys is None or saved is None:
            raise ParameterError(f"checkpoint {directory} lacks the entry {name!r}")
        pos = np.searchsorted(saved_keys, keys)
        found = pos < len(saved_keys)
        found[found] = saved_keys[pos[found]] == keys[found]
        if not found.all() or saved.shape[:-1] != tuple(shape[:-1]):
            raise ParameterError(f"checkpoint {directory}: its {name!r} does not fit this "
                                 "run's mesh and unknowns")
        out[name] = saved[..., pos]
    return out


def restore(directory: Path, comm, stepper, problem):
    """Load the checkpoint in `directory` into a freshly built stepper and problem, on any
    number of ranks (collective).  Everything is verified first; a damaged, foreign or
    mismatched checkpoint raises the same ParameterError on every rank and loads nothing."""
    directory = Path(directory)
    rank = comm.rank
    entries = _all_entries(stepper, problem)      # the layout of this run
    layout = {k: (v.keys, v.values.shape) for k, v in entries.items()
              if isinstance(v, Distributed)}
    layouts = _gather(comm, layout)
    mesh_sha = _problem_mesh_hash(problem, comm)
    verdict, parts = None, None
    if rank == 0:
        try:
            meta = read_meta(directory)
            _check_problem(directory, meta, problem, scenario_hash(problem.scn), mesh_sha)
            data = _load_data(directory, meta)
            missing = [k for k in entries if k not in layout and k not in data]
            if missing:
                raise ParameterError(f"checkpoint {directory} lacks {', '.join(missing)}")
            plain = {k: data[k] for k in entries if k not in layout}
            parts = [{**plain, **_pick(directory, data, lay)} for lay in layouts]
        except FileNotFoundError:
            verdict = f"no checkpoint in {directory}"
        except ParameterError as exc:
            verdict = str(exc)
        except Exception as exc:       # never leave the other ranks waiting
            verdict = f"checkpoint {directory} cannot be restored ({type(exc).__name__}: {exc})"
    verdict = comm.bcast(verdict, root=0)
    if verdict is not None:
        raise ParameterError(verdict)
    mine = comm.scatter(parts, root=0)
    stepper.state = _stepper_state(mine)
    problem.restore_state(mine)
