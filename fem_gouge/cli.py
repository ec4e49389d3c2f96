"""The `fem-gouge` command: argument parsing and exit codes; the work is in fem_gouge.runner.

Exit codes: 0 done, 2 bad input (one line naming the problem, nothing written), 3 the solver
could not go on, 130 / 143 stopped by SIGINT / SIGTERM (what was kept is said), 1 an internal
error (a traceback: a bug).  Under mpirun every rank leaves with the same code
(fem_gouge.parallel.leave).
"""
from __future__ import annotations

import argparse
import sys
import traceback
from pathlib import Path

# only what signal handling and error exits need is imported before the handlers are in place
from . import parallel, signals

EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2
EXIT_SOLVER = 3


def _parse_sets(items) -> dict:
    from .scenario import parse_overrides
    return parse_overrides(items)


def cmd_list(args):
    from . import scenario as scenario_mod
    for name in scenario_mod.builtin_names():
        scn = scenario_mod.load(name)
        print(f"{name:20s} {scn.kind:13s} {scn.description}")


def cmd_show(args):
    from . import scenario as scenario_mod
    from .params import describe
    scn = scenario_mod.load(args.scenario).with_options(**_parse_sets(args.set))
    print(f"{scn.name} ({scn.kind}): {scn.description}")
    for group in scenario_mod.GROUPS:
        print(f"[{group}]")
        for d in describe(getattr(scn, group)):
            eq = f"  ({d['eq']})" if d["eq"] not in ("", "-") else ""
            unit = "" if d["unit"] in ("", "-", "1") else f" {d['unit']}"
            print(f"  {d['name']:18s} = {d['value']!r}{unit}   {d['doc']}{eq}")


def _run_arguments(args):
    """(scenario, overrides, out) of `fem-gouge run` (on rank 0: see cmd_run)."""
    from . import scenario as scenario_mod
    scn = scenario_mod.load(args.scenario)
    overrides = _parse_sets(args.set)
    if args.profiles:
        overrides["profiles"] = scenario_mod.parse_value("profiles", args.profiles)
    if args.checkpoint_every is not None:
        overrides["checkpoint_every"] = args.checkpoint_every
    if args.plots:
        overrides["plots"] = True
    out = _out_path(args.out, Path("results") / scn.name)
    return scn, overrides, out


def _out_path(text, default: Path) -> Path:
    """The --out directory (default when not given; an empty --out '' is refused, not read as
    "not given")."""
    from .params import ParameterError
    if text is None:
        return default
    if not text.strip():
        raise ParameterError(f"--out {text!r}: an empty path; give the output directory")
    return Path(text)


def cmd_run(args):
    from .runner import run
    scn, overrides, out = parallel.agree(parallel.world(), _run_arguments, args)
    result = run(scn, out=out, overrides=overrides, force=args.force, quiet=args.quiet)
    if not args.quiet and _rank() == 0:
        print(f"{scn.name}: {result.summary['solver']['steps']} steps in "
              f"{result.summary['solver']['wall_time_s']:.1f} s; output in {out}/")


def cmd_plot(args):
    from .runner import plot
    paths = parallel.agree(parallel.world(), plot, args.directory)   # drawn by rank 0
    if _rank() == 0:
        for path in paths:
            print(path)
    if signals.STOP.signum is not None:      # a signal while drawing: the figures are whole
        return signals.STOP.exit_code


def cmd_resume(args):
    from .runner import resume
    result = resume(args.directory, quiet=args.quiet)
    if not args.quiet and _rank() == 0:
        print(f"{result.scenario.name}: resumed and finished; output in {result.out}/")


def cmd_sweep(args):
    from .params import ParameterError
    from .sweep import sweep
    kappa0s = {"both": (0.1, 0.0), "with": (0.1,), "without": (0.0,)}[args.breakage]
    floats = lambda text: tuple(float(x) for x in text.split(",") if x.strip())  # noqa: E731
    try:
        chibars, gdots = floats(args.chibar), floats(args.gdot)
    except ValueError:
        raise ParameterError("--chibar and --gdot take comma-separated numbers") from None
    out = _out_path(args.out, Path("results") / "sweep")
    if parallel.world().size > 1:
        raise parallel.mark_collective(ParameterError(
            "sweep runs its cases in processes of its own (--jobs); start it without mpirun"))
    sweep(args.base, chibars, gdots, kappa0s, out=out, overrides=_parse_sets(args.set),
          chip_ratio=args.chip_ratio, jobs=args.jobs, force=args.force, verbose=args.verbose,
          log=(lambda *a: None) if args.quiet else print)
    if not args.quiet:
        print(f"sweep: table {out / 'sweep.csv'}, map {out / 'regime_map.png'}")


