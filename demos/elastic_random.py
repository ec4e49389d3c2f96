"""Elastic 2-D layer (issue 16), scene (b): a random initial chi (scenario elastic-random: the
diffusion-limited gouge of Sec. IX B with breakage, its sech amplitude modulated along x by a
random field of correlation length 0.5 L on a layer W = 4 L with traction-free ends): how many
bands form, where they are against the maxima of the initial chi, and where comminution ends up.

Bands: the flowing zones on the mid-plane y = 0 (fem_gouge.observables.flowing_zones): maximal
runs of mid-plane nodes, in x order, with gdot_pl > --threshold x gdot (default 1: faster than
the imposed mean rate), in every stored step; a band is placed by its peak (the x of its
largest gdot_pl) and set against the nearest local maximum of the initial chi on y = 0.
Comminution: the minimum of a (where), and the share of the layer's area where a dropped by
more than each --drop fraction of a0 (vertex rule, fem_gouge.observables.area_fraction), at
each of the scenario's output strains.

Writes into results/demos/elastic_random/ (run/: the run's files, fields.xdmf for ParaView)
    bands.csv              time, strain, band count, each band's start:end:peak (m)
    scene_b.json           the numbers printed
    elastic_random.png     the initial chi on y = 0 (its maxima marked) above the maps of a and
                           log10 gdot_pl at the end
    bands.png              band count and band peaks against strain
    run/layer_strain_<e>.png   pyvista renders of a, |tau| and log10 gdot_pl

    mpirun -n 2 .venv/bin/python demos/elastic_random.py            # the scenario's mesh
    mpirun -n 2 .venv/bin/python demos/elastic_random.py --coarse   # h_min 0.05, h_max 0.2
"""
import argparse
import json
from pathlib import Path

import numpy as np
from mpi4py import MPI

import fem_gouge
from fem_gouge import observables, render
from elastic_layer import FIELDS

COARSE = dict(h_min=0.05, h_max=0.2)        # --coarse


def nearest(x, targets) -> tuple:
    """(target, x - target) of the target nearest to x."""
    k = int(np.argmin(np.abs(np.asarray(targets) - x)))
    return float(targets[k]), float(x - targets[k])


def analyse(xdmf, scn, threshold: float, drops) -> dict:
    """Band counts and positions of every stored step, comminution at the output strains."""
    points, cells, steps = render.read_fields(xdmf, ("chi", "a", "gdot_pl"))
    triangles = cells[0].data
    on = observables.midplane(points)
    x = points[on, 0]
    g, a0 = scn.loading.gdot, scn.params.a0
    chi0 = steps[0][1]["chi"][on]
    maxima = observables.local_maxima(x, chi0)
    chi_at = {float(m): float(chi0[np.argmin(np.abs(x - m))]) for m in maxima}
    timeline = [(t, observables.flowing_zones(x, f["gdot_pl"][on], threshold * g))
                for t, f in steps]
    times = np.array([t for t, _ in steps])
    first = next((k for k, (_, z) in enumerate(timeline) if len(z)), None)

    def placed(zones):
        return [dict(zip(("start", "end", "peak", "nearest_chi_max", "offset"),
                         (*z, *nearest(z[2], maxima)))) for z in zones]
    at_strains = []
    for strain in scn.output.output_strains:
        k = int(np.argmin(np.abs(times * g - strain)))
        t, f = steps[k]
        i = int(np.argmin(f["a"]))
        at_strains.append(dict(
            strain=t * g, bands=placed(timeline[k][1]),
            a_min=float(f["a"][i]), a_min_at=[float(points[i, 0]), float(points[i, 1])],
            drop_fraction={f"{d:g}": observables.area_fraction(points, triangles,
                                                               f["a"] < (1 - d) * a0)
                           for d in drops}))
    return dict(threshold=threshold * g, chi0_maxima=chi_at,
                most=max(len(z) for _, z in timeline),
                nucleation=None if first is None else dict(strain=timeline[first][0] * g,
                                                           bands=placed(timeline[first][1])),
                at_strains=at_strains,
                timeline=[(t, t * g, z) for t, z in timeline],
                fields=(points, triangles, on, chi0, steps[-1]))


def report(res):
    yield ("initial chi on y = 0: maxima at x = "
           + ", ".join(f"{m:.2f} ({c:.4f})" for m, c in res["chi0_maxima"].items()))
    nuc = res["nucleation"]
    if nuc is None:
        yield f"no band (gdot_pl > {res['threshold']:g}/s on y = 0) in any stored step"
        return
    yield (f"bands (gdot_pl > {res['threshold']:g}/s on y = 0) first at strain "
           f"{nuc['strain']:.4f}: {len(nuc['bands'])}, peaks at "
           + ", ".join(f"{b['peak']:.2f} ({b['offset']:+.2f} from {b['nearest_chi_max']:.2f})"
                       for b in nuc["bands"]) + f"; at most {res['most']} at once")
    for s in res["at_strains"]:
        bands = ", ".join(f"[{b['start']:.2f}, {b['end']:.2f}] peak {b['peak']:.2f}"
                          for b in s["bands"])
        drops = ", ".join(f"{float(d) * 100:g} %: {v:.3f}" for d, v in s["drop_fraction"].items())
        yield (f"strain {s['strain']:.3f}: {len(s['bands'])} band(s) {bands}; a min "
               f"{s['a_min'] * 1e6:.2f} um at ({s['a_min_at'][0]:.2f}, {s['a_min_at'][1]:.2f}); "
               f"area where a dropped by more than {drops}")


