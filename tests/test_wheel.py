"""fem_gouge installs as a wheel and runs from anywhere, as a user would do it: `pip wheel` of the
checkout, a fresh venv over Debian's FEniCSx (--system-site-packages), `pip install` of the
wheel, then the installed `fem-gouge list` and a short `fem-gouge run` of every built-in
scenario from a directory outside the repository, with PYTHONPATH removed so nothing can be
imported from the source tree.  (The mesh sources and scenarios must be package data for that.)

The wheel is built from a copy of the checkout: setuptools writes build/ and fem_gouge.egg-info
into the source directory, and a stale build/lib there would end up in the wheel.  About 15 s.
"""
import os
import shutil
import subprocess

from conftest import ROOT

SYSTEM_PYTHON = "/usr/bin/python3"
END_STRAIN = "0.02"
# 4 columns of cells along x for every layer scenario (columns = false: nx is given here)
LAYER_COARSE = ["--set", "nx=4", "--set", "columns=false", "--set", "h_min=0.05", "--set",
                "h_max=0.1"]
NOT_SOURCES = shutil.ignore_patterns(".git", ".venv", "results", "build", "*.egg-info",
                                     "__pycache__", ".pytest_cache")


def _env():
    """This environment without PYTHONPATH (which points the test run at the source tree)."""
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}


def _run(args, cwd, timeout=300):
    r = subprocess.run([str(a) for a in args], cwd=cwd, env=_env(), capture_output=True,
                       text=True, timeout=timeout)
    assert r.returncode == 0, (f"`{' '.join(map(str, args))}` in {cwd} exited {r.returncode}:\n"
                               f"{r.stdout[-3000:]}\n{r.stderr[-3000:]}")
    return r.stdout


def _outside(path, root) -> bool:
    return not os.path.realpath(path).startswith(os.path.realpath(root) + os.sep)


def test_wheel_installs_and_runs_every_builtin_scenario_outside_the_repo(tmp_path):
    assert "PYTHONPATH" not in _env()
    venv, dist, src, work = (tmp_path / d for d in ("venv", "dist", "src", "work"))
    _run([SYSTEM_PYTHON, "-m", "venv", "--system-site-packages", venv], cwd=tmp_path)
    python, fem_gouge = venv / "bin" / "python", venv / "bin" / "fem-gouge"

    shutil.copytree(ROOT, src, ignore=NOT_SOURCES)
    _run([python, "-m", "pip", "wheel", "--no-deps", "-w", dist, "."], cwd=src)
    wheels = list(dist.glob("fem_gouge-*.whl"))
    assert len(wheels) == 1, wheels
    _run([python, "-m", "pip", "install", "--no-deps", wheels[0]], cwd=tmp_path)

    # dolfinx & co. come from Debian; of the pip dependencies the CLI needs tqdm (progress bar on
    # a terminal); pyvista is imported only by fem_gouge.render, which no command here runs.
    work.mkdir()
    probe = [python, "-c", "import tqdm; print(tqdm.__file__)"]
    if subprocess.run(probe, cwd=work, env=_env(), capture_output=True).returncode != 0:
        numpy = _run([SYSTEM_PYTHON, "-c", "import numpy; print(numpy.__version__)"], cwd=work)
        constraints = tmp_path / "constraints.txt"
        constraints.write_text(f"numpy=={numpy.strip()}\n")
        _run([python, "-m", "pip", "install", "--no-deps", "-c", constraints, "tqdm"],
             cwd=tmp_path)
    _run(probe, cwd=work)

    # the package, its mesh sources, its scenarios and its subpackage of verification tools are
    # the installed ones, not the checkout's
    where = _run([python, "-c", "import sysconfig, fem_gouge, fem_gouge.mesh as m, "
                  "fem_gouge.scenario as s, fem_gouge.verification.reference as r; "
                  "print(fem_gouge.__file__); print(m.MESH_DIR); print(s.builtin_dir()); "
                  "print(r.__file__); print(sysconfig.get_paths()['purelib'])"],
                 cwd=work).splitlines()
    package, mesh_dir, scenario_dir, verification, site_packages = where
    for path in (package, mesh_dir, scenario_dir, verification):
        assert not _outside(path, site_packages) and _outside(path, ROOT), where

    listing = [line.split() for line in _run([fem_gouge, "list"], cwd=work).splitlines()
               if line.strip()]
    kinds = {fields[0]: fields[1] for fields in listing}
    shipped = (ROOT / "fem_gouge" / "scenarios").glob("*.toml")
    assert sorted(kinds) == sorted(p.stem for p in shipped), listing

    for name, kind in kinds.items():
        coarse = LAYER_COARSE if kind in ("layer", "elastic-layer") else []
        _run([fem_gouge, "run", name, "--set", f"end_strain={END_STRAIN}", *coarse,
              "--out", f"out/{name}", "--quiet"], cwd=work)
        series = work / "out" / name / "series.csv"
        assert series.is_file(), f"{name}: no series.csv in {series.parent}"
        assert len(series.read_text().splitlines()) > 2, f"{name}: series.csv has no steps"
