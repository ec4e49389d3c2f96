"""Short band runs: symmetry about y = 0 past the stress peak, the band and the comminuted zone
at y = 0, series/profile/stats outputs, and the XDMF field file read back with meshio."""
import math

import meshio
import numpy as np
import pytest
from mpi4py import MPI

from fem_gouge import scenario
from fem_gouge.band import BandProblem
from fem_gouge.band_outputs import SERIES_COLUMNS
from fem_gouge.widths import level_set_width
from fem_gouge.stepping import AdaptiveStepper


def coarse(**kw):
    opts = dict(h_min=1e-2, h_max=5e-2, rtol=1e-4)
    opts.update(kw)
    return scenario.load("disorder-limited").with_options(**opts)


@pytest.fixture(scope="module")
def run_past_peak():
    scn = coarse(end_strain=0.2)
    prob = BandProblem(scn, comm=MPI.COMM_WORLD)
    stepper = AdaptiveStepper(prob, scn.stepper_options())
    rows = [prob.series_row()]
    stepper.run(scn.loading.end_strain / scn.loading.gdot,
                on_step=lambda info: rows.append(prob.series_row()))
    return scn, prob, stepper, rows


def test_symmetric_about_center(run_past_peak):
    scn, prob, stepper, rows = run_past_peak
    stress = np.array([r["stress"] for r in rows])
    assert stress.max() > scn.params.s0 and stress[-1] < 0.99 * stress.max()   # past the peak
    p = prob.profile()
    y = p["y"]
    np.testing.assert_allclose(y, -y[::-1], atol=1e-12)        # the mesh mirrors exactly
    for name in ("chi", "a", "gdot_pl"):
        f = p[name]
        assert np.abs(f - f[::-1]).max() <= 1e-8 * np.abs(f).max(), name


def test_band_forms_at_center(run_past_peak):
    scn, prob, stepper, rows = run_past_peak
    p, last = prob.profile(), rows[-1]
    i0 = int(np.argmin(np.abs(p["y"])))
    assert p["y"][i0] == 0.0
    assert p["gdot_pl"][i0] == p["gdot_pl"].max() and p["a"][i0] == p["a"].min()
    assert last["a_center"] < 0.2 * scn.params.a0 and last["a_edge"] == pytest.approx(
        scn.params.a0, rel=1e-2)
    assert 0 < last["band_width"] < 0.5 and last["comminuted_width"] > 0
    # energies (the first law against its prediction: tests/test_energy.py)
    e = last
    assert e["plastic_work"] > 0 and e["fracture_energy"] > 0 and e["heat"] > 0
    assert e["first_law_residual"] == (e["plastic_work"] - e["fracture_energy"]
                                       - e["compaction_work"] - e["heat"])
    assert set(SERIES_COLUMNS) <= set(last) and all(math.isfinite(v) for v in last.values())
    # accumulated plastic strain: its mean = total strain - elastic strain s/G
    mean_pl = np.trapz(p["plastic_strain"], p["y"]) / (2 * scn.mesh.L)
    elastic = last["stress"] / scn.params.G
    assert mean_pl == pytest.approx(0.2 - elastic, rel=2e-2)
    st = prob.stats()
    assert st["cells"] > 50 and st["snes_iterations"] >= stepper.state.steps


def test_level_set_width_interpolates():
    y = np.array([-2.0, -1.0, 0.0, 1.0, 2.0])
    f = np.array([0.0, 0.0, 2.0, 0.0, 0.0])
    assert level_set_width(y, f, 1.0) == pytest.approx(1.0)
    assert level_set_width(y, f, 1.0, above=False) == pytest.approx(3.0)
    assert level_set_width(y, np.zeros(5), 0.0) == 0.0


def test_xdmf_reads_back_with_meshio(tmp_path):
    scn = coarse(end_strain=0.01, h_min=5e-2, h_max=1e-1)
    prob = BandProblem(scn)
    stepper = AdaptiveStepper(prob, scn.stepper_options())
    path = tmp_path / "fields.xdmf"
    with prob.field_writer(path) as w:
        w.write(0.0)
        stepper.run(scn.loading.end_strain / scn.loading.gdot)
        w.write(stepper.state.t)
    with meshio.xdmf.TimeSeriesReader(str(path)) as r:
        points, cells = r.read_points_cells()
        assert r.num_steps == 2
        t, data, _ = r.read_data(1)
    assert t == pytest.approx(stepper.state.t)
    assert set(data) == {"chi", "a", "gdot_pl", "plastic_strain", "Lambda"}
    assert cells[0].type == "line" and len(points) == prob.stats()["nodes"]
    order = np.argsort(points[:, 0])
    prof = prob.profile()
    np.testing.assert_allclose(data["chi"][order, 0], prof["chi"], rtol=1e-14)
    np.testing.assert_allclose(data["Lambda"][order, 0], 2 * np.exp(-1 / prof["chi"]), rtol=1e-12)


def test_same_forms_and_solver_run_on_a_2d_layer():
    """The forms and the solver are dimension independent: on a 2-D layer (y = x[1]) the band
    forms through the peak and the solution does not depend on x."""
    from fem_gouge import compat
    mesh = compat.rectangle_mesh(MPI.COMM_WORLD, 0.0, -1.0, 0.1, 1.0, 2, 40)
    scn = coarse(end_strain=0.165)
    prob = BandProblem(scn, mesh=mesh)
    AdaptiveStepper(prob, scn.stepper_options()).run(scn.loading.end_strain / scn.loading.gdot)
    row = prob.series_row()
    assert row["stress"] > scn.params.s0 and row["a_center"] < 0.5 * scn.params.a0
    # x-invariance on the nodes themselves (profile() samples only the mid-line x = W/2)
    chi_field = prob.output_fields()["chi"]
    ys = np.round(compat.dof_coordinates(chi_field.function_space)[:, 1], 12)
    chi_nodes = compat.values(chi_field)
    for yv in np.unique(ys):
        chi = chi_nodes[ys == yv]
        assert chi.size >= 2
        assert np.ptp(chi) <= 1e-5 * chi.max()    # x-invariant up to quadrature of the diffusion


def test_batched_outputs_equal_per_step_outputs(run_past_peak):
    """BandProblem computes the outputs of many accepted steps at once (take_series, as
    runner.simulate uses it); the fixture asked for a row after every step.  The numbers must
    not depend on the batching."""
    scn, prob, stepper, rows = run_past_peak
    fresh = BandProblem(scn, comm=MPI.COMM_WORLD)
    assert fresh.series_batch > 1
    st = AdaptiveStepper(fresh, scn.stepper_options())
    st.run(scn.loading.end_strain / scn.loading.gdot)
    series = fresh.take_series()
    assert st.state.steps == stepper.state.steps == len(series["stress"])
    for c in SERIES_COLUMNS:
        np.testing.assert_array_equal(series[c], [r[c] for r in rows[1:]], err_msg=c)
    np.testing.assert_array_equal(fresh.output_fields()["plastic_strain"].x.array,
                                  prob.output_fields()["plastic_strain"].x.array)
    assert fresh.take_series()["stress"].size == 0          # taken once


def test_level_set_width_of_many_profiles_is_that_of_each():
    y = np.linspace(-1.0, 1.0, 7)
    f = np.array([np.cos(y), 1.0 - y ** 2, np.zeros(7)])
    levels = np.array([0.7, 0.5, 0.0])
    widths = level_set_width(y, f, levels)
    assert widths.shape == (3,)
    for w, fi, lev in zip(widths, f, levels):
        assert w == pytest.approx(level_set_width(y, fi, lev), rel=1e-14)
