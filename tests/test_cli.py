"""The fem-gouge command: outputs, and one-line errors with exit code 2 for bad input."""
import csv
import json
import os

import pytest

from fem_gouge.output import UNITS

HOMOGENEOUS_COLUMNS = ["time", "strain", "stress", "chi", "a", "gdot_pl", "plastic_work",
                       "fracture_energy", "compaction_work", "heat", "first_law_residual", "dt",
                       "newton_its"]


def test_list_names_the_scenarios(cli):
    r = cli("list")
    assert r.returncode == 0
    for name in ("homogeneous-slow", "homogeneous-fast", "disorder-limited", "diffusion-limited"):
        assert name in r.stdout


def test_run_homogeneous_fast_shows_the_breakage_stress_drop(cli, tmp_path):
    r = cli("run", "homogeneous-fast", "--out", "fast", "--quiet")
    assert r.returncode == 0, r.stderr
    out = tmp_path / "fast"
    with open(out / "series.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == HOMOGENEOUS_COLUMNS
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "homogeneous-fast"
    assert summary["columns"] == {c: UNITS[c] for c in HOMOGENEOUS_COLUMNS}
    assert summary["solver"]["steps"] == len(rows) - 1
    assert summary["options"]["kappa0"] == 0.1 and summary["options"]["gdot"] == 10.0
    assert not list(out.glob("*.png"))        # figures only when asked for
    assert not (tmp_path / ".fast.partial").exists()
    r = cli("plot", "fast")
    assert r.returncode == 0, r.stderr
    figures = ("stress_strain.png", "energy.png", "grain_size.png")
    assert r.stdout.split() == [os.path.join(os.path.realpath(out), png) for png in figures]
    for png in figures:
        assert (out / png).stat().st_size > 10_000

    r0 = cli("run", "homogeneous-fast", "--set", "kappa0=0", "--out", "fast0", "--quiet")
    assert r0.returncode == 0, r0.stderr
    with open(tmp_path / "fast0" / "series.csv") as f:
        rows0 = list(csv.DictReader(f))
    with_breakage, without = float(rows[-1]["stress"]), float(rows0[-1]["stress"])
    assert with_breakage < 0.6 * without      # comminution lubricates: ~16 vs ~33 MPa (Fig. 2b)


def test_run_plots_draws_the_figures_at_the_end(cli, tmp_path):
    r = cli("run", "homogeneous-fast", "--set", "end_strain=0.2", "--out", "fast", "--quiet",
            "--plots")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in (tmp_path / "fast").glob("*.png")) == \
        ["energy.png", "grain_size.png", "stress_strain.png"]


@pytest.mark.parametrize("args, message", [
    (("run", "no-such-scenario"), "unknown scenario"),
    (("run", "homogeneous-fast", "--set", "no_such=1"), "unknown option 'no_such'"),
    (("run", "homogeneous-fast", "--set", "p=-25e6"), "p = -25000000.0: must be > 0"),
    (("run", "homogeneous-fast", "--set", "a0=0"), "a0 = 0.0: must be > 0"),
    (("run", "homogeneous-fast", "--set", "chi_hat0=abc"), "chi_hat0 = 'abc': expected float"),
    (("run", "homogeneous-fast", "--set", "kappa0"), "expected name=value"),
    (("run", "homogeneous-fast", "--set", "rho=0.1"), "rho > 0 needs T_law='tanh'"),
    (("run", "homogeneous-fast", "--set", "integrator=rk4"), "integrator = 'rk4': expected one of"),
])
def test_bad_input_is_one_line_exit_2_and_no_output(cli, tmp_path, args, message):
    r = cli(*args, "--out", "out")
    assert r.returncode == 2
    assert message in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists() and not (tmp_path / ".out.partial").exists()


def test_unwritable_output_directory(cli, tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):
            # root ignores permission bits: make the parent a file instead
            target = tmp_path / "a_file" / "out"
            (tmp_path / "a_file").write_text("")
        else:
            target = locked / "out"
        r = cli("run", "homogeneous-fast", "--out", target)
    finally:
        locked.chmod(0o700)
    assert r.returncode == 2
    assert "not writable" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not target.exists()


