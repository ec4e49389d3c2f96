"""The same scenarios give the same numbers on Debian 12 (dolfinx 0.5.2) and Debian 13 (dolfinx
0.9): this stack's run of every case of fem_gouge.verification.cross_stack against the copy
stored from the other stack (1e-8 relative at every output strain), and against this stack's own
copy (1e-10: nothing changed the numbers since it was written)."""
import json
from pathlib import Path

import pytest

from fem_gouge.verification import cross_stack as X

DATA = Path(__file__).parent / "data" / "cross_stack"
STACKS = {p.stem: json.loads(p.read_text()) for p in sorted(DATA.glob("*.json"))}


def test_both_stacks_are_stored():
    assert {"dolfinx-0.5.2", "dolfinx-0.9.0"} <= set(STACKS), sorted(STACKS)
    for name, data in STACKS.items():
        assert data["stack"] == name and set(data["cases"]) == set(X.CASES), name


@pytest.fixture(scope="module")
def here():
    return {name: X.output_values(name) for name in X.CASES}


@pytest.mark.parametrize("case", list(X.CASES))
def test_agrees_with_every_stored_stack(here, case):
    for name, data in STACKS.items():
        tol = 1e-10 if name == X.stack() else X.RTOL
        worst, where = X.worst_difference(data["cases"][case], here[case])
        assert worst <= tol, f"{case}: {worst:.2e} from {name} ({where}; tolerance {tol:g})"


def test_the_comparison_sees_a_wrong_number(here):
    """worst_difference is not blind: a 1e-7 change in one stress value is caught."""
    case = "disorder-limited"
    wrong = {c: list(v) for c, v in here[case].items()}
    wrong["stress"][2] *= 1 + 1e-7
    worst, where = X.worst_difference(here[case], wrong)
    assert worst > X.RTOL and where.startswith("stress")
