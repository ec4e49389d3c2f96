"""The docs cannot drift from the code: every `$ ` command in README.md and docs/*.md runs, the
quick start is the two make commands CI uses, and the README's table of numbers is current."""
import os
import re
import subprocess
import sys

import pytest

from conftest import ROOT

DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
SELF_REFERENTIAL = {"make test"}      # the test suite itself: CI runs it through .ci/run


def _commands():
    found = []
    for doc in DOCS:
        for block in re.findall(r"```console\n(.*?)```", doc.read_text(), flags=re.S):
            found += [(doc.name, line[2:].strip()) for line in block.splitlines()
                      if line.startswith("$ ")]
    return found


COMMANDS = _commands()


def test_quick_start_is_two_commands_and_ci_runs_the_test_one():
    readme = (ROOT / "README.md").read_text()
    quick = readme.split("## Quick start")[1].split("##")[0]
    block = re.findall(r"```console\n(.*?)```", quick, flags=re.S)[0]
    assert [line[2:] for line in block.splitlines()] == ["make demo", "make test"]
    assert "make test" in (ROOT / ".ci" / "run").read_text()


@pytest.mark.parametrize("doc, command", [c for c in COMMANDS if c[1] not in SELF_REFERENTIAL],
                         ids=[f"{d}: {c}" for d, c in COMMANDS if c not in SELF_REFERENTIAL])
def test_documented_command_runs(doc, command):
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1")
    r = subprocess.run(command, shell=True, cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=1200)
    assert r.returncode == 0, f"{doc}: `{command}` failed:\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"


def test_readme_numbers_are_what_the_code_gives():
    r = subprocess.run([sys.executable, str(ROOT / "demos" / "paper_numbers.py")], cwd=ROOT,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    block = re.search(r"<!-- paper-numbers:begin -->\n(.*?)<!-- paper-numbers:end -->",
                      (ROOT / "README.md").read_text(), flags=re.S).group(1)
    assert block.strip() == r.stdout.strip(), \
        "README's numbers are stale: run `.venv/bin/python demos/paper_numbers.py --write-readme`"


def test_layout_names_every_module():
    """The README's Layout section is drawn from the tree: it names every module of the package,
    one in a subpackage by its path in the package (verification/reference.py), and no module
    that is not there (a moved or deleted one)."""
    layout = (ROOT / "README.md").read_text().split("## Layout")[1]
    block = re.search(r"```\n(.*?)```", layout, flags=re.S).group(1)
    named = set(re.findall(r"(?<![\w./])((?:\w+/)*\w+\.py)\b", block))
    package = ROOT / "fem_gouge"
    modules = {p.relative_to(package).as_posix() for p in package.rglob("*.py")
               if p.name != "__init__.py"}
    assert sorted(modules - named) == [], "modules missing from README's Layout"
    assert sorted(named - modules) == [], "README's Layout names modules that do not exist"
