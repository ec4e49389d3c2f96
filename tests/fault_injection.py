"""Run `fem-gouge ARGS` with a fault planted in one rank, for tests/test_hostile.py:

    python tests/fault_injection.py RANK STEP KIND -- run disorder-limited --out DIR

RANK is the MPI rank the fault is planted on (0 in a serial run; -1: every rank); STEP counts
accepted time steps of this process (a resumed run counts from 1 again).  KIND:

  raise       BandProblem.accept raises a RuntimeError at accepted step STEP (a bug on one rank
              mid-run)
  exit        that rank calls os._exit(7) there (a rank that dies)
  kill        that rank sends itself SIGKILL at accepted step STEP (no chance to clean up)
  pause:PATH  at accepted step STEP that rank creates PATH.paused<rank> and waits until PATH.go
              exists or a signal was received (at most 60 s): a run caught holding its lock
  none        no fault (the run as fem-gouge would do it, with the exit code file below)
  SIG@PHASE   that rank sends SIG (SIGINT or SIGTERM; SIGINT*2: twice, a double Ctrl-C) to its
              own process when PHASE begins:
                startup   runner.build_problem (the mesh and the forms are being built)
                steps     accepted step STEP
                summary   output.write_json (the summary of a finished run is being written)
                plots     plots.plot_run
                publish   output.Claim.publish (the staging directory becomes DIR)

With FAULT_CODES=DIR in the environment, each rank writes the exit code it leaves with to
DIR/rank<r> (os._exit and SIGKILL leave none)."""
import os
import signal
import sys
import time

from fem_gouge import cli, output, runner, stepping

rank_wanted, step_wanted, kind = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
args = sys.argv[sys.argv.index("--") + 1:]
# the rank of this process without importing MPI (a serial run never loads it)
my_rank = int(os.environ.get("OMPI_COMM_WORLD_RANK", os.environ.get("PMI_RANK", "0")))
armed = rank_wanted in (-1, my_rank)


def send_signal(spec: str):
    name, _, times = spec.partition("*")
    for _ in range(int(times or 1)):
        os.kill(os.getpid(), getattr(signal, name))


def pause(path: str):
    from fem_gouge import signals
    open(f"{path}.paused{my_rank}", "w").close()
    t0 = time.monotonic()
    while not os.path.exists(f"{path}.go") and signals.STOP.signum is None \
            and time.monotonic() - t0 < 60:
        time.sleep(0.02)


def at_step(action):
    """Call action() at the STEP-th accepted step of any problem (the stepper's callback)."""
    run = stepping.AdaptiveStepper.run
    count = {"n": 0}

    def run_with_fault(self, t_end, milestones=(), on_step=None):
        def counted(info):
            count["n"] += 1
            if count["n"] == step_wanted:
                action()
            if on_step is not None:
                on_step(info)
        return run(self, t_end, milestones=milestones, on_step=counted)

    stepping.AdaptiveStepper.run = run_with_fault


def before(owner, name, action):
    """Call action() once, when owner.name is first called."""
    original = getattr(owner, name)
    done = {"n": 0}

    def wrapped(*a, **kw):
        if not done["n"]:
            done["n"] = 1
            action()
        return original(*a, **kw)

    setattr(owner, name, wrapped)


if kind in ("raise", "exit"):
    # on every rank alike: importing dolfinx makes collective calls (PETSc's start-up)
    from fem_gouge import band
if armed and kind in ("raise", "exit"):
    accept = band.BandProblem.accept
    calls = {"n": 0}

    def faulty_accept(self, dt):
        calls["n"] += 1
        if calls["n"] == step_wanted:
            if kind == "exit":
                os._exit(7)
            raise RuntimeError(f"planted fault on rank {my_rank} at step {step_wanted}")
        return accept(self, dt)

    band.BandProblem.accept = faulty_accept
elif armed and kind == "kill":
    at_step(lambda: os.kill(os.getpid(), signal.SIGKILL))
elif armed and kind.startswith("pause:"):
    at_step(lambda: pause(kind.partition(":")[2]))
elif armed and "@" in kind:
    sig, phase = kind.split("@")
    act = lambda: send_signal(sig)  # noqa: E731
    if phase == "startup":
        before(runner, "build_problem", act)
    elif phase == "steps":
        at_step(act)
    elif phase == "summary":
        before(output, "write_json", act)
    elif phase == "plots":
        from fem_gouge import plots
        before(plots, "plot_run", act)
    elif phase == "publish":
        before(output.Claim, "publish", act)
    else:
        sys.exit(f"fault_injection: unknown phase {phase!r}")
elif kind != "none" and not (kind in ("raise", "exit", "kill") or kind.startswith("pause:")
                             or "@" in kind):
    sys.exit(f"fault_injection: unknown kind {kind!r}")

code = cli.main(args)
if os.environ.get("FAULT_CODES"):
    with open(os.path.join(os.environ["FAULT_CODES"], f"rank{my_rank}"), "w") as f:
        f.write(f"{code}\n")
sys.exit(code)