def _pairs(items, option: str, parse) -> dict:
    """{name: parse(text)} from repeated NAME=VALUE items of `option`."""
    from .params import ParameterError
    out = {}
    for item in items or ():
        name, sep, text = item.partition("=")
        if not sep or not name.strip():
            raise ParameterError(f"{option} {item!r}: expected NAME=VALUE")
        try:
            out[name.strip()] = parse(text.strip())
        except ValueError:
            raise ParameterError(f"{option} {item!r}: cannot read {text.strip()!r}") from None
    return out


def _interval(text: str) -> tuple:
    lo, sep, hi = text.partition(":")
    if not sep:
        raise ValueError(text)
    return float(lo), float(hi)


def cmd_fit(args):
    from . import calibrate, scenario as scenario_mod
    from .params import ParameterError
    if parallel.world().size > 1:
        raise parallel.mark_collective(ParameterError(
            "fit runs the model serially, one run per evaluation; start it without mpirun"))
    data = calibrate.load_data(args.data)
    scn = scenario_mod.load(args.scenario).with_options(**_parse_sets(args.set))
    out = _out_path(args.out, Path("results") / f"fit-{Path(args.data).stem}")
    names = [n.strip() for n in (args.free or "").split(",") if n.strip()]
    weights = _pairs(args.weight, "--weight", float)
    sigmas = _pairs(args.sigma, "--sigma", float)
    log = (lambda *a: None) if args.quiet else (lambda text: print(text, flush=True))
    bounds = _pairs(args.bounds, "--bounds", _interval)
    claim = calibrate.claim(out, args.force, data)      # refused before the work, not after
    with claim.publishing():
        result = calibrate.fit(scn, data, names, bounds=bounds, weights=weights, sigmas=sigmas,
                               max_rel_error=args.max_rel_error, log=log)
        if args.mcmc:
            calibrate.sample_posterior(scn, data, result, weights, sigmas, walkers=args.walkers,
                                       steps=args.steps, burn=args.burn, seed=args.seed, log=log)
        out = calibrate.write(claim, scn, data, result)
    if not args.quiet:
        print(result.table())
        print(f"fit: {result.evaluations} model runs in {result.wall_s:.1f} s; report in {out}/")
    if result.not_identifiable:
        raise calibrate.FitError("; ".join(result.not_identifiable) + f" (the report is in {out}/)")


def cmd_sensitivity(args):
    from .params import ParameterError
    from .sensitivity import DEFAULT_N, study
    if parallel.world().size > 1:
        raise parallel.mark_collective(ParameterError(
            "sensitivity runs its cases in processes of its own (--jobs); start it without "
            "mpirun"))
    out = _out_path(args.out, Path("results") / "sensitivity" / Path(args.scenario).stem)
    study(args.scenario, out=out, n=DEFAULT_N if args.n is None else args.n, ranges_file=args.ranges,
          overrides=_parse_sets(args.set), jobs=args.jobs, seed=args.seed, force=args.force,
          log=(lambda *a: None) if args.quiet else print)
    if not args.quiet:
        print(f"sensitivity: indices {out / 'indices.csv'}, heat map {out / 'heatmap.png'}")


def _rank() -> int:
    return parallel.world().rank