def figures(res, gdot, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.tri as mtri
    points, triangles, on, chi0, (t_end, end) = res["fields"]
    tri = mtri.Triangulation(points[:, 0], points[:, 1], triangles)
    order = np.argsort(points[on, 0])
    fig, axes = plt.subplots(3, 1, figsize=(10, 8.5), sharex=True, layout="constrained",
                             gridspec_kw=dict(height_ratios=(1, 1.4, 1.4)))
    ax = axes[0]
    ax.plot(points[on, 0][order], chi0[order], "k-")
    maxima = list(res["chi0_maxima"])
    ax.plot(maxima, list(res["chi0_maxima"].values()), "rv", label="maxima")
    if res["nucleation"]:
        for b in res["nucleation"]["bands"]:
            ax.axvline(b["peak"], color="tab:blue", lw=0.8, ls="--")
    ax.set(ylabel="chi(x, 0, 0)", title="initial chi on y = 0 (dashed: band peaks when bands "
           "first appear)")
    ax.legend(loc="upper right")
    panels = ((end["a"] * 1e6, "a (um)"),
              (np.log10(np.maximum(end["gdot_pl"], render.LOG_FIELDS["gdot_pl"])),
               "log10 gdot_pl (1/s)"))
    for ax, (values, label) in zip(axes[1:], panels):
        pc = ax.tripcolor(tri, values, shading="gouraud", cmap="viridis")
        fig.colorbar(pc, ax=ax, label=label, pad=0.01)
        ax.set(ylabel="y (m)", title=f"{label} at strain {t_end * gdot:.3g}")
    fig.colorbar(pc, ax=axes[0], pad=0.01).ax.set_visible(False)   # the same x extent
    axes[-1].set(xlabel="x (m)")
    fig.savefig(out / "elastic_random.png", dpi=120)
    plt.close(fig)

    fig, (ax_n, ax_x) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    strains = [e for _, e, _ in res["timeline"]]
    ax_n.step(strains, [len(z) for _, _, z in res["timeline"]], where="mid")
    ax_n.set(ylabel="bands on y = 0", title=f"gdot_pl > {res['threshold']:g}/s")
    for _, e, zones in res["timeline"]:
        for start, stop, peak in zones:
            ax_x.plot([e, e], [start, stop], color="tab:blue", lw=3, alpha=0.4)
            ax_x.plot(e, peak, "k.")
    for m in maxima:
        ax_x.axhline(m, color="r", lw=0.6, ls=":")
    ax_x.set(xlabel="strain", ylabel="x (m)",
             title="bands: extent (bars), peak (dots); dotted: initial chi maxima")
    if res["nucleation"]:
        ax_x.set_xlim(res["nucleation"]["strain"] - 0.02, strains[-1] + 0.01)
    fig.tight_layout()
    fig.savefig(out / "bands.png", dpi=120)
    plt.close(fig)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--coarse", action="store_true", help="h_min = 0.05, h_max = 0.2")
    parser.add_argument("--threshold", type=float, default=1.0,
                        help="a band: gdot_pl above this multiple of gdot (default 1)")
    parser.add_argument("--drop", type=float, nargs="+", default=[0.5, 0.9],
                        help="comminution: area shares where a < (1 - drop) a0")
    parser.add_argument("--out", default="results/demos/elastic_random")
    args = parser.parse_args()
    if not args.threshold > 0 or not all(0 < d < 1 for d in args.drop):
        parser.error("--threshold must be > 0 and each --drop in (0, 1)")
    out = Path(args.out)
    rank0 = MPI.COMM_WORLD.rank == 0
    scn = fem_gouge.load("elastic-random")
    if args.coarse:
        scn = scn.with_options(**COARSE)
    fem_gouge.run(scn, out=out / "run", force=True, quiet=not rank0)
    if not rank0:
        return
    res = analyse(out / "run" / "fields.xdmf", scn, args.threshold, args.drop)
    for line in report(res):
        print(line)
    with open(out / "bands.csv", "w") as f:
        f.write("time,strain,bands,zones\n")
        f.writelines(f"{t:.9g},{e:.9g},{len(z)},"
                     + ";".join(f"{s:.4g}:{x1:.4g}:{p:.4g}" for s, x1, p in z) + "\n"
                     for t, e, z in res["timeline"])
    keep = {k: v for k, v in res.items() if k not in ("fields", "timeline")}
    (out / "scene_b.json").write_text(json.dumps(keep, indent=1, default=float))
    figures(res, scn.loading.gdot, out)
    print(f"wrote {out / 'elastic_random.png'}, {out / 'bands.png'}")
    for path in render.render_strains(out / "run" / "fields.xdmf", scn.output.output_strains,
                                      scn.loading.gdot, out / "run", fields=FIELDS,
                                      window_size=(1500, 500)):
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
