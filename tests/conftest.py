import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FEM_GOUGE = Path(sys.executable).with_name("fem-gouge")


@pytest.fixture
def cli(tmp_path):
    """Run the fem-gouge console script in tmp_path; returns the CompletedProcess."""
    def call(*args, timeout=600):
        return subprocess.run([str(FEM_GOUGE), *map(str, args)], cwd=tmp_path, capture_output=True,
                              text=True, timeout=timeout)
    return call


def integral(mesh, expr, degree: int) -> float:
    """int expr dx over the whole mesh, a fixed Gauss rule of this degree (summed over ranks)."""
    from mpi4py import MPI
    from fem_gouge import compat
    form = compat.form(expr * compat.gauss_measure(mesh, degree))
    return mesh.comm.allreduce(compat.assemble_scalar_local(form), op=MPI.SUM)


def mpirun(n, *args, timeout=900):
    """Run `python args...` under mpirun with n ranks (root allowed)."""
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1")
    return subprocess.run(["mpirun", "-n", str(n), sys.executable, *map(str, args)], env=env,
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def mpirun_npz(n, tmp_path, script_text: str, name: str, *args):
    """Write script_text to tmp_path/<name>.py, run it under mpirun with n ranks as
    `script OUT.npz ARGS...` and return the .npz it wrote (numpy.load)."""
    import numpy as np
    script = tmp_path / f"{name}.py"
    script.write_text(script_text)
    out = tmp_path / f"{name}_np{n}_{'_'.join(map(str, args))}.npz"
    proc = mpirun(n, script, out, *args, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return np.load(out)


def assert_same_run(a, b, rtol=1e-12):
    """Run directories a and b hold the same run: series.csv (every column and row) and the
    last step of fields.xdmf agree to rtol (tests/test_restart.py, test_elastic_restart.py)."""
    import meshio
    import numpy as np
    from fem_gouge.output import read_series
    sa, sb = read_series(a / "series.csv"), read_series(b / "series.csv")
    assert list(sa) == list(sb) and len(sa["time"]) == len(sb["time"])
    for c in sa:
        np.testing.assert_allclose(sb[c], sa[c], rtol=rtol, atol=1e-300, err_msg=c)
    ra, rb = (meshio.xdmf.TimeSeriesReader(str(d / "fields.xdmf")) for d in (a, b))
    ra.read_points_cells(), rb.read_points_cells()
    assert ra.num_steps == rb.num_steps
    ta, da, _ = ra.read_data(ra.num_steps - 1)
    tb, db, _ = rb.read_data(rb.num_steps - 1)
    assert ta == pytest.approx(tb, rel=rtol)
    for name in da:
        np.testing.assert_allclose(db[name], da[name], rtol=rtol, atol=1e-300, err_msg=name)
