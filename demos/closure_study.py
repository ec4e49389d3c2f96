"""What the STZ closure costs in the paper's figures (issue 15 item 3): the four homogeneous
curves (slow and fast, with and without breakage) and both bands, each with the quasi-stationary
closure (the paper's), the transient closure with the paper's Lambda_eq = 2 exp(-1/chi) and with
the exact eq:Lambda_eq.  Prints the Markdown table of docs/model.md and writes the figure
docs/figures/closure.png (stress-strain and a(y=0) with every closure).

    .venv/bin/python demos/closure_study.py            # ~10 min on 2 busy cores
"""
from pathlib import Path

import numpy as np

import fem_gouge
from fem_gouge import runner

CASES = {
    "homogeneous slow": ("homogeneous-slow", {}),
    "homogeneous slow, no breakage": ("homogeneous-slow", {"kappa0": 0.0}),
    "homogeneous fast": ("homogeneous-fast", {}),
    "homogeneous fast, no breakage": ("homogeneous-fast", {"kappa0": 0.0}),
    "disorder-limited band": ("disorder-limited", {}),
    "diffusion-limited band": ("diffusion-limited", {}),
}
CLOSURES = {
    "quasi-stationary": {},
    "transient, approximate": {"closure": "transient"},
    "transient, exact": {"closure": "transient", "Lambda_eq_law": "exact"},
}
QUIET = {"plots": False, "profiles": (), "output_strains": (), "output_every": 0}


def at(series, column, strain):
    if series["strain"][-1] < strain:
        return np.nan
    return float(np.interp(strain, series["strain"], series[column]))


def run(name, options):
    """The series of one run ({column: array}), or (series so far, message) if it stopped."""
    scn = fem_gouge.load(name).with_options(**options, **({} if name.startswith("homog")
                                                            else QUIET))
    try:
        series, _ = runner.simulate(scn)
        return series, ""
    except runner.SolverError as exc:
        return None, str(exc).split(": ", 1)[-1]


def row(case, closure, series, message):
    if series is None:
        return f"| {case} | {closure} | stopped: {message} | | | | | | |"
    band = "a_center" in series
    a = series["a_center" if band else "a"]
    i = int(np.argmax(series["stress"]))
    cells = [f"{series['stress'][i] / 1e6:.2f}", f"{series['strain'][i]:.3f}",
             f"{at(series, 'stress', 0.5) / 1e6:.2f}", f"{at(series, 'stress', 1.0) / 1e6:.2f}",
             f"{np.interp(0.3, series['strain'], a) * 1e6:.2f}",
             f"{np.interp(0.5, series['strain'], a) * 1e6:.2f}",
             f"{at(series, 'band_width', 0.5):.3f}" if band else "-"]
    return f"| {case} | {closure} | " + " | ".join(cells) + " |"


def main():
    results = {}
    lines = ["| run | closure | peak stress (MPa) | at strain | stress at 0.5 (MPa) | at 1 (MPa) "
             "| a(y=0) at 0.3 (um) | at 0.5 (um) | band width at 0.5 (m) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for case, (name, opts) in CASES.items():
        for closure, copts in CLOSURES.items():
            series, message = run(name, {**opts, **copts})
            results[case, closure] = series
            lines.append(row(case, closure, series, message))
            print(lines[-1], flush=True)
    print("\n".join(lines))
    figure(results)


def figure(results):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, len(CASES), figsize=(4 * len(CASES), 6.5), sharex=True)
    styles = dict(zip(CLOSURES, ("-", "--", ":")))
    for j, case in enumerate(CASES):
        for closure in CLOSURES:
            s = results[case, closure]
            if s is None:
                continue
            a = s["a_center"] if "a_center" in s else s["a"]
            axes[0, j].plot(s["strain"], s["stress"] / 1e6, styles[closure], label=closure)
            axes[1, j].semilogy(s["strain"], a * 1e6, styles[closure], label=closure)
        axes[0, j].set_title(case, fontsize=9)
        axes[1, j].set_xlabel("strain")
    axes[0, 0].set_ylabel("stress (MPa)")
    axes[1, 0].set_ylabel("a(y=0) (um)")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    out = Path(__file__).resolve().parents[1] / "docs" / "figures" / "closure.png"
    fig.savefig(out, dpi=90)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
