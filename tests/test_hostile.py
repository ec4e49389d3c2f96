"""Hostile inputs and faults (issue 11, part 7): a table of cases, each with the exit code it must
give, run in a sandbox of a user's files; after each, nothing outside the run's own directory
(DIR, .DIR.partial, .DIR.lock) may have changed, and a case that must exit 2 may change nothing
at all.  Exit-2 errors are one line `fem-gouge: error: ...`; no case prints a traceback (except
the planted bug, whose report is one).  Signals land at a known phase through
tests/fault_injection.py; an interrupted run must be resumable to the uninterrupted result.

The sandbox, around the working directory `work` of the run:

    root/ README.txt  secret.key (0600)  bin/tool.sh (0755)  deep/a/b/c/leaf.txt
      outer/ notes.txt  readonly.txt (0444)  data/{x.csv, sub/y.csv}
        work/   <- cwd   paper.tex  script.py (0755)  empty_dir/  mine/{notes.txt, sub/x.dat}
                         link_to_mine -> mine   dangling -> nowhere   link_up -> ../notes.txt
                         abs_link -> root/README.txt

At the end of the file the table's counts are printed: tried / clean (the expected code, one
line, no traceback, nothing outside changed, the case's own check) / traceback / hang / lost
data (something that existed was changed or deleted, or a promised result or checkpoint is
missing) / other (a wrong code, a file written outside, a failed check).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fem_gouge.output import read_series

from conftest import FEM_GOUGE

ROOT = Path(__file__).resolve().parents[1]
INJECT = ROOT / "tests" / "fault_injection.py"
PY = sys.executable
MPI_TIMEOUT = 30.0          # every 2-rank case ends within this (a timeout fails the case)

# Cheap runs, without figures (the default) except where they are the phase under test.
FAST = ("homogeneous-fast", "--set", "end_strain=0.1", "--quiet")
FAST_PLOTS = (*FAST, "--plots")
BAND = ("disorder-limited", "--set", "end_strain=0.2", "--quiet")
SLOW = ("homogeneous-slow", "--quiet")
FIGURES = ("stress_strain.png", "energy.png", "grain_size.png")

# --- cases that fail until other changes are merged: marked xfail (strict=False) -------------
# Written before the merge of main (9250719: input hygiene, checkpoint format 3), these failed on
# 9783789 and pass since, so none is marked now:
#   input hygiene: scenario-is-directory, scenario-is-directory-toml, scenario-binary,
#     scenario-not-utf8, scenario-name-is-a-path, scenario-name-is-absolute, set-rtol-100,
#     msh-file-2d-for-band, chibar-above-chi-hat0, sweep-jobs-0, mpi-unreadable-scenario;
#   checkpoint format: resume-meta-garbage, resume-meta-missing-keys, resume-npz-truncated,
#     resume-npz-missing, resume-swapped-checkpoint, resume-swapped-kind, SIGINT-startup,
#     SIGTERM-steps-band-resumed-on-2-ranks.
NEEDS_INPUT_HYGIENE: set[str] = set()
NEEDS_CHECKPOINT_FORMAT: set[str] = set()


# --- the sandbox -------------------------------------------------------------------------------
class Sandbox:
    def __init__(self, tmp: Path):
        self.tmp = tmp
        self.root = tmp / "root"
        self.outer = self.root / "outer"
        self.cwd = self.outer / "work"
        files = {
            self.root / "README.txt": (b"the user's readme\n", 0o644),
            self.root / "secret.key": (b"0123456789abcdef\n", 0o600),
            self.root / "bin" / "tool.sh": (b"#!/bin/sh\necho tool\n", 0o755),
            self.root / "deep" / "a" / "b" / "c" / "leaf.txt": (b"leaf\n", 0o644),
            self.outer / "notes.txt": (b"notes beside the working directory\n", 0o644),
            self.outer / "readonly.txt": (b"read only\n", 0o444),
            self.outer / "data" / "x.csv": (b"x,y\n1,2\n", 0o644),
            self.outer / "data" / "sub" / "y.csv": (b"y\n3\n", 0o640),
            self.cwd / "paper.tex": (b"\\documentclass{article}\n", 0o644),
            self.cwd / "script.py": (b"print('hello')\n", 0o755),
            self.cwd / "mine" / "notes.txt": (b"a user's file\n", 0o644),
            self.cwd / "mine" / "sub" / "x.dat": (bytes(range(256)), 0o600),
        }
        for path, (data, mode) in files.items():
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
            path.chmod(mode)
        (self.cwd / "empty_dir").mkdir()
        (self.cwd / "link_to_mine").symlink_to("mine")
        (self.cwd / "dangling").symlink_to("nowhere")
        (self.cwd / "link_up").symlink_to("../notes.txt")
        (self.cwd / "abs_link").symlink_to(self.root / "README.txt")
        self.procs = []

    def path(self, name) -> Path:
        """A path given relative to the working directory, normalised without following links."""
        return Path(os.path.abspath(self.cwd / name))

    def snapshot(self, exclude=()) -> dict:
        """{relative path: (kind, mode, content hash or link target)} of the whole tree, without
        the excluded paths (and what is under them)."""
        excluded = {str(p) for p in exclude}
        tree = {}
        for top, dirs, files in os.walk(self.root, followlinks=False):
            for name in sorted(dirs + files):
                full = os.path.join(top, name)
                if full in excluded:
                    if name in dirs:
                        dirs.remove(name)
                    continue
                st = os.lstat(full)
                rel = os.path.relpath(full, self.root)
                if stat.S_ISLNK(st.st_mode):
                    tree[rel] = ("link", stat.S_IMODE(st.st_mode), os.readlink(full))
                elif stat.S_ISDIR(st.st_mode):
                    tree[rel] = ("dir", stat.S_IMODE(st.st_mode), None)
                else:
                    with open(full, "rb") as f:
                        digest = hashlib.sha256(f.read()).hexdigest()
                    tree[rel] = ("file", stat.S_IMODE(st.st_mode), digest)
            tree[os.path.relpath(top, self.root)] = ("dir", stat.S_IMODE(os.lstat(top).st_mode), None)
        return tree

    def own(self, names) -> list[Path]:
        """DIR, .DIR.partial and .DIR.lock of each run directory name."""
        paths = []
        for name in names:
            p = self.path(name)
            paths += [p, p.parent / f".{p.name}.partial", p.parent / f".{p.name}.lock"]
        return paths

    # --- processes ---
    def _command(self, args, inject):
        if inject is None:
            return [str(FEM_GOUGE), *map(str, args)]
        return [PY, str(INJECT), *map(str, inject), "--", *map(str, args)]

    def start(self, *args, inject=None, env=None) -> subprocess.Popen:
        proc = subprocess.Popen(self._command(args, inject), cwd=self.cwd, env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                start_new_session=True)
        self.procs.append(proc)
        return proc

    def finish(self, proc, timeout=120.0, t0=None) -> "Result":
        t0 = time.monotonic() if t0 is None else t0
        try:
            out, err = proc.communicate(timeout=max(timeout - (time.monotonic() - t0), 0.1))
            hang = False
        except subprocess.TimeoutExpired:
            _kill_group(proc)
            out, err = proc.communicate()
            hang = True
        return Result(proc.returncode, out, err, time.monotonic() - t0, hang)

    def run(self, *args, inject=None, timeout=120.0, env=None) -> "Result":
        t0 = time.monotonic()
        return self.finish(self.start(*args, inject=inject, env=env), timeout, t0)

    def mpirun(self, n, *args, inject=(0, 0, "none"), timeout=MPI_TIMEOUT, during=None):
        """fem-gouge ARGS under `mpirun -n n`, through fault_injection (which writes each rank's
        exit code: Result.rank_codes); during(proc) is called once it has started."""
        codes = self.tmp / f"codes{len(self.procs)}"
        codes.mkdir()
        env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
                   FAULT_CODES=str(codes))
        env.setdefault("PYTHONPATH", "")
        env.pop("OMPI_MCA_rmaps_base_oversubscribe", None)
        cmd = ["mpirun", "--oversubscribe", "-n", str(n), "-x", "PYTHONPATH", "-x", "FAULT_CODES",
               PY, str(INJECT), *map(str, inject), "--", *map(str, args)]
        t0 = time.monotonic()
        proc = subprocess.Popen(cmd, cwd=self.cwd, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, start_new_session=True)
        self.procs.append(proc)
        if during is not None:
            during(proc)
        res = self.finish(proc, timeout, t0)
        res.rank_codes = {int(p.name[4:]): int(p.read_text()) for p in codes.glob("rank*")}
        return res

    def close(self):
        for proc in self.procs:
            if proc.poll() is None:
                _kill_group(proc)
                proc.wait()


def _kill_group(proc):
    """SIGKILL the process group of a process this file started (mpirun and its ranks)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


