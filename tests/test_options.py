"""Input hygiene (issue 11, part 6): every option has a checked range, and every bad input --
an option value, a `--set` text, a scenario file -- is a one-line ParameterError naming it.

Property-based (hypothesis): for every option, values inside its range are accepted and
round-trip through parse_value, with_options, to_options (JSON) and from_options; values
outside are refused with ParameterError, never another exception; arbitrary text and arbitrary
TOML-like documents give nothing but ParameterError.  Then one explicit test per item."""
import dataclasses
import json
import logging
import math
import os
import re
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fem_gouge import scenario as S
from fem_gouge.logs import quiet_jit_logs
from fem_gouge.params import MAX_LIST, ParameterError, describe, field_kind
from fem_gouge.scenario import GROUPS, parse_value
from fem_gouge.sweep import sweep

FIELDS = {f.name: f for cls in GROUPS.values() for f in dataclasses.fields(cls)}
NAMES = sorted(FIELDS)
# a band scenario without output strains: the cross-field checks are those of chibar + chip,
# dt_min and end_strain only; gdot = 10 /s
BAND = dataclasses.replace(S.load("homogeneous-fast"), kind="band")
ELASTIC = dataclasses.replace(BAND, kind="elastic-layer")   # ends = 'periodic' needs the kind
SCALE = int(os.environ.get("FEM_GOUGE_HYPOTHESIS_SCALE", "1"))   # more examples: e.g. 20
FAST = settings(max_examples=20 * SCALE, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow])
FUZZ = settings(max_examples=100 * SCALE, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
FLOOR = 1e-300      # companions divide values; below this they would underflow to 0
CEILING = {"chibar": 0.999, "chip": 0.99, "dt_min": 1e290}   # room for the companions


# --- strategies from the field metadata ----------------------------------------------------
def _bounds(name):
    m = FIELDS[name].metadata
    return m["lo"], m["hi"], m["lo_open"], m["hi_open"]


def in_range(name):
    f = FIELDS[name]
    kind, m = field_kind(f), f.metadata
    if m.get("check") == "choice":
        return st.sampled_from(m["choices"])
    if kind == "bool":
        return st.booleans()
    if kind == "file":
        stem = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"),
                       min_size=1, max_size=30).map(str.strip).filter(bool)
        return st.one_of(st.none(), st.just(""), stem.map(lambda s: s + ".msh"))
    if kind == "tuple":   # strains on a 1e-4 grid: distinct profile file names, distinct steps
        return st.lists(st.integers(1, 10**6).map(lambda i: i * 1e-4), max_size=20) | \
            st.integers(1, 10**6).map(lambda i: i * 1e-4)          # one number: a list of one
    lo, hi, lo_open, hi_open = _bounds(name)
    if kind == "int":
        return st.integers(int(lo) + lo_open, int(hi) - hi_open)
    low = max(lo, FLOOR)
    numbers = st.floats(min_value=low, max_value=min(hi, CEILING.get(name, 1e300)),
                        exclude_min=lo_open and low == lo, exclude_max=hi_open and hi <= 1e300,
                        allow_nan=False)
    if m.get("check") == "vft":
        return st.one_of(st.just(math.nan), numbers)
    return numbers


VFT = dict(vft_q0=1e-2, vft_A=0.5, vft_chi_hat1=0.05, vft_b=2.0, vft_chi_hatA=0.2)


def companions(name, v) -> dict:
    """Other options that keep the cross-field checks true for option `name` = v."""
    g, dt0 = BAND.loading.gdot, BAND.solver.dt_initial_strain
    floor = lambda: min(1e-12, v / g / 4)  # noqa: E731   # dt_min below the run time
    make = {
        "L": lambda: dict(h_min=min(2e-3, v), h_max=min(2e-2, v), fine_width=min(0.3, v / 2)),
        "h_min": lambda: dict(L=1e4, h_max=1e4),
        "h_max": lambda: dict(L=1e4, h_min=min(2e-3, v)),
        "fine_width": lambda: dict(L=1e4),
        "chibar": lambda: dict(chip=0.0, chi_hat0=max(0.12, (1 + v) / 2)),
        "chip": lambda: dict(chibar=1e-3, chi_hat0=max(0.12, (1 + 1e-3 + v) / 2)),
        "chi_hat0": lambda: dict(chibar=v / 2, chip=0.0),
        "rho": lambda: dict(T_law="tanh"),
        "Lambda_eq_law": lambda: dict(closure="transient"),
        "stz_time_factor": lambda: dict(closure="transient"),
        "chi_hat_law": lambda: VFT if v == "vft" else {},
        "dt_min": lambda: dict(gdot=min(g, dt0 / (4 * v))),    # below the first step too
        "end_strain": lambda: dict(dt_min=floor()),
        "output_strains": lambda: dict(end_strain=100.0),
        "profiles": lambda: dict(end_strain=100.0),
    }.get(name)
    return make() if make else {}


