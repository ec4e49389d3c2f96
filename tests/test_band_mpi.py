"""mpirun -n 2 agrees with a serial run (stress history, series and profiles) to 1e-8, and the
mesh, point values and XDMF output work in parallel; with either STZ closure."""
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

SCRIPT = textwrap.dedent('''
    import json, sys
    import numpy as np
    from mpi4py import MPI
    from fem_gouge import scenario
    from fem_gouge.band import BandProblem
    from fem_gouge.stepping import AdaptiveStepper

    out = sys.argv[1]
    scn = scenario.load("disorder-limited").with_options(
        **dict(dict(h_min=1e-2, h_max=5e-2, rtol=1e-4), **json.loads(sys.argv[2])))
    prob = BandProblem(scn, comm=MPI.COMM_WORLD)
    stepper = AdaptiveStepper(prob, scn.stepper_options())
    rows = [prob.series_row()]
    times = [0.0]
    def on_step(info):
        rows.append(prob.series_row())
        times.append(stepper.state.t)
    w = prob.field_writer(out + ".xdmf")
    w.write(0.0)
    stepper.run(scn.loading.end_strain / scn.loading.gdot, on_step=on_step)
    w.write(stepper.state.t)
    w.close()
    prof = prob.profile()
    if MPI.COMM_WORLD.rank == 0:
        np.savez(out, t=np.array(times), **{k: np.array([r[k] for r in rows]) for k in rows[0]},
                 **{"profile_" + k: v for k, v in prof.items()})
    # every rank holds the same series values
    vals = np.array([list(r.values()) for r in rows])
    allv = MPI.COMM_WORLD.allgather(vals)
    assert all(np.array_equal(allv[0], v) for v in allv)
    json.dump(prob.stats(), open(out + f".stats{MPI.COMM_WORLD.rank}.json", "w"))
''')


# the transient closure with a smooth yield (tanh T, thermal noise; with T = 1 and rho = 0 it
# yields near 2 s0 only, docs/model.md), through the same peak
CASES = {"quasi-stationary": dict(end_strain=0.17),
         "transient": dict(end_strain=0.17, closure="transient", T_law="tanh", rho=1e-4,
                           h_min=2e-2, h_max=1e-1)}
# the step times: mu's error, measured absolutely, is round-off sensitive where mu is large
# (below yield); measured 7e-10 relative
TIME_RTOL = {"quasi-stationary": 1e-10, "transient": 1e-8}


def run(n, tmp_path, options):
    script = tmp_path / "band_run.py"
    script.write_text(SCRIPT)
    out = tmp_path / f"np{n}"
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1")
    proc = subprocess.run(["mpirun", "--allow-run-as-root", "-n", str(n), sys.executable,
                           str(script), str(out), json.dumps(options)], env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return np.load(str(out) + ".npz"), out


@pytest.mark.mpi
@pytest.mark.parametrize("closure", list(CASES))
def test_two_ranks_agree_with_serial(tmp_path, closure):
    serial, _ = run(1, tmp_path, CASES[closure])
    par, out2 = run(2, tmp_path, CASES[closure])
    assert len(serial["t"]) == len(par["t"])
    np.testing.assert_allclose(par["t"], serial["t"], rtol=TIME_RTOL[closure])
    peak = serial["stress"].max()
    assert peak > 15e6 or serial["stress"][-1] < 0.9 * peak     # the run reaches plastic flow
    for key in ("stress", "chi_center", "a_center", "gdot_pl_center", "mean_gdot_pl",
                "band_width", "plastic_work", "fracture_energy"):
        ref = np.abs(serial[key]).max()
        assert np.abs(par[key] - serial[key]).max() <= 1e-8 * ref, key
    for key in ("y", "chi", "a", "gdot_pl", "plastic_strain") \
            + (("Lambda", "m") if closure == "transient" else ()):
        s, p = serial["profile_" + key], par["profile_" + key]
        assert np.abs(p - s).max() <= 1e-8 * np.abs(s).max(), key
    stats = [json.load(open(str(out2) + f".stats{r}.json")) for r in range(2)]
    assert stats[0]["cells"] == stats[1]["cells"] and stats[0]["dofs"] == stats[1]["dofs"]

    import meshio
    with meshio.xdmf.TimeSeriesReader(str(out2) + ".xdmf") as r:
        points, _ = r.read_points_cells()
        _, data, _ = r.read_data(1)
    order = np.argsort(points[:, 0], kind="stable")
    np.testing.assert_allclose(data["a"][order, 0], par["profile_a"], rtol=1e-14)