def test_existing_output_directory_needs_force(cli, tmp_path):
    r = cli("run", "homogeneous-fast", "--out", "done", "--set", "end_strain=0.1", "--quiet")
    assert r.returncode == 0
    r = cli("run", "homogeneous-fast", "--out", "done", "--set", "end_strain=0.2")
    assert r.returncode == 2 and "--force" in r.stderr
    r = cli("run", "homogeneous-fast", "--out", "done", "--set", "end_strain=0.2", "--force", "--quiet")
    assert r.returncode == 0 and '"end_strain": 0.2' in (tmp_path / "done" / "summary.json").read_text()


def test_force_replaces_only_fem_gouge_directories(cli, tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("a user's file")
    r = cli("run", "homogeneous-fast", "--out", "mine", "--set", "end_strain=0.1", "--force")
    assert r.returncode == 2 and "not created by fem_gouge" in r.stderr
    assert (tmp_path / "mine" / "notes.txt").read_text() == "a user's file"


def test_show_prints_units_and_equations(cli):
    r = cli("show", "homogeneous-slow", "--set", "kappa0=0")
    assert r.returncode == 0
    assert "kappa0" in r.stdout and "= 0.0" in r.stdout
    assert "Pa" in r.stdout and "eq:sdot" in r.stdout


def test_solver_failure_names_where_and_why_and_leaves_no_output(cli, tmp_path):
    r = cli("run", "homogeneous-fast", "--out", "out", "--quiet",
            "--set", "fixed_dt=true", "--set", "dt_initial_strain=1e-2", "--set", "newton_max_it=1")
    assert r.returncode == 3
    assert "time integration failed at strain" in r.stderr and "Newton did not converge" in r.stderr
    assert not (tmp_path / "out").exists() and not (tmp_path / ".out.partial").exists()


@pytest.mark.parametrize("edit, message", [
    (("[params]", "[params]\nkappa00 = 0.2"), "[params] unknown key 'kappa00'; expected one of p, s0"),
    (("chibar = 0.065", "chibar = \"high\""), "[initial] chibar = 'high': expected a number"),
    (("gdot = 10.0", "gdot = -10.0"), "[loading] gdot = -10.0: must be > 0"),
    (("[loading]", "[lodaing]"), "unknown table or key 'lodaing'"),
    (("kind = \"homogeneous\"", "kind = \"bulk\""), "kind = 'bulk': expected one of"),
])
def test_scenario_file_errors_name_the_file_and_key(cli, tmp_path, edit, message):
    from fem_gouge.scenario import builtin_dir
    text = (builtin_dir() / "homogeneous-fast.toml").read_text()
    if "[params]" not in text:
        text += "\n[params]\n"
    case = tmp_path / "my_case.toml"
    case.write_text(text.replace(*edit, 1))
    r = cli("run", case, "--out", "out")
    assert r.returncode == 2
    assert str(case) in r.stderr and message in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()


def test_a_copied_scenario_file_runs(cli, tmp_path):
    from fem_gouge.scenario import builtin_dir
    case = tmp_path / "my_case.toml"
    case.write_text((builtin_dir() / "homogeneous-fast.toml").read_text()
                    .replace("end_strain = 1.0", "end_strain = 0.3"))
    r = cli("run", case, "--out", "out", "--quiet")
    assert r.returncode == 0, r.stderr
    assert '"end_strain": 0.3' in (tmp_path / "out" / "summary.json").read_text()


def test_progress_is_plain_lines_off_a_terminal_and_silent_with_quiet(cli):
    r = cli("run", "homogeneous-fast", "--out", "a")
    lines = [l for l in r.stdout.splitlines() if l.startswith("homogeneous-fast: strain")]
    assert r.returncode == 0 and len(lines) >= 10
    assert "MPa" in lines[-1] and "newton=" in lines[-1]
    r = cli("run", "homogeneous-fast", "--out", "b", "--quiet")
    assert r.returncode == 0 and r.stdout == ""