def canonical(name, v):
    kind = field_kind(FIELDS[name])
    if kind == "float":
        return float(v)
    if kind == "tuple":
        return tuple(sorted(set(map(float, v if isinstance(v, list) else [v]))))
    if kind == "file":
        return v or None
    return v


def as_text(name, v, spelling=0):
    kind = field_kind(FIELDS[name])
    if kind == "bool":
        return [("true", "false"), ("yes", "no"), ("1", "0"), ("TRUE", "False")][spelling][not v]
    if kind == "tuple":
        return ",".join(map(repr, v)) if isinstance(v, list) else repr(v)
    if kind == "file":
        return v or ""
    return repr(v) if kind == "float" else str(v)


def same(a, b) -> bool:
    """== with NaN equal to NaN (the unset vft_* constants)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


def junk():
    """Values of the wrong type for any option."""
    return st.one_of(st.none(), st.text(max_size=10), st.binary(max_size=5),
                     st.lists(st.integers(), min_size=1, max_size=3), st.dictionaries(
                         st.text(max_size=3), st.integers(), max_size=2),
                     st.complex_numbers(allow_nan=False))


def out_of_range(name):
    f = FIELDS[name]
    kind, m = field_kind(f), f.metadata
    if m.get("check") == "choice":
        return st.one_of(st.text(max_size=12).filter(lambda s: s not in m["choices"]),
                         st.sampled_from(m["choices"]).map(str.upper).filter(
                             lambda s: s not in m["choices"]), st.integers(), st.booleans())
    if kind == "bool":
        return st.one_of(st.integers(), st.floats(), junk())
    if kind == "file":
        return st.one_of(st.text(max_size=12).filter(lambda s: s and not s.lower().endswith(
            ".msh")), st.just("a\x00b.msh"), st.just("x" * 5000 + ".msh"), st.integers(),
            st.lists(st.text(), min_size=1))
    if kind == "tuple":
        bad = st.one_of(st.floats(max_value=0.0), st.floats(min_value=100.0, exclude_min=True),
                        st.just(math.nan), st.booleans(), st.text(max_size=3), st.none())
        return st.one_of(st.lists(bad, min_size=1, max_size=4).flatmap(
            lambda b: st.lists(st.just(0.5), max_size=2).map(lambda ok: ok + b)),
            st.text(max_size=10), st.dictionaries(st.text(max_size=3), st.integers(), min_size=1),
            st.just([0.5] * (MAX_LIST + 1)), st.just([[0.5]]), bad.filter(
                lambda x: not isinstance(x, float) or not 0 < x <= 100))
    lo, hi, lo_open, hi_open = _bounds(name)
    if kind == "int":
        outs = [st.integers(max_value=int(lo) - 1 + lo_open),
                st.floats(), st.integers(0, 100).map(float)]     # 3.0 is not an integer
        if math.isfinite(hi):
            outs.append(st.integers(min_value=int(hi) + 1 - hi_open))
        return st.one_of(*outs, st.booleans(), junk())
    outs = [st.floats(max_value=lo, exclude_max=not lo_open).filter(
                lambda x: x < lo or (lo_open and x == lo)),
            st.sampled_from([math.inf, -math.inf]), st.integers(min_value=10**309),
            st.booleans(), junk()]
    if math.isfinite(hi):
        outs.append(st.floats(min_value=hi, exclude_min=not hi_open, allow_nan=False))
        outs.append(st.integers(min_value=int(hi) + 1, max_value=int(hi) + 10**20))
    if m.get("check") != "vft":
        outs.append(st.just(math.nan))
    return st.one_of(*outs)


# --- properties ------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
@FAST
@given(data=st.data())
def test_values_in_range_are_accepted_and_round_trip(name, data):
    v = data.draw(in_range(name), label=name)
    text = as_text(name, v, data.draw(st.integers(0, 3)))
    parsed = parse_value(name, text)
    base = ELASTIC if name == "ends" else BAND
    scn = base.with_options(**companions(name, v), **{name: parsed})
    assert same(scn.options()[name], canonical(name, v)), (text, parsed)
    direct = base.with_options(**companions(name, v), **{name: v})
    assert same(direct.options()[name], canonical(name, v))
    back = S.from_options(json.loads(json.dumps(S.to_options(scn))))
    assert all(same(back.options()[k], x) for k, x in scn.options().items())
    # the canonical value is a fixed point: setting it again changes nothing
    again = scn.with_options(**{name: scn.options()[name]})
    assert same(again.options()[name], scn.options()[name])


@pytest.mark.parametrize("name", NAMES)
@FAST
@given(data=st.data())
def test_values_out_of_range_are_refused_naming_the_option(name, data):
    v = data.draw(out_of_range(name), label=name)
    with pytest.raises(ParameterError) as exc:
        BAND.with_options(**{name: v})
    assert name in str(exc.value) and "\n" not in str(exc.value)


OPTION_TEXT = st.text(max_size=40) | st.from_regex(
    r"\A\s*[-+]?(\d+(\.\d*)?|inf|nan)(e[-+]?\d+)?(\s*,\s*[-+]?\d+(\.\d*)?)*\s*\Z")


@FUZZ
@given(name=st.sampled_from(NAMES) | st.text(max_size=12), text=OPTION_TEXT)
def test_any_set_text_is_accepted_or_a_parameter_error(name, text):
    try:
        BAND.with_options(**{name: parse_value(name, text)})
    except ParameterError as exc:
        assert "\n" not in str(exc)


SCALARS = st.one_of(st.booleans(), st.integers(), st.floats(), st.text(max_size=12),
                    st.datetimes(), st.sampled_from(["ndf", "none", "band", "layer", "0.1"]))
VALUES = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=3) | st.dictionaries(
    st.sampled_from(NAMES) | st.text(max_size=6), inner, max_size=3), max_leaves=8)
TABLES = st.dictionaries(st.sampled_from(NAMES) | st.text(max_size=6), VALUES, max_size=4)
DOCS = st.fixed_dictionaries(
    {}, optional={"name": st.sampled_from(["ok", "a/b", "..", ""]) | VALUES,
                  "kind": st.sampled_from(tuple(S.KINDS)) | VALUES, "description": VALUES,
                  **{g: TABLES | VALUES for g in GROUPS}}) | st.dictionaries(
    st.text(max_size=8), VALUES, max_size=4)


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, (int, str)):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(map(toml_value, v)) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k, ensure_ascii=False)} = {toml_value(x)}"
                               for k, x in v.items()) + "}"
    return v.isoformat()     # datetime


def toml_doc(doc: dict) -> str:
    return "\n".join(f"{json.dumps(k, ensure_ascii=False)} = {toml_value(v)}"
                     for k, v in doc.items()) + "\n"


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    return tmp_path_factory.mktemp("docs")


@FUZZ
@given(doc=DOCS)
def test_any_toml_document_loads_or_is_a_parameter_error(scratch, doc):
    for load in (lambda: S.from_dict(doc), lambda: S.load(_write(scratch, toml_doc(doc)))):
        try:
            scn = load()
        except ParameterError as exc:
            assert "\n" not in str(exc).strip()
        else:
            assert S.NAME_RE.fullmatch(scn.name)


@FUZZ
@given(data=st.data())
def test_mutated_builtin_scenarios_load_or_are_a_parameter_error(scratch, data):
    name = data.draw(st.sampled_from(S.builtin_names()))
    lines = (S.builtin_dir() / f"{name}.toml").read_text().splitlines()
    i = data.draw(st.integers(0, len(lines) - 1))
    key = lines[i].partition("=")[0] if "=" in lines[i] else ""
    new = data.draw(st.one_of(st.text(max_size=20), VALUES.map(toml_value)))
    lines[i] = f"{key}= {new}" if key else new
    try:
        S.load(_write(scratch, "\n".join(lines)))
    except ParameterError as exc:
        assert "\n" not in str(exc).strip()


@FUZZ
@given(raw=st.binary(max_size=200))
def test_any_bytes_load_or_are_a_parameter_error(scratch, raw):
    path = scratch / "bytes.toml"
    path.write_bytes(raw)
    try:
        S.load(path)
    except ParameterError:
        pass


def _write(directory, text: str):
    path = directory / "doc.toml"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    return path


# --- 1. ranges -------------------------------------------------------------------------------
@pytest.mark.parametrize("name, text, message", [
    ("rtol", "100", "rtol = 100.0: must be <= 0.1"),
    ("rtol", "0", "rtol = 0.0: must be >= 1e-12"),
    ("newton_rtol", "0.1", "newton_rtol = 0.1: must be <= 1e-2"),
    ("dt_initial_strain", "2", "dt_initial_strain = 2.0: must be <= 1"),
    ("dt_max_strain", "0", "dt_max_strain = 0.0: must be > 0"),
    ("newton_max_it", "0", "newton_max_it = 0: must be >= 1"),
    ("newton_max_it", "1001", "newton_max_it = 1001: must be <= 1000"),
    ("end_strain", "0", "end_strain = 0.0: must be > 0"),
    ("end_strain", "101", "end_strain = 101.0: must be <= 100"),
    ("kappa0", "1.5", "kappa0 = 1.5: must be <= 1"),
    ("eps_Z", "1", "eps_Z = 1.0: must be < 1"),
    ("chi_hat0", "1", "chi_hat0 = 1.0: must be < 1"),
    ("chibar", "-0.1", "chibar = -0.1: must be > 0"),
    ("output_every", "-1", "output_every = -1: must be >= 0"),
    ("checkpoint_every", "-5", "checkpoint_every = -5: must be >= 0"),
    ("profiles", "0.1,-0.2", "profiles = (0.1, -0.2): -0.2 must be > 0"),
    ("output_strains", "0.1,inf", "expected a finite number"),
    ("gdot", "1e7", "gdot = 10000000.0: must be <= 1e6"),
    ("a0", "0.5", "a0 = 0.5: must be <= 0.1"),
    ("p", "nan", "p = nan: expected a finite number"),
    ("nx", "2.5", "nx = '2.5': expected int"),
    ("seed", "-1", "seed = -1: must be >= 0"),
    ("k", "701", "k = 701.0: must be <= 700"),
])
def test_out_of_range_options_say_which_and_why(name, text, message):
    with pytest.raises(ParameterError) as exc:
        BAND.with_options(**{name: parse_value(name, text)})
    assert message in str(exc.value)
    assert "range" in str(exc.value) or "expected" in str(exc.value)


@pytest.mark.parametrize("changes, message", [
    (dict(h_min=0.5, h_max=0.1), "h_min = 0.5 must not exceed h_max = 0.1"),
    (dict(h_max=2.0), "h_max = 2.0 must not exceed L = 1.0"),
    (dict(fine_width=1.0), "fine_width = 1.0 must be smaller than L = 1.0"),
    (dict(dt_min=1e-3, profiles=(0.1, 0.1 + 5e-3)), "the step to it, 0.0005 s, would be below "
                                                     "dt_min = 0.001 s"),
    (dict(output_strains=(0.1, 0.1 + 1e-13)), "is too close to strain 0.1"),
    (dict(profiles=(1.0 - 1e-14,)), "end_strain 1.0 is too close to strain"),
    (dict(profiles=(0.1, 0.1000001)), "would both write profiles/strain_0.1.csv"),
])
def test_cross_field_checks(changes, message):
    with pytest.raises(ParameterError, match=re.escape(message)):
        BAND.with_options(**changes)


def test_a_random_field_needs_a_correlation_length_of_at_most_ten_layer_lengths():
    layer = S.load("layer-2d").with_options(perturbation="random", amplitude=0.3)
    assert layer.with_options(correlation_length=5.0).initial.correlation_length == 5.0
    with pytest.raises(ParameterError, match="correlation_length = 6 m exceeds 10 W = 5 m"):
        layer.with_options(correlation_length=6.0)
    assert BAND.with_options(correlation_length=6.0)     # not used by a band


def test_dt_initial_above_dt_max_is_allowed_since_the_first_step_is_their_minimum():
    scn = BAND.with_options(dt_initial_strain=1e-2, dt_max_strain=5e-3)
    assert scn.solver.dt_initial_strain == 1e-2


def test_a_msh_file_lifts_the_grading_checks():
    assert BAND.with_options(msh_file="m.msh", h_min=0.5, h_max=0.1).mesh.msh_file == "m.msh"


def test_every_option_shows_its_range():
    for group in GROUPS:
        for d in describe(getattr(BAND, group)):
            assert d["range"], d["name"]
            if field_kind(FIELDS[d["name"]]) in ("float", "int", "tuple"):
                assert f"(range {d['range']})" in d["doc"]
        for d in describe(getattr(BAND, group), range_in_doc=False):
            assert "(range " not in d["doc"]


def test_builtin_scenarios_are_inside_the_ranges():
    for name in S.builtin_names():
        scn = S.load(name)
        back = S.from_options(json.loads(json.dumps(S.to_options(scn))))
        assert all(same(back.options()[k], v) for k, v in scn.options().items())


def test_cli_refuses_rtol_100_in_one_line_and_shows_ranges(cli):
    r = cli("run", "homogeneous-fast", "--set", "rtol=100", "--out", "out")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "rtol = 100.0: must be <= 0.1" in r.stderr
    r = cli("show", "homogeneous-fast")
    assert r.returncode == 0 and "(range [1e-12, 0.1])" in r.stdout


# --- 2. chibar vs chi_hat0 -------------------------------------------------------------------
@pytest.mark.parametrize("kind, changes", [
    ("band", dict(chibar=0.11, chip=0.01)),          # the peak chibar + chip = chi_hat0
    ("band", dict(chibar=0.13)),
    ("layer", dict(chi_hat0=0.05)),                   # below the default chibar 0.065
    ("homogeneous", dict(chibar=0.12)),
])
def test_initial_compactivity_at_or_above_chi_hat0_is_refused(kind, changes):
    with pytest.raises(ParameterError, match="not below chi_hat0.*no strain softening"):
        dataclasses.replace(BAND, kind=kind).with_options(**changes)


def test_chibar_refusal_names_the_scenario_file(tmp_path):
    path = tmp_path / "hot.toml"
    path.write_text('name = "hot"\nkind = "band"\n[initial]\nchibar = 0.2\n')
    with pytest.raises(ParameterError, match=re.escape(f"{path}: chibar + chip = 0.2 is not below")):
        S.load(path)


def test_homogeneous_runs_ignore_chip():
    scn = dataclasses.replace(BAND, kind="homogeneous").with_options(chibar=0.1, chip=0.05)
    assert scn.initial.chip == 0.05


# --- 3. lists ---------------------------------------------------------------------------------
def test_a_single_number_is_a_list_of_one(tmp_path):
    path = tmp_path / "one.toml"
    path.write_text('name = "one"\nkind = "band"\n[output]\nprofiles = 0.1\noutput_strains = 2\n')
    scn = S.load(path)
    assert scn.output.profiles == (0.1,) and scn.output.output_strains == (2.0,)
    assert parse_value("profiles", "0.1") == (0.1,)
    assert BAND.with_options(profiles=parse_value("profiles", "0.1")).output.profiles == (0.1,)
    assert BAND.with_options(output_strains=0.3).output.output_strains == (0.3,)


def test_lists_are_sorted_without_repeats():
    assert parse_value("profiles", "[0.3, 0.1, 0.3]") == (0.3, 0.1, 0.3)
    scn = BAND.with_options(profiles=parse_value("profiles", "0.3,0.1,0.3"),
                            output_strains=[0.5, 0.2, 0.2])
    assert scn.output.profiles == (0.1, 0.3) and scn.output.output_strains == (0.2, 0.5)
    assert BAND.with_options(profiles=parse_value("profiles", "")).output.profiles == ()


@pytest.mark.parametrize("toml, message", [
    ('profiles = [0.1, "a"]', "expected a number"),
    ('profiles = "0.1"', "expected a list of numbers"),
    ('profiles = [[0.1]]', "expected a number, not a list"),
    ('output_strains = [true]', "expected a number"),
])
def test_bad_lists_in_a_file(tmp_path, toml, message):
    path = tmp_path / "l.toml"
    path.write_text(f'name = "l"\nkind = "band"\n[output]\n{toml}\n')
    with pytest.raises(ParameterError, match=message):
        S.load(path)


# --- 4. strings ---------------------------------------------------------------------------------
def test_the_text_none_is_a_string_not_nothing():
    assert parse_value("perturbation", "none") == "none"
    assert S.load("layer-2d").with_options(
        perturbation=parse_value("perturbation", "none")).initial.perturbation == "none"
    with pytest.raises(ParameterError, match="cell_type = 'none': expected one of triangle"):
        BAND.with_options(cell_type=parse_value("cell_type", "none"))


def test_msh_file_empty_means_none_and_none_is_a_file_name():
    assert parse_value("msh_file", "") is None
    assert BAND.with_options(msh_file="").mesh.msh_file is None
    with pytest.raises(ParameterError, match="msh_file = 'none': expected a .msh file"):
        BAND.with_options(msh_file=parse_value("msh_file", "none"))
    assert BAND.with_options(msh_file="none.msh").mesh.msh_file == "none.msh"


def test_a_choice_in_the_wrong_case_lists_the_choices():
    with pytest.raises(ParameterError, match="integrator = 'NDF': expected one of ndf, bdf, "
                                             "bdf2, euler \\(choices are case-sensitive\\)"):
        BAND.with_options(integrator=parse_value("integrator", "NDF"))
    with pytest.raises(ParameterError, match="T_law = 'cosh': expected one of unity, tanh$"):
        BAND.with_options(T_law="cosh")


# --- 5. scenario files and names --------------------------------------------------------------
def _doc(tmp_path, text, name="case.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("text, message", [
    ("", "is empty"),
    ("  \n# only a comment\n", "missing key 'name'"),
    ('name = "x"\nkind = "band"\nparams = 3\n', "params = 3: expected a table \\[params\\]"),
    ('name = "x"\nkind = "band"\n[[params]]\np = 1.0\n', "expected a table \\[params\\]"),
    ('name = "x"\nkind = "band"\nloading = "fast"\n', "loading = 'fast': expected a table"),
    ('name = "x"\nkind = "band"\n[loading]\ngdot = "fast"\n',
     "\\[loading\\] gdot = 'fast': expected a number, not a string"),
    ('name = "x"\nkind = "band"\n[loading]\ngdot = true\n', "gdot = True: expected a number"),
    ('name = "x"\nkind = "band"\n[loading]\ngdot = [1.0]\n', "expected a number, not a list"),
    ('name = "x"\nkind = "band"\n[mesh]\nnx = 2.5\n', "nx = 2.5: expected an integer"),
    ('name = "x"\nkind = "band"\n[solver]\nfixed_dt = 1\n', "fixed_dt = 1: expected true or false"),
    ('name = "x"\nkind = "band"\n[output]\nplots = "yes"\n', "expected true or false"),
    ('name = 3\nkind = "band"\n', "name = 3: a scenario name is"),
    ('name = "x"\nkind = 1\n', "kind = 1: expected one of"),
    ('name = "x"\nkind = "band"\ndescription = 3\n', "description: expected a string"),
    ('name = "x"\nkind = "band"\n[loading]\ngdot = 2021-01-01\n', "expected a number"),
    ("name = " + "[" * 3000 + "]" * 3000, "not valid TOML: nested too deeply"),
    ("name = " + "[" * 50 + "]" * 50 + "\nkind = 'band'", "name = \\[\\[\\["),
    ("name = [\n", "not valid TOML"),
    ('name = "x"\nkind = "band"\nk = 1\n', "unknown table or key 'k'"),
])
def test_bad_scenario_files_are_one_line_errors_naming_the_file(tmp_path, text, message):
    path = _doc(tmp_path, text)
    with pytest.raises(ParameterError, match=message) as exc:
        S.load(path)
    assert str(path) in str(exc.value) and "\n" not in str(exc.value)


def test_a_directory_a_fifo_and_devices_are_not_scenario_files(tmp_path):
    with pytest.raises(ParameterError, match="is a directory"):
        S.load(tmp_path)
    os.mkfifo(tmp_path / "pipe.toml")           # must not wait for a writer
    with pytest.raises(ParameterError, match="not a regular file"):
        S.load(tmp_path / "pipe.toml")
    with pytest.raises(ParameterError, match="not a regular file"):
        S.load("/dev/zero")
    with pytest.raises(ParameterError, match="does not exist"):
        S.load(tmp_path / "missing.toml")


def test_binary_non_utf8_and_huge_files(tmp_path):
    (tmp_path / "bin.toml").write_bytes(b"name = \"x\"\x00\x01\x02")
    with pytest.raises(ParameterError, match="is a binary file"):
        S.load(tmp_path / "bin.toml")
    (tmp_path / "latin.toml").write_bytes('name = "caf\u00e9"\n'.encode("latin-1"))
    with pytest.raises(ParameterError, match="is not UTF-8 text"):
        S.load(tmp_path / "latin.toml")
    (tmp_path / "huge.toml").write_bytes(b"# " + b"x" * S.MAX_FILE_BYTES)
    with pytest.raises(ParameterError, match="a scenario file has at most"):
        S.load(tmp_path / "huge.toml")


def test_an_unreadable_file(tmp_path, monkeypatch):
    path = _doc(tmp_path, 'name = "x"\nkind = "band"\n')

    def denied(*args, **kwargs):      # root reads any file: stand in for chmod 000
        raise PermissionError(13, "Permission denied")
    with monkeypatch.context() as m:
        m.setattr(S.os, "open", denied)
        with pytest.raises(ParameterError, match=r"cannot open it \(Permission denied\)"):
            S.load(path)


@pytest.mark.parametrize("name", ["../evil", "a/b", "/abs", ".hidden", "x..y", "", "a b",
                                  "x" * 65, "-dash", "tab\t", "caf\u00e9"])
def test_a_scenario_name_is_a_name_never_a_path(tmp_path, name):
    with pytest.raises(ParameterError, match="a scenario name is 1-64 letters"):
        dataclasses.replace(BAND, name=name)
    path = _doc(tmp_path, f'name = {json.dumps(name)}\nkind = "band"\n')
    with pytest.raises(ParameterError, match=re.escape(f"{path}: name = ")):
        S.load(path)


def test_names_that_are_fine():
    for name in ("a", "disorder-limited", "run_2.v3", "X" * 64):
        assert dataclasses.replace(BAND, name=name).name == name


@pytest.mark.parametrize("arg, message", [
    ("no-such-scenario", "unknown scenario 'no-such-scenario'; built-in: diffusion-limited"),
    ("x\x00y", "not a scenario name or file path"),
    ("a" * 5000 + ".toml", "not a scenario name or file path"),
    ("b" * 300, "unknown scenario"),
    (3, "expected a built-in name or a file path"),
])
def test_bad_scenario_arguments(arg, message):
    with pytest.raises(ParameterError, match=message):
        S.load(arg)


@pytest.mark.parametrize("record", [{}, [], {"name": "a", "kind": "band"},
                                    {"name": "a", "kind": "band", "options": {1: 2}},
                                    {"name": "a", "kind": "band", "options": {"zz": 1}},
                                    {"name": "../a", "kind": "band", "options": {}}])
def test_bad_scenario_records(record):
    with pytest.raises(ParameterError):
        S.from_options(record)


# --- 6. sweep --jobs ----------------------------------------------------------------------------
@pytest.mark.parametrize("jobs", [0, -1, True, 2.5, "2", 10**6])
def test_sweep_refuses_bad_jobs_before_writing_anything(tmp_path, jobs):
    with pytest.raises(ParameterError, match="--jobs"):
        sweep("disorder-limited", (0.055,), (0.1,), out=tmp_path / "map", jobs=jobs)
    assert not (tmp_path / "map").exists()


def test_sweep_validates_every_case_first(tmp_path):
    with pytest.raises(ParameterError, match="sweep case chibar=0.2.*not below chi_hat0"):
        sweep("disorder-limited", (0.055, 0.2), (0.1,), out=tmp_path / "map", jobs=1)
    with pytest.raises(ParameterError, match="--chip-ratio"):
        sweep("disorder-limited", (0.055,), (0.1,), out=tmp_path / "map", chip_ratio=math.nan)
    assert not (tmp_path / "map").exists()


# --- 7. msh_file dimension ------------------------------------------------------------------------
def _msh(path, geo, dim, **parameters):
    import gmsh
    from mpi4py import MPI
    from fem_gouge import mesh as M
    if MPI.COMM_WORLD.rank == 0:
        gmsh.initialize(readConfigFiles=False)
        gmsh.option.setNumber("General.Terminal", 0)
        for k, v in parameters.items():
            gmsh.onelab.setNumber(f"Parameters/{k}", [float(v)])
        gmsh.open(str(getattr(M, geo)))
        gmsh.model.mesh.generate(dim)
        gmsh.write(str(path))
        gmsh.finalize()
    MPI.COMM_WORLD.barrier()


def test_msh_file_of_the_wrong_dimension_is_refused(tmp_path):
    from mpi4py import MPI
    from fem_gouge import mesh as M
    grading = dict(L=1.0, h_min=0.25, h_max=0.5, fine_width=0.5)
    _msh(tmp_path / "layer.msh", "LAYER_GEO", 2, W=0.5, nx=2, quad=0, **grading)
    _msh(tmp_path / "band.msh", "INTERVAL_GEO", 1, **grading)
    band = S.load("disorder-limited").with_options(msh_file=str(tmp_path / "layer.msh"))
    with pytest.raises(ParameterError, match="a 2-D mesh, but kind 'band' needs a 1-D one"):
        M.from_options(MPI.COMM_WORLD, band.mesh, layer=band.kind == "layer")
    layer = S.load("layer-2d").with_options(msh_file=str(tmp_path / "band.msh"))
    with pytest.raises(ParameterError, match="a 1-D mesh, but kind 'layer' needs a 2-D one"):
        M.from_options(MPI.COMM_WORLD, layer.mesh, layer=layer.kind == "layer")


# --- 8. JIT log lines ------------------------------------------------------------------------------
def test_quiet_jit_logs_drops_info_and_keeps_warnings():
    seen = []

    class Keep(logging.Handler):
        def emit(self, record):
            seen.append(record.getMessage())
    root = logging.getLogger()
    handler, level = Keep(), root.level
    root.addHandler(handler)
    root.setLevel(logging.INFO)       # as distutils sets it on every JIT build
    try:
        quiet_jit_logs(False)
        logging.info("running build_ext")
        logging.getLogger("ffcx").info("Calling JIT C compiler")
        logging.warning("a real warning")
        assert seen == ["a real warning"]
        quiet_jit_logs(False)          # idempotent
        quiet_jit_logs(True)
        logging.info("verbose again")
        assert seen[-1] == "verbose again"
    finally:
        quiet_jit_logs(True)
        root.removeHandler(handler)
        root.setLevel(level)


JIT_SCRIPT = """
import sys
from fem_gouge.logs import quiet_jit_logs
quiet_jit_logs(verbose=sys.argv[1] == "verbose")
import ufl
from mpi4py import MPI
from dolfinx import fem, mesh
m = mesh.create_unit_interval(MPI.COMM_SELF, 4)
x = ufl.SpatialCoordinate(m)
print(fem.assemble_scalar(fem.form((x[0] ** 2 + 0.123457) * ufl.dx)))
"""


def test_no_jit_log_lines_on_stderr_unless_verbose(tmp_path):
    def run(mode):
        env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / mode))   # an empty JIT cache
        return subprocess.run([sys.executable, "-c", JIT_SCRIPT, mode], env=env,
                              capture_output=True, text=True, timeout=300)
    quiet, verbose = run("quiet"), run("verbose")
    assert quiet.returncode == 0 and verbose.returncode == 0, quiet.stderr + verbose.stderr
    assert quiet.stderr == ""
    import ffcx
    if tuple(int(p) for p in ffcx.__version__.split(".")[:2]) < (0, 9):
        # FFCx 0.9 keeps cffi's build log off stderr itself (in the cache's .c.cached file)
        assert "INFO:root:running build_ext" in verbose.stderr