@dataclasses.dataclass
class Result:
    code: int
    stdout: str
    stderr: str
    elapsed: float
    hang: bool
    rank_codes: dict = dataclasses.field(default_factory=dict)


class LostData(AssertionError):
    """A result or checkpoint that must exist does not, or one that existed was damaged."""


# --- references: the uninterrupted runs the resumed ones must equal ------------------------------
REFERENCES: dict[str, dict] = {}


@pytest.fixture(scope="module")
def references(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("references")
    for key, args in (("fast", FAST), ("band", BAND), ("slow", SLOW)):
        r = subprocess.run([str(FEM_GOUGE), "run", *args, "--out", key], cwd=tmp,
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        REFERENCES[key] = read_series(tmp / key / "series.csv")
    return REFERENCES


def same_series(sb, name, ref, rtol=1e-12):
    series = read_series(sb.path(name) / "series.csv")
    expected = REFERENCES[ref]
    assert list(series) == list(expected), "columns differ"
    assert len(series["time"]) == len(expected["time"]), \
        f"{len(series['time'])} rows, the uninterrupted run has {len(expected['time'])}"
    for c in expected:
        np.testing.assert_allclose(series[c], expected[c], rtol=rtol, atol=1e-300, err_msg=c)


def summary(sb, name) -> dict:
    path = sb.path(name) / "summary.json"
    if not path.is_file():
        raise LostData(f"{path} is missing")
    return json.loads(path.read_text())


def is_complete(sb, name, ref=None):
    """DIR holds a complete run (equal to the uninterrupted one) and nothing is left beside."""
    s = summary(sb, name)
    assert s["status"] == "complete", s["status"]
    assert not (sb.path(name) / "checkpoint").exists()
    p = sb.path(name)
    assert not (p.parent / f".{p.name}.partial").exists(), "staging directory left"
    assert not (p.parent / f".{p.name}.lock").exists(), "lock file left"
    if ref is not None:
        same_series(sb, name, ref)


def resumes(sb, name, ref, where=None, ranks=1):
    """`fem-gouge resume WHERE` (default DIR) finishes with exit 0 and the uninterrupted result."""
    where = where or name
    if ranks == 1:
        r = sb.run("resume", where, "--quiet")
    else:
        r = sb.mpirun(ranks, "resume", where, "--quiet")
    assert r.code == 0, f"resume {where}: exit {r.code}: {r.stderr}"
    assert "Traceback" not in r.stderr
    is_complete(sb, name, ref)


def interrupted(sb, name):
    """DIR holds an interrupted run with its checkpoint."""
    s = summary(sb, name)
    assert s["status"] == "interrupted", s["status"]
    if not (sb.path(name) / "checkpoint" / "meta.json").is_file():
        raise LostData(f"no checkpoint in {name}")


def staged_checkpoint(sb, name):
    p = sb.path(name)
    if not (p.parent / f".{p.name}.partial" / "checkpoint" / "meta.json").is_file():
        raise LostData(f"no checkpoint in .{p.name}.partial")


def replaced(sb, name, end_strain):
    is_complete(sb, name)
    assert summary(sb, name)["options"]["end_strain"] == end_strain, "not replaced"


def nothing_of(sb, name):
    p = sb.path(name)
    for q in (p, p.parent / f".{p.name}.partial", p.parent / f".{p.name}.lock"):
        assert not q.exists() and not q.is_symlink(), f"{q} left"


# --- set-ups ------------------------------------------------------------------------------------
def earlier(name, args=FAST):
    """Own earlier results in DIR."""
    def setup(sb):
        r = sb.run("run", *args, "--out", name)
        assert r.code == 0, r.stderr
    return setup


def killed(name, every=None, step=60, args=BAND):
    """A run SIGKILLed at accepted step `step` (with --checkpoint-every `every`): its staging
    directory and lock file are left."""
    def setup(sb):
        extra = ("--checkpoint-every", every) if every else ()
        r = sb.run("run", *args, "--out", name, *extra, inject=(0, step, "kill"))
        assert r.code == -signal.SIGKILL, r.stderr
        p = sb.path(name)
        assert (p.parent / f".{p.name}.partial").is_dir()
        if every:
            staged_checkpoint(sb, name)
    return setup


def stopped(name, args=BAND, step=50, sig="SIGINT"):
    """A run interrupted at step `step`: DIR with status interrupted and a checkpoint."""
    def setup(sb):
        r = sb.run("run", *args, "--out", name, inject=(0, step, f"{sig}@steps"))
        assert r.code == 128 + getattr(signal, sig), r.stderr
        interrupted(sb, name)
    return setup


def chain(*setups):
    def setup(sb):
        for s in setups:
            s(sb)
    return setup


def write(name, data, mode=None):
    """A file in the working directory: data bytes, text, or data(sb) giving either."""
    def setup(sb):
        nonlocal data
        if callable(data):
            data = data(sb)
        p = sb.cwd / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data.encode() if isinstance(data, str) else data)
        if mode is not None:
            p.chmod(mode)
    return setup


def mkdir(name, marker=False):
    def setup(sb):
        (sb.cwd / name).mkdir(parents=True)
        (sb.cwd / name / "user.txt").write_text("the user's\n")
        if marker:
            (sb.cwd / name / ".fem_gouge-run").write_text("{}\n")
    return setup


def symlink(name, target):
    def setup(sb):
        (sb.cwd / name).symlink_to(target)
    return setup


def scenario_text(edit=None, name=None) -> str:
    from fem_gouge.scenario import builtin_dir
    text = (builtin_dir() / "homogeneous-fast.toml").read_text()
    text = text.replace("end_strain = 1.0", "end_strain = 0.1")
    if name is not None:
        text = text.replace('name = "homogeneous-fast"', f'name = "{name}"')
    if edit is not None:
        text = text.replace(*edit)
    return text + "\n[output]\nplots = false\n"


MESH_2D = """$MeshFormat
2.2 0 8
$EndMeshFormat
$Nodes
4
1 0 -1 0
2 0.5 -1 0
3 0.5 1 0
4 0 1 0
$EndNodes
$Elements
2
1 2 2 1 1 1 2 3
2 2 2 1 1 1 3 4
$EndElements
"""


def damage_checkpoint(name, how):
    """Damage the checkpoint (meta.json and its state-<hash>.npz) of the interrupted run DIR."""
    def setup(sb):
        ckpt = sb.path(name) / "checkpoint"
        states = sorted(ckpt.glob("*.npz"))
        if how == "meta-garbage":
            (ckpt / "meta.json").write_text("{not json")
        elif how == "meta-keys":
            (ckpt / "meta.json").write_text(json.dumps({"format": 3}))
        elif how == "meta-edited":          # a plausible edit: the checksum must notice it
            meta = json.loads((ckpt / "meta.json").read_text())
            meta["series_rows"] -= 5
            (ckpt / "meta.json").write_text(json.dumps(meta))
        elif how == "meta-missing":
            (ckpt / "meta.json").unlink()
        elif how == "npz-truncated":
            data = states[0].read_bytes()
            states[0].write_bytes(data[:len(data) // 2])
        elif how == "npz-bitflip":
            data = bytearray(states[0].read_bytes())
            data[len(data) // 2] ^= 0xFF
            states[0].write_bytes(bytes(data))
        elif how == "npz-missing":
            for f in states:
                f.unlink()
        elif how.startswith("npz-of:"):     # another run's data file under this one's name
            other = sorted((sb.path(how[7:]) / "checkpoint").glob("*.npz"))[0]
            shutil.copyfile(other, states[0])
        elif how.startswith("swap:"):       # the checkpoint of another run put in its place
            other = sb.path(how[5:]) / "checkpoint"
            shutil.rmtree(ckpt)
            shutil.copytree(other, ckpt)
        elif how == "series-short":
            series = sb.path(name) / "series.csv"
            lines = series.read_text().splitlines(keepends=True)
            series.write_text("".join(lines[:10]))
        else:
            raise ValueError(how)
    return setup


# --- concurrency: a run caught holding its lock (fault_injection pause) ---------------------------
def wait_for(path: Path, proc, timeout=60.0):
    t0 = time.monotonic()
    while not path.exists():
        if proc.poll() is not None:
            raise AssertionError(f"the first run ended (exit {proc.returncode}) before it paused:"
                                 f" {proc.stderr.read()}")
        if time.monotonic() - t0 > timeout:
            raise TimeoutError(path)
        time.sleep(0.02)


def while_held(first, second, name, ref=None, step=20):
    """Start `first` (fem-gouge arguments), pause it at accepted step `step` holding the lock of
    DIR, run `second` (which must exit 2 naming the first); then let the first go on, to a
    complete DIR.  Returns the second's Result (the first's in .first)."""
    def action(sb):
        gate = sb.tmp / "gate"
        a = sb.start(*first, inject=(0, step, f"pause:{gate}"))
        wait_for(Path(f"{gate}.paused0"), a)
        b = sb.run(*second, timeout=60)
        Path(f"{gate}.go").touch()
        b.first = sb.finish(a, timeout=120)
        b.first_pid = a.pid
        return b

    def check(sb, b):
        assert b.first.code == 0, f"first run: exit {b.first.code}: {b.first.stderr}"
        assert "Traceback" not in b.first.stderr
        assert f"pid {b.first_pid} " in b.stderr, f"does not name pid {b.first_pid}: {b.stderr}"
        is_complete(sb, name, ref)
    return action, check


def racing(cmd_a, cmd_b, name, ref=None):
    """Start two commands at once: one exits 0, the other 2, and DIR is complete."""
    def action(sb):
        a, b = sb.start(*cmd_a), sb.start(*cmd_b)
        ra, rb = sb.finish(a), sb.finish(b)
        loser, winner = (ra, rb) if ra.code != 0 else (rb, ra)
        res = dataclasses.replace(loser, hang=ra.hang or rb.hang)     # the refused one's Result
        res.codes, res.other = sorted((ra.code, rb.code)), winner
        return res

    def check(sb, res):
        assert res.codes == [0, 2], res.codes
        assert "Traceback" not in res.other.stderr
        is_complete(sb, name, ref)
    return action, check


# --- MPI ----------------------------------------------------------------------------------------
def mpi(*args, inject=(0, 0, "none"), n=2):
    return lambda sb: sb.mpirun(n, *args, inject=inject)


def all_ranks(code):
    def check(sb, res):
        assert res.rank_codes == {r: code for r in range(2)}, res.rank_codes
    return check


def mpi_sigint(name, step=30):
    """mpirun -n 2 of a band run, both ranks paused at accepted step `step`; then SIGINT to
    mpirun (which sends SIGTERM to the ranks, and SIGKILL a second later)."""
    def action(sb):
        gate = sb.tmp / "gate"

        def interrupt(proc):
            for r in (0, 1):
                wait_for(Path(f"{gate}.paused{r}"), proc, timeout=MPI_TIMEOUT)
            proc.send_signal(signal.SIGINT)
        return sb.mpirun(2, "run", *BAND, "--out", name, inject=(-1, step, f"pause:{gate}"),
                         during=interrupt)
    return action


# --- the table ----------------------------------------------------------------------------------
@dataclasses.dataclass
class Case:
    id: str
    args: tuple = ()               # fem-gouge arguments (unless action)
    code: int | tuple = 2          # the exit code (or the codes allowed)
    out: str | None = "out"        # the run's directory, relative to cwd
    setup: object = None           # setup(sb) before the snapshot
    check: object = None           # check(sb, result) after
    action: object = None          # action(sb) -> Result, instead of running args
    inject: tuple | None = None    # fault_injection RANK STEP KIND
    own: tuple | None = None       # the run's own paths (default: out); excluded unless code 2
    says: str | None = None        # stderr contains this
    traceback_ok: bool = False     # the planted bug: its report is a traceback
    timeout: float = 120.0
    mpi: bool = False
    strict: bool | None = None     # nothing at all may change (default: when code is 2)


A_NAME = "x" * 246          # .NAME.partial is 255 characters: the longest that works
LONG_NAME = "y" * 300

CASES = [
    # ---- output paths --------------------------------------------------------------------------
    Case("out-dot", ("run", *FAST, "--out", "."), out=None, says="working directory"),
    Case("out-dotdot", ("run", *FAST, "--out", ".."), out=None),
    Case("out-dotdot-dotdot", ("run", *FAST, "--out", "../.."), out=None),
    Case("out-slash", ("run", *FAST, "--out", "/"), out=None),
    Case("out-slash-force", ("run", *FAST, "--out", "/", "--force"), out=None),
    Case("out-empty", ("run", *FAST, "--out", ""), out=None),
    Case("out-abs-cwd", ("run", *FAST, "--out", "{cwd}", "--force"), out=None),
    Case("out-abs-parent", ("run", *FAST, "--out", "{outer}", "--force"), out=None),
    Case("out-cwd-via-subdir", ("run", *FAST, "--out", "mine/..", "--force"), out=None),
    Case("out-cwd-via-parent", ("run", *FAST, "--out", "../work", "--force"), out=None),
    Case("out-foreign-dir", ("run", *FAST, "--out", "mine"), out=None, says="--force"),
    Case("out-foreign-dir-force", ("run", *FAST, "--out", "mine", "--force"), out=None,
         says="not created by fem_gouge"),
    Case("out-foreign-empty-dir-force", ("run", *FAST, "--out", "empty_dir", "--force"), out=None),
    Case("out-foreign-with-marker-file-not-dir", ("run", *FAST, "--out", "fake", "--force"),
         setup=chain(mkdir("fake"), write("fake/.fem_gouge-run/inner", "x")), out=None),
    Case("out-existing-file", ("run", *FAST, "--out", "paper.tex"), out=None),
    Case("out-existing-file-force", ("run", *FAST, "--out", "paper.tex", "--force"), out=None),
    Case("out-symlink-to-ours", ("run", *FAST, "--out", "res_link", "--force"), out=None,
         setup=chain(earlier("res"), symlink("res_link", "res")), says="symbolic link"),
    Case("out-symlink-to-foreign", ("run", *FAST, "--out", "link_to_mine", "--force"), out=None),
    Case("out-symlink-dangling", ("run", *FAST, "--out", "dangling", "--force"), out=None),
    Case("out-parent-is-file", ("run", *FAST, "--out", "paper.tex/out"), out=None),
    Case("out-300-char-name", ("run", *FAST, "--out", LONG_NAME), out=None, says="too long"),
    Case("out-246-char-name", ("run", *FAST, "--out", A_NAME), code=0, out=A_NAME,
         check=lambda sb, r: is_complete(sb, A_NAME, "fast")),
    Case("out-trailing-slash", ("run", *FAST, "--out", "out/"), code=0,
         check=lambda sb, r: is_complete(sb, "out", "fast")),
    Case("out-unicode-name", ("run", *FAST, "--out", "r\u00e9sultats et espaces"), code=0,
         out="r\u00e9sultats et espaces",
         check=lambda sb, r: is_complete(sb, "r\u00e9sultats et espaces", "fast")),
    Case("out-inside-foreign-dir", ("run", *FAST, "--out", "mine/run"), code=0, out="mine/run",
         check=lambda sb, r: is_complete(sb, "mine/run", "fast")),
    Case("out-proc", ("run", *FAST, "--out", "/proc/x"), out=None),
    Case("out-sys", ("run", *FAST, "--out", "/sys/x"), out=None),
    Case("out-deep-new-parent", ("run", *FAST, "--out", "new/a/b/c/run"), code=0,
         out="new/a/b/c/run", own=("new",), check=lambda sb, r: is_complete(sb, "new/a/b/c/run",
                                                                            "fast")),
    Case("out-deep-new-parent-solver-fails",
         ("run", *FAST, "--out", "new/a/b/run", "--set", "end_strain=0.3", "--set", "fixed_dt=true",
          "--set", "dt_initial_strain=1e-2", "--set", "newton_max_it=1"), code=3,
         out="new/a/b/run", says="time integration failed"),
    Case("out-own-results", ("run", *FAST, "--out", "out"), setup=earlier("out"), says="--force"),
    Case("out-own-results-force", ("run", *FAST, "--set", "end_strain=0.05", "--out", "out",
                                   "--force"), code=0, setup=earlier("out"),
         check=lambda sb, r: replaced(sb, "out", 0.05)),
    Case("out-lock-file-is-symlink", ("run", *FAST, "--out", "out"),
         setup=symlink(".out.lock", "paper.tex")),
    Case("stage-checkpoint-of-killed-run", ("run", *BAND, "--out", "out"),
         setup=killed("out", every=20), says="fem-gouge resume out"),
    Case("stage-checkpoint-of-killed-run-force", ("run", *BAND, "--out", "out", "--force"),
         code=0, setup=killed("out", every=20), check=lambda sb, r: is_complete(sb, "out", "band")),
    Case("stage-of-killed-run-without-checkpoint", ("run", *BAND, "--out", "out"), code=0,
         setup=killed("out"), check=lambda sb, r: is_complete(sb, "out", "band")),
    Case("stage-foreign", ("run", *FAST, "--out", "out"), setup=mkdir(".out.partial"),
         says="not created by fem_gouge"),
    Case("stage-foreign-force", ("run", *FAST, "--out", "out", "--force"),
         setup=mkdir(".out.partial")),
    Case("stage-symlink", ("run", *FAST, "--out", "out"), setup=symlink(".out.partial", "mine")),
    Case("stage-symlink-to-ours-force", ("run", *FAST, "--out", "out", "--force"),
         setup=chain(killed("other", every=20), symlink(".out.partial", ".other.partial"))),

    # ---- scenario and option inputs -------------------------------------------------------------
    Case("scenario-unknown", ("run", "no-such-scenario", "--out", "out"), says="unknown scenario"),
    Case("scenario-missing-toml", ("run", "nope.toml", "--out", "out"), says="does not exist"),
    Case("scenario-is-directory", ("run", "mine", "--out", "out")),
    Case("scenario-is-directory-toml", ("run", "d.toml", "--out", "out"), setup=mkdir("d.toml")),
    Case("scenario-binary", ("run", "bin.toml", "--out", "out"),
         setup=write("bin.toml", bytes(range(256)) * 4)),
    Case("scenario-empty", ("run", "empty.toml", "--out", "out"), setup=write("empty.toml", b"")),
    Case("scenario-not-utf8", ("run", "latin1.toml", "--out", "out"),
         setup=write("latin1.toml", scenario_text().replace("Homogeneous", "Homog\u00e9neous")
                     .encode("latin-1"))),
    Case("scenario-invalid-toml", ("run", "bad.toml", "--out", "out"),
         setup=write("bad.toml", "name = \"x\"\nkind = [\n"), says="not valid TOML"),
    Case("scenario-name-is-a-path", ("run", "evil.toml", "--quiet"), out=None,
         setup=write("evil.toml", scenario_text(name="../../evil"))),
    Case("scenario-name-is-absolute", ("run", "evil.toml", "--quiet"), out=None,
         setup=write("evil.toml", lambda sb: scenario_text(name=str(sb.root / "evil")))),
    Case("set-rtol-100", ("run", *FAST, "--set", "rtol=100", "--out", "out")),
    Case("set-rtol-0", ("run", *FAST, "--set", "rtol=0", "--out", "out")),
    Case("set-rtol-nan", ("run", *FAST, "--set", "rtol=nan", "--out", "out")),
    Case("set-end-strain-inf", ("run", *FAST, "--set", "end_strain=inf", "--out", "out")),
    Case("set-end-strain-0", ("run", *FAST, "--set", "end_strain=0", "--out", "out")),
    Case("set-p-1e400", ("run", *FAST, "--set", "p=1e400", "--out", "out")),
    Case("set-h-min-above-h-max", ("run", *BAND, "--set", "h_min=0.1", "--set", "h_max=0.01",
                                   "--out", "out")),
    Case("profiles-not-numbers", ("run", *FAST, "--profiles", "abc", "--out", "out")),
    Case("profiles-negative", ("run", *FAST, "--profiles=-0.1,0.2", "--out", "out")),
    Case("profiles-dash-value", ("run", *FAST, "--profiles", "-0.1", "--out", "out")),
    Case("profiles-nan", ("run", *FAST, "--profiles", "nan", "--out", "out")),
    Case("set-bad-choice", ("run", *FAST, "--set", "integrator=rk4", "--out", "out"),
         says="expected one of"),
    Case("set-no-equals", ("run", *FAST, "--set", "kappa0", "--out", "out"),
         says="expected name=value"),
    Case("set-no-name", ("run", *FAST, "--set", "=5", "--out", "out"), says="expected name=value"),
    Case("set-unknown", ("run", *FAST, "--set", "no_such=1", "--out", "out"),
         says="unknown option"),
    Case("set-not-a-number", ("run", *FAST, "--set", "chibar=abc", "--out", "out")),
    Case("msh-file-missing", ("run", *BAND, "--set", "msh_file=nope.msh", "--out", "out"),
         says="nope.msh"),
    Case("msh-file-2d-for-band", ("run", *BAND, "--set", "msh_file=square.msh", "--out", "out"),
         setup=write("square.msh", MESH_2D)),
    Case("chibar-above-chi-hat0", ("run", *FAST, "--set", "chibar=0.2", "--out", "out")),
    Case("checkpoint-every-negative", ("run", *FAST, "--checkpoint-every", "-1", "--out", "out")),
    Case("checkpoint-every-not-int", ("run", *FAST, "--checkpoint-every", "x", "--out", "out")),
    Case("newton-max-it-0", ("run", *FAST, "--set", "newton_max_it=0", "--out", "out")),
    Case("dt-min-negative", ("run", *FAST, "--set", "dt_min=-1", "--out", "out")),
    Case("sweep-jobs-0", ("sweep", "--jobs", "0", "--chibar", "0.05", "--gdot", "1",
                          "--breakage", "without", "--set", "end_strain=0.05", "--out", "out")),
    Case("sweep-bad-numbers", ("sweep", "--chibar", "0.05,abc", "--out", "out")),
    Case("unknown-subcommand", ("frobnicate", "--out", "out")),
    Case("run-without-scenario", ("run",)),
    Case("show-unknown-scenario", ("show", "no-such-scenario")),
    Case("show-bad-set", ("show", "homogeneous-fast", "--set", "rtol=-1")),
    Case("list-extra-argument", ("list", "extra")),

    # ---- checkpoints and resume ---------------------------------------------------------------
    Case("resume-missing-dir", ("resume", "out")),
    Case("resume-foreign-dir", ("resume", "mine"), out=None, says="not written by fem_gouge"),
    Case("resume-foreign-dir-with-checkpoint", ("resume", "fake"), out=None,
         setup=chain(mkdir("fake"), write("fake/checkpoint/meta.json", '{"format": 2}'))),
    Case("resume-complete-run", ("resume", "out"), setup=earlier("out"), says="no checkpoint"),
    Case("resume-symlink", ("resume", "link"), setup=chain(stopped("out"), symlink("link", "out")),
         out=None),
    Case("resume-cwd", ("resume", "."), out=None),
    Case("resume-empty", ("resume", ""), out=None),
    Case("resume-series-shortened", ("resume", "out"),
         setup=chain(stopped("out"), damage_checkpoint("out", "series-short")),
         says="fewer than"),
    Case("resume-with-stage-beside", ("resume", "out"),
         setup=chain(stopped("out"), killed("other", every=20),
                     lambda sb: os.rename(sb.path(".other.partial"), sb.path(".out.partial")))),
    Case("resume-meta-garbage", ("resume", "out"),
         setup=chain(stopped("out"), damage_checkpoint("out", "meta-garbage"))),
    Case("resume-meta-missing-keys", ("resume", "out"),
         setup=chain(stopped("out"), damage_checkpoint("out", "meta-keys"))),
    Case("resume-meta-missing", ("resume", "out"),
         setup=chain(stopped("out"), damage_checkpoint("out", "meta-missing"))),
    Case("resume-npz-truncated", ("resume", "out"),
         setup=chain(stopped("out"), damage_checkpoint("out", "npz-truncated"))),
    Case("resume-npz-missing", ("resume", "out"),
         setup=chain(stopped("out"), damage_checkpoint("out", "npz-missing"))),
    Case("resume-npz-bitflip", ("resume", "out"),
         setup=chain(stopped("out"), damage_checkpoint("out", "npz-bitflip"))),
    Case("resume-meta-edited", ("resume", "out"),
         setup=chain(stopped("out"), damage_checkpoint("out", "meta-edited"))),
    Case("resume-npz-of-another-run", ("resume", "out"),
         setup=chain(stopped("out"), stopped("other", step=40),
                     damage_checkpoint("out", "npz-of:other"))),
    Case("resume-killed-stage-series-shortened", ("resume", ".out.partial"),
         setup=chain(killed("out", every=20), lambda sb: damage_checkpoint(
             ".out.partial", "series-short")(sb)), says="fewer than"),
    Case("resume-a-file", ("resume", "paper.tex"), out=None),
    Case("resume-swapped-checkpoint", ("resume", "out"),
         setup=chain(stopped("out"), stopped("other", args=(*BAND, "--set", "h_min=0.01")),
                     damage_checkpoint("out", "swap:other"))),
    Case("resume-swapped-kind", ("resume", "out"),
         setup=chain(stopped("out"), stopped("other", args=FAST, step=5),
                     damage_checkpoint("out", "swap:other"))),
    Case("resume-killed-stage", ("resume", ".out.partial", "--quiet"), code=0,
         setup=killed("out", every=20), check=lambda sb, r: is_complete(sb, "out", "band")),
    Case("resume-killed-by-dir-name", ("resume", "out", "--quiet"), code=0,
         setup=killed("out", every=20), check=lambda sb, r: is_complete(sb, "out", "band")),
    Case("resume-interrupted-again", ("resume", "out", "--quiet"), code=130,
         setup=stopped("out", step=30), inject=(0, 40, "SIGINT@steps"),
         says="resume with: fem-gouge resume out",
         check=lambda sb, r: (interrupted(sb, "out"), resumes(sb, "out", "band"))),
]

# ---- signals: each phase, SIGINT on the band, SIGTERM on the homogeneous run --------------------
def _then_resumes(ref):
    return lambda sb, r: (interrupted(sb, "out"), resumes(sb, "out", ref))


def _complete(ref):
    return lambda sb, r: is_complete(sb, "out", ref)


for _sig, _ref, _code, _step in (("SIGINT", "band", 130, 50), ("SIGTERM", "fast", 143, 5)):
    for _phase in ("startup", "steps", "summary", "plots", "publish"):
        _args = {"band": BAND, "fast": FAST}[_ref]
        if _phase == "plots":
            _args = {"band": (*BAND, "--plots"), "fast": FAST_PLOTS}[_ref]
        early = _phase in ("startup", "steps")
        CASES.append(Case(f"{_sig}-{_phase}", ("run", *_args, "--out", "out"), code=_code,
                          inject=(0, _step, f"{_sig}@{_phase}"),
                          says="resume with: fem-gouge resume out" if early
                          else "the run is complete in out",
                          check=_then_resumes(_ref) if early else _complete(_ref)))

CASES += [
    Case("SIGINTx2-steps", ("run", *BAND, "--out", "out"), code=130,
         inject=(0, 50, "SIGINT*2@steps"), says="no output was kept",
         check=lambda sb, r: nothing_of(sb, "out")),
    Case("SIGINTx2-steps-checkpoint-every",
         ("run", *BAND, "--out", "out", "--checkpoint-every", "20"), code=130,
         inject=(0, 50, "SIGINT*2@steps"), says="fem-gouge resume out",
         check=lambda sb, r: (staged_checkpoint(sb, "out"), resumes(sb, "out", "band"))),
    Case("SIGINTx2-startup", ("run", *BAND, "--out", "out"), code=130,
         inject=(0, 0, "SIGINT*2@startup"), says="no output was kept",
         check=lambda sb, r: nothing_of(sb, "out")),
    Case("SIGTERMx2-summary", ("run", *FAST, "--out", "out"), code=143,
         inject=(0, 0, "SIGTERM*2@summary"), says="the run is complete in out",
         check=_complete("fast")),
    Case("SIGTERM-steps-band-resumed-on-2-ranks", ("run", *BAND, "--out", "out"),
         code=143, inject=(0, 70, "SIGTERM@steps"), says="resume with: fem-gouge resume out",
         check=lambda sb, r: (interrupted(sb, "out"), resumes(sb, "out", None, ranks=2))),
    Case("SIGKILL-steps-then-resume", ("resume", "out", "--quiet"), code=0,
         setup=killed("out", every=25, step=90), check=_complete("band")),
]

# ---- concurrency -----------------------------------------------------------------------------
for _id, _first, _second, _setup in (
        ("two-runs-same-out", ("run", *BAND, "--out", "out"), ("run", *BAND, "--out", "out"),
         None),
        ("two-runs-same-out-force", ("run", *BAND, "--out", "out"),
         ("run", *BAND, "--out", "out", "--force"), None),
        ("run-then-resume", ("run", *BAND, "--out", "out", "--force"), ("resume", "out"),
         stopped("out")),
        ("resume-then-run", ("resume", "out", "--quiet"),
         ("run", *BAND, "--out", "out", "--force"), stopped("out")),
        ("two-resumes", ("resume", "out", "--quiet"), ("resume", "out"), stopped("out"))):
    _a, _c = while_held(_first, _second, "out", "band")
    CASES.append(Case(_id, action=_a, check=_c, setup=_setup, strict=False,
                      says="being written by another fem-gouge run (pid"))
_a, _c = racing(("run", *BAND, "--out", "out"), ("run", *BAND, "--out", "out"), "out", "band")
CASES.append(Case("two-runs-racing", action=_a, check=_c, strict=False))
_a, _c = racing(("resume", "out", "--quiet"), ("resume", "out", "--quiet"), "out", "band")
CASES.append(Case("two-resumes-racing", action=_a, check=_c, setup=stopped("out"), strict=False))


# ---- `fem-gouge plot DIR`: the figures of a finished run, added to its directory ---------------
def has_figures(name, ref=None):
    def check(sb, r):
        is_complete(sb, name, ref)
        for png in FIGURES:
            assert (sb.path(name) / png).stat().st_size > 10_000, png
        assert not list(sb.path(name).glob(".*.tmp")), "temporary figure files left"
    return check


_a, _c = while_held(("run", *BAND, "--out", "out", "--force"), ("plot", "out"), "out", "band")
CASES += [
    Case("plot-complete", ("plot", "out"), code=0, setup=earlier("out"),
         check=has_figures("out", "fast")),
    Case("plot-via-symlink", ("plot", "res_link"), code=0, out="res",
         setup=chain(earlier("res"), symlink("res_link", "res")), check=has_figures("res")),
    Case("plot-foreign-dir", ("plot", "mine"), out=None, says="not a run directory"),
    Case("plot-cwd", ("plot", "."), out=None, says="not a run directory"),
    Case("plot-file", ("plot", "paper.tex"), out=None),
    Case("plot-missing", ("plot", "nowhere"), out=None),
    Case("plot-staging-dir", ("plot", ".out.partial"), setup=killed("out"),
         says="staging directory"),
    Case("plot-interrupted", ("plot", "out"), setup=stopped("out"), says="not complete",
         check=lambda sb, r: resumes(sb, "out", "band")),
    Case("plot-summary-garbage", ("plot", "out"),
         setup=chain(earlier("out"), write("out/summary.json", "{not json")),
         says="cannot be read"),
    Case("plot-while-run-holds-lock", action=_a, setup=earlier("out", BAND), strict=False,
         check=_c, says="being written by another fem-gouge run (pid"),
    Case("plot-SIGINT", ("plot", "out"), code=130, setup=earlier("out"),
         inject=(0, 0, "SIGINT@plots"), check=has_figures("out", "fast")),
]

# ---- MPI, 2 ranks ----------------------------------------------------------------------------
def _mpi_complete(ref):
    def check(sb, r):
        all_ranks(0)(sb, r)
        is_complete(sb, "out", ref)
    return check


def _mpi_interrupted(sb, r):
    assert r.rank_codes == {0: 143, 1: 143}, r.rank_codes
    interrupted(sb, "out")
    resumes(sb, "out", None, ranks=2)


CASES += [
    Case("mpi-bad-option", action=mpi("run", *BAND, "--set", "no_such=1", "--out", "out"),
         mpi=True, check=all_ranks(2), says="unknown option"),
    Case("mpi-existing-out", action=mpi("run", *BAND, "--out", "out"), setup=earlier("out"),
         mpi=True, check=all_ranks(2), says="--force"),
    Case("mpi-unreadable-scenario", action=mpi("run", "bin.toml", "--out", "out"), mpi=True,
         setup=write("bin.toml", bytes(range(256)) * 4), check=all_ranks(2)),
    Case("mpi-invalid-toml", action=mpi("run", "bad.toml", "--out", "out"), mpi=True,
         setup=write("bad.toml", "name = \"x\"\nkind = [\n"), check=all_ranks(2)),
    Case("mpi-staged-checkpoint", action=mpi("run", *BAND, "--out", "out"), mpi=True,
         setup=killed("out", every=20), check=all_ranks(2), says="fem-gouge resume out"),
    Case("mpi-homogeneous-slow", action=mpi("run", *SLOW, "--out", "out"), code=0, mpi=True,
         check=_mpi_complete("slow")),
    Case("mpi-band", action=mpi("run", *BAND, "--out", "out"), code=0, mpi=True,
         check=_mpi_complete(None)),
    Case("mpi-plot", action=mpi("plot", "out"), code=0, mpi=True, setup=earlier("out", BAND),
         check=lambda sb, r: (all_ranks(0)(sb, r), has_figures("out", "band")(sb, r))),
    Case("mpi-plot-foreign-dir", action=mpi("plot", "mine"), out=None, mpi=True,
         check=all_ranks(2), says="not a run directory"),
    Case("mpi-raise-on-rank1", action=mpi("run", *BAND, "--out", "out", inject=(1, 30, "raise")),
         code=1, mpi=True, traceback_ok=True, says="planted fault on rank 1"),
    Case("mpi-raise-on-rank0", action=mpi("run", *BAND, "--out", "out", inject=(0, 30, "raise")),
         code=1, mpi=True, traceback_ok=True, says="planted fault on rank 0"),
    Case("mpi-rank1-dies", action=mpi("run", *BAND, "--out", "out", inject=(1, 30, "exit")),
         code=(1, 7, 137, 143), mpi=True),
    Case("mpi-sigint-to-mpirun", action=mpi_sigint("out"), code=(1, 130, 143), mpi=True,
         check=_mpi_interrupted),
]
for _c in CASES:
    if _c.mpi:
        _c.timeout = MPI_TIMEOUT


# --- the test -----------------------------------------------------------------------------------
TALLY: list[dict] = []


class _Report:
    def pytest_terminal_summary(self, terminalreporter):
        if not TALLY:
            return
        kinds = ("clean", "traceback", "hang", "lost data", "other")
        counts = {k: sum(1 for t in TALLY if t["kind"] == k) for k in kinds}
        xf = [t for t in TALLY if t["xfail"]]
        tw = terminalreporter
        tw.section("hostile inputs and faults")
        tw.line(f"tried {len(TALLY)}: " + ", ".join(f"{k} {counts[k]}" for k in kinds)
                + f"  (of them marked xfail: {len(xf)}, clean {sum(t['kind'] == 'clean' for t in xf)})")
        tw.line(f"time: {sum(t['elapsed'] for t in TALLY):.1f} s in the cases (set-ups and checks "
                "included); slowest: " + ", ".join(
                    f"{t['id']} {t['elapsed']:.1f} s"
                    for t in sorted(TALLY, key=lambda t: -t["elapsed"])[:5]))
        for t in TALLY:
            if t["kind"] != "clean":
                tw.line(f"  {t['kind']:10s} {t['id']}{' (xfail)' if t['xfail'] else ''}: "
                        f"{t['detail'][:300]}")


@pytest.fixture(scope="module", autouse=True)
def _report(request):
    plugin = _Report()
    request.config.pluginmanager.register(plugin, "test_hostile_report")
    yield


def _params():
    for case in CASES:
        marks = []
        if case.id in NEEDS_INPUT_HYGIENE:
            marks.append(pytest.mark.xfail(reason="needs the input-hygiene change", strict=False))
        if case.id in NEEDS_CHECKPOINT_FORMAT:
            marks.append(pytest.mark.xfail(reason="needs the checkpoint-format change",
                                           strict=False))
        yield pytest.param(case, id=case.id, marks=marks)


def _last_error_line(stderr: str) -> str:
    lines = [l for l in stderr.strip().splitlines() if l.strip() and not l.startswith("-")
             and not l.startswith(" ")]
    return lines[-1] if lines else stderr.strip()[-200:]


def _diff(before: dict, after: dict) -> tuple[list, list]:
    """(entries changed or removed, entries added)."""
    changed = [k for k in before if after.get(k) != before[k]]
    added = [k for k in after if k not in before]
    return changed, added


@pytest.mark.parametrize("case", list(_params()))
def test_hostile(case, tmp_path, references):
    t0 = time.monotonic()
    sb = Sandbox(tmp_path)
    kind, detail = "clean", ""
    try:
        if case.setup is not None:
            case.setup(sb)
        strict = case.code == 2 if case.strict is None else case.strict
        own = case.own if case.own is not None else ((case.out,) if case.out else ())
        exclude = sb.own(own)
        if strict:     # nothing may change but a stale lock file of out, which may go
            exclude = [p for p in exclude if p.name.endswith(".lock")]
        locks_before = {p for p in exclude if os.path.lexists(p)}
        before = sb.snapshot(exclude)
        if case.action is not None:
            res = case.action(sb)
        else:
            args = [str(a).format(cwd=sb.cwd, outer=sb.outer) for a in case.args]
            res = sb.run(*args, inject=case.inject, timeout=case.timeout)
        after = sb.snapshot(exclude)
        changed, added = _diff(before, after)
        if strict:
            added += [str(p) for p in exclude if os.path.lexists(p) and p not in locks_before]
        codes = case.code if isinstance(case.code, tuple) else (case.code,)
        lines = [l for l in res.stderr.strip().splitlines() if l.startswith("fem-gouge")] \
            if case.mpi else res.stderr.strip().splitlines()
        problems = []
        if res.hang:
            kind, detail = "hang", f"no exit within {case.timeout:.0f} s"
        elif changed:
            kind, detail = "lost data", f"changed or removed outside the run: {changed[:5]}"
        elif "Traceback" in res.stderr and not case.traceback_ok:
            kind, detail = "traceback", _last_error_line(res.stderr)
        else:
            if res.code not in codes:
                problems.append(f"exit {res.code}, expected {case.code}: {res.stderr.strip()[-400:]}")
            if added:
                problems.append(f"written outside the run: {added[:5]}")
            if 2 in codes and res.code == 2 and not (
                    len(lines) == 1 and lines[0].startswith("fem-gouge: error: ")):
                problems.append(f"not one line `fem-gouge: error: ...`: {res.stderr!r:.400}")
            if case.says and case.says not in res.stderr:
                problems.append(f"stderr does not say {case.says!r}: {res.stderr.strip()[-300:]}")
            if not problems and case.check is not None:
                try:
                    case.check(sb, res)
                except LostData as exc:
                    kind, detail = "lost data", str(exc)
                except AssertionError as exc:
                    problems.append(f"check: {exc}")
                except Exception as exc:
                    problems.append(f"check: {type(exc).__name__}: {exc}")
            if problems and kind == "clean":
                kind, detail = "other", "; ".join(problems)
    except Exception as exc:
        kind, detail = "other", f"set-up or run failed: {type(exc).__name__}: {exc}"
    finally:
        sb.close()
        xfail = case.id in NEEDS_INPUT_HYGIENE or case.id in NEEDS_CHECKPOINT_FORMAT
        TALLY.append({"id": case.id, "kind": kind, "detail": detail, "xfail": xfail,
                      "elapsed": time.monotonic() - t0})
    assert kind == "clean", f"{kind}: {detail}"


def test_the_table_is_large_enough():
    assert len(CASES) >= 60
    assert len({c.id for c in CASES}) == len(CASES), "case ids must be unique"
