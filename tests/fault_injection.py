"""Run `fem-gouge ARGS` with a fault planted in one rank, for tests/test_hostile.py:

    python tests/fault_injection.py RANK STEP KIND -- run disorder-limited --out DIR

KIND 'raise': BandProblem.accept raises a RuntimeError on rank RANK at accepted step STEP (a bug
on one rank mid-run); 'exit': that rank calls os._exit(7) (a rank that dies)."""
import os
import sys

from fem_gouge import band, cli

rank, step, kind = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
args = sys.argv[sys.argv.index("--") + 1:]
accept = band.BandProblem.accept
calls = {"n": 0}


def faulty_accept(self, dt):
    calls["n"] += 1
    if self.comm.rank == rank and calls["n"] == step:
        if kind == "exit":
            os._exit(7)
        raise RuntimeError(f"planted fault on rank {rank} at step {step}")
    return accept(self, dt)


band.BandProblem.accept = faulty_accept
sys.exit(cli.main(args))
