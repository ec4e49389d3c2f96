"""The work-precision default row on both FEniCSx stacks, side by side: Debian 12 (dolfinx 0.5.2,
this machine) and Debian 13 (dolfinx 0.9, the root of tools/debian13.sh).

    .venv/bin/python benchmarks/stacks.py              # 3 rounds (~5 min; makes the root once)
    .venv/bin/python benchmarks/stacks.py --smoke      # this stack only, one scenario, 1 repeat
    .venv/bin/python benchmarks/stacks.py --tables     # the table of benchmarks/README.md

The default row is work_precision's: each scenario's defaults to strain 0.5 (run_fem: medians of
setup and solve over the repeats after a warm-up build).  Rounds alternate between the stacks
(this machine, then the root), each round a fresh process per stack running every scenario with
`--repeats` repeats, so that a varying load hits both alike; reported: the medians over the
rounds.  Errors against one truth (the FV reference of work_precision.TRUTH, computed here
once: SciPy's answer does not depend on the stack) from each stack's own series.  Results in
benchmarks/results.json, key "stacks".
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from common import CaseFailed, machine, now, options, parse, read_results, run, write_results  # noqa: E402,E501

KEY = "stacks"
MARK = "STACKS-JSON "
TIMES = ("setup_s", "solve_s", "solve_cpu_s")


def case(names, repeats: int) -> dict:
    """This stack's default rows (in a process of its own): {name: row with its series}."""
    import work_precision as wp
    from fem_gouge import output
    out = {"versions": output.versions(), "rows": {}}
    for name in names:
        out["rows"][name] = wp.run_fem(wp.base_scenario(name), None, repeats, keep_series=True)
    return out


def _parse_case_output(text: str, where: str) -> dict:
    for line in text.splitlines():
        if line.startswith(MARK):
            return json.loads(line[len(MARK):])
    raise CaseFailed(f"{where}: no result in its output:\n{text[-2000:]}")


def run_here(names, repeats) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--case", *names,
           "--repeats", str(repeats)]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=HERE.parent)
    if p.returncode:
        raise CaseFailed(f"Debian 12 case exited {p.returncode}:\n{p.stderr[-2000:]}")
    return _parse_case_output(p.stdout, "Debian 12 case")


def run_in_root(names, repeats) -> dict:
    inner = ("make setup > /tmp/stacks-setup.log 2>&1 && .venv/bin/python benchmarks/stacks.py "
             f"--case {' '.join(names)} --repeats {repeats}")
    p = subprocess.run(["bash", str(HERE.parent / "tools" / "debian13.sh"), "--", "bash", "-c",
                        inner], capture_output=True, text=True, cwd=HERE.parent)
    if p.returncode:
        raise CaseFailed(f"Debian 13 case exited {p.returncode}:\n{p.stdout[-2000:]}"
                         f"{p.stderr[-2000:]}")
    return _parse_case_output(p.stdout, "Debian 13 case")


def summarise(rounds: dict, truths: dict) -> dict:
    """Per stack and scenario: the medians over the rounds, the counts and the errors."""
    import numpy as np
    import work_precision as wp
    out = {}
    for stack, results in rounds.items():
        out[stack] = {"versions": results[0]["versions"], "rows": {}}
        for name in results[0]["rows"]:
            rows = [r["rows"][name] for r in results]
            last = rows[-1]
            row = {k: last[k] for k in ("steps", "rejected", "newton_its", "cells", "integrator",
                                        "rtol")}
            row.update({k: statistics.median(r[k] for r in rows) for k in TIMES})
            row["solve_rounds_s"] = [r["solve_s"] for r in rows]
            values = {(n, g): last[f"{n}@{g:g}"] for n, g in wp._wanted()}
            row.update(wp.errors(np.array(last["series"]["strain"]),
                                 np.array(last["series"]["stress"]), values, truths[name]))
            out[stack]["rows"][name] = row
    return out


def table(result: dict) -> str:
    lines = ["| scenario | stack | solve s (median) | setup s | steps | Newton | err_s | "
             "err_a@0.3 | solve 13/12 |", "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    stacks = result["stacks"]
    for name in stacks["debian12"]["rows"]:
        base = stacks["debian12"]["rows"][name]["solve_s"]
        for stack, label in (("debian12", "Debian 12, dolfinx 0.5.2"),
                             ("debian13", "Debian 13, dolfinx 0.9.0")):
            if stack not in stacks:
                continue
            r = stacks[stack]["rows"][name]
            ratio = "" if stack == "debian12" else f"{r['solve_s'] / base:.2f}"
            lines.append(f"| {name} | {label} | {r['solve_s']:.3f} | {r['setup_s']:.3f} | "
                         f"{r['steps']} | {r['newton_its']} | {r['err_s']:.2e} | "
                         f"{r['err_a@0.3']:.2e} | {ratio} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = options(argparse.ArgumentParser(description=__doc__.split("\n")[0]),
                 smoke="this stack only, disorder-limited, 1 round of 1 repeat")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--tables", action="store_true")
    ap.add_argument("--case", nargs="+", metavar="SCENARIO", help=argparse.SUPPRESS)
    args = parse(ap, argv)
    if args.case:
        print(MARK + json.dumps(case(args.case, args.repeats)), flush=True)
        return 0
    if args.tables:
        print(table(read_results(args.results)[KEY]))
        return 0
    import work_precision as wp
    names = ["disorder-limited"] if args.smoke else list(wp.SCENARIOS)
    rounds_n, repeats = (1, 1) if args.smoke else (args.rounds, args.repeats)
    t0 = time.perf_counter()
    truths = {}
    for name in names:
        scn = wp.base_scenario(name)
        n, rtol = (401, 1e-8) if args.smoke else wp.TRUTH
        truths[name] = wp.solve_fv_checked(scn, n, rtol, profile=True)
    rounds = {"debian12": []} if args.smoke else {"debian12": [], "debian13": []}
    for k in range(rounds_n):
        for stack in rounds:
            print(f"round {k + 1}/{rounds_n}: {stack}", flush=True)
            runner_fn = run_here if stack == "debian12" else run_in_root
            rounds[stack].append(runner_fn(names, repeats))
    from fem_gouge import output
    result = {"stacks": summarise(rounds, truths), "rounds": rounds_n, "repeats": repeats,
              "versions": output.versions(),
              "truth": "smoke: FV 401 cells, rtol 1e-8" if args.smoke else
              f"FV {wp.TRUTH[0]} cells, rtol {wp.TRUTH[1]:g}", "smoke": args.smoke,
              "machine": machine(ranks=1), "date": now(),
              "wall_s": time.perf_counter() - t0, "command": " ".join(sys.argv)}
    write_results(result, args.results, key=KEY)
    print(table(result))
    print(f"wrote {args.results}")
    return 0


if __name__ == "__main__":
    sys.exit(run(main))