def _exit(exc: BaseException) -> int:
    """The exit code of exc, with its one-line message printed so that no rank is stranded."""
    from .params import ParameterError
    from .runner import RunInterrupted, SolverError
    kept = getattr(exc, "kept", None)
    resumable = f"; the last checkpoint is kept: fem-gouge resume {kept}" if kept else ""
    if isinstance(exc, ParameterError):
        code, text = EXIT_BAD_INPUT, f"fem-gouge: error: {exc}{resumable}"
    elif isinstance(exc, SolverError):
        code, text = EXIT_SOLVER, f"fem-gouge: solver error: {exc}{resumable}"
    elif isinstance(exc, RunInterrupted):
        code = signals.exit_code(exc.signum or signals.STOP.signum)
        text = f"fem-gouge: {exc}"
    elif isinstance(exc, KeyboardInterrupt):
        code = signals.STOP.exit_code
        text = ("fem-gouge: stopped at once (second signal)"
                + (resumable or "; no output was kept"))
    else:
        code = EXIT_INTERNAL
        text = ("fem-gouge: internal error (please report it with this message):\n"
                + "".join(traceback.format_exception(exc)).rstrip() + resumable)
    return parallel.leave(code, text, parallel.is_collective(exc))


class _Parser(argparse.ArgumentParser):
    """argparse whose errors are one line like every other bad input, `fem-gouge: error: ...`
    with exit code 2 (printed once under mpirun: every rank parses the same arguments)."""

    def error(self, message):
        where = self.prog.removeprefix("fem-gouge").strip()
        if parallel.launcher_rank() == 0:
            print(f"fem-gouge: error: {where + ': ' if where else ''}{message} "
                  f"(see `{self.prog} --help`)", file=sys.stderr, flush=True)
        sys.exit(EXIT_BAD_INPUT)


def main(argv=None) -> int:
    parser = _Parser(prog="fem-gouge", description=__doc__.split(":")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="list the built-in scenarios").set_defaults(func=cmd_list)
    p_show = sub.add_parser("show", help="print a scenario's resolved options with units")
    p_show.add_argument("scenario", help="built-in name or a .toml file")
    p_show.add_argument("--set", action="append", metavar="NAME=VALUE")
    p_show.set_defaults(func=cmd_show)
    p_run = sub.add_parser("run", help="run a scenario")
    p_run.add_argument("scenario", help="built-in name or a .toml file")
    p_run.add_argument("--set", action="append", metavar="NAME=VALUE",
                       help="change an option (see `fem-gouge show SCENARIO`)")
    p_run.add_argument("--profiles", metavar="STRAINS",
                       help="write profiles/strain_<value>.csv at these strains, e.g. 0.2,0.3,0.4")
    p_run.add_argument("--out", help="output directory (default results/<scenario>)")
    p_run.add_argument("--force", action="store_true", help="replace an existing output directory")
    p_run.add_argument("--quiet", action="store_true", help="no progress output")
    p_run.add_argument("--plots", action="store_true",
                       help="draw the PNG figures at the end (same as --set plots=true)")
    p_run.add_argument("--checkpoint-every", type=int, metavar="N",
                       help="write a checkpoint every N steps (one is always written on Ctrl-C)")
    p_run.set_defaults(func=cmd_run)
    p_sweep = sub.add_parser("sweep", help="regime map: band runs over chibar x gdot, classified")
    p_sweep.add_argument("--base", default="disorder-limited", help="band scenario to vary")
    p_sweep.add_argument("--chibar", default="0.045,0.055,0.065,0.075",
                         help="initial compactivities, comma-separated")
    p_sweep.add_argument("--gdot", default="0.01,0.1,1,10", help="strain rates (1/s), comma-separated")
    p_sweep.add_argument("--breakage", choices=("both", "with", "without"), default="both")
    p_sweep.add_argument("--chip-ratio", type=float, default=0.125,
                         help="chip = ratio x chibar (the paper's 1/8)")
    p_sweep.add_argument("--jobs", type=int, default=2, help="parallel processes")
    p_sweep.add_argument("--set", action="append", metavar="NAME=VALUE")
    p_sweep.add_argument("--out", help="output directory (default results/sweep)")
    p_sweep.add_argument("--force", action="store_true")
    p_sweep.add_argument("--quiet", action="store_true")
    p_sweep.set_defaults(func=cmd_sweep)
    p_plot = sub.add_parser("plot", help="draw the PNG figures of a run from its output directory")
    p_plot.add_argument("directory", help="the run's output directory")
    p_plot.set_defaults(func=cmd_plot)
    p_fit = sub.add_parser("fit", help="fit parameters to a measured stress-strain curve "
                           "(docs/calibration.md)")
    p_fit.add_argument("data", help="CSV file: strain, stress [, stress_sigma, grain_size, "
                       "grain_size_sigma, volume_strain, volume_strain_sigma]")
    p_fit.add_argument("--scenario", required=True, help="built-in name or a .toml file")
    p_fit.add_argument("--free", required=True, metavar="NAMES",
                       help="the parameters to fit, comma-separated, e.g. kappa0,c0")
    p_fit.add_argument("--set", action="append", metavar="NAME=VALUE",
                       help="change an option; a free parameter's value is its start")
    p_fit.add_argument("--bounds", action="append", metavar="NAME=LO:HI",
                       help="narrow a free parameter's range (default: its allowed range)")
    p_fit.add_argument("--weight", action="append", metavar="OBSERVABLE=W",
                       help="multiply an observable's residuals by W (default 1)")
    p_fit.add_argument("--sigma", action="append", metavar="OBSERVABLE=S",
                       help="one uncertainty for every point of an observable without a "
                            "<observable>_sigma column")
    p_fit.add_argument("--max-rel-error", type=float, default=1.0, metavar="X",
                       help="a parameter combination determined to worse than X (relative) is "
                            "reported as not identifiable (exit code 2; default 1 = 100%%)")
    p_fit.add_argument("--mcmc", action="store_true",
                       help="also sample the posterior (emcee) and draw corner.png")
    p_fit.add_argument("--walkers", type=int, default=0, help="emcee walkers (default 2m+2, >= 8)")
    p_fit.add_argument("--steps", type=int, default=200, help="emcee steps per walker")
    p_fit.add_argument("--burn", type=int, default=50, help="steps dropped from each walker")
    p_fit.add_argument("--seed", type=int, default=0, help="emcee's random seed")
    p_fit.add_argument("--out", help="output directory (default results/fit-<data file name>)")
    p_fit.add_argument("--force", action="store_true", help="replace an existing output directory")
    p_fit.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p_fit.set_defaults(func=cmd_fit)
    p_sens = sub.add_parser("sensitivity", help="Sobol' indices of a band scenario's observables "
                            "over parameter ranges (SALib; docs/sensitivity.md)")
    p_sens.add_argument("scenario", nargs="?", default="disorder-limited",
                        help="band scenario: built-in name or a .toml file")
    p_sens.add_argument("--n", type=int, default=None,
                        help="base points N, a power of 2: N x (D + 2) runs for D parameters "
                             "(default 64)")
    p_sens.add_argument("--ranges", metavar="FILE",
                        help="TOML file with a table [ranges] name = [lower, upper] (default: "
                             "docs/sensitivity.md)")
    p_sens.add_argument("--jobs", type=int, default=2, help="parallel processes")
    p_sens.add_argument("--seed", type=int, default=0, help="seed of the scrambled Sobol' "
                        "sequence and of the bootstrap")
    p_sens.add_argument("--set", action="append", metavar="NAME=VALUE")
    p_sens.add_argument("--out", help="output directory (default results/sensitivity/<scenario>)")
    p_sens.add_argument("--force", action="store_true")
    p_sens.add_argument("--quiet", action="store_true")
    p_sens.set_defaults(func=cmd_sensitivity)
    p_resume = sub.add_parser("resume", help="continue an interrupted run from its checkpoint")
    p_resume.add_argument("directory", help="the run's output directory")
    p_resume.add_argument("--quiet", action="store_true", help="no progress output")
    p_resume.set_defaults(func=cmd_resume)
    for p in (p_run, p_sweep, p_fit, p_sens, p_resume):
        p.add_argument("--verbose", action="store_true",
                       help="show the log lines of FFCx's just-in-time compilation")
    args = parser.parse_args(argv)
    from .logs import quiet_jit_logs
    quiet_jit_logs(verbose=getattr(args, "verbose", False))
    with signals.STOP.handled():
        try:
            parallel.prepare_error_handling()
            code = args.func(args)     # None: done
        except SystemExit:             # argparse's exit, also from inside agree()
            raise
        except BaseException as exc:
            return _exit(exc)
    return code or 0


if __name__ == "__main__":
    sys.exit(main())
