"""Elastic 2-D layer (issue 16), scene (a): a weak spot in a periodic layer 8 L long, computed
as its mirror half [0, 4 L] with traction-free ends and the spot at x = 0 (scenario
elastic-weak-spot, docs/layer.md), and the same initial state on the thin layer (kind 'layer':
one uniform stress driven by the domain mean of gdot_pl).  In the elastic layer the band
nucleates at the spot and its tip runs along x, loading the gouge ahead of it; on the thin
layer nothing can load a neighbour.

The tip: how far from the spot the mid-plane y = 0 flows faster than the imposed rate gdot
(fem_gouge.widths.level_set_reach; the elastic run's series column tip, at every step; for the
thin layer from its fields stored every output_every steps).

Writes into results/demos/elastic_layer/ (elastic/ and thin/: each run's files, fields.xdmf
with chi, a, gdot_pl, plastic_strain, Lambda, |tau| and the stress vector tau for ParaView)
    tip.csv            time, strain, tip position of both runs
    tip_position.png   tip position against time (and its speed)
    elastic/layer_strain_<e>.png   pyvista renders of a, |tau| and log10 gdot_pl

    mpirun -n 2 .venv/bin/python demos/elastic_layer.py            # the scenario's mesh
    mpirun -n 2 .venv/bin/python demos/elastic_layer.py --coarse   # h_min 0.1, h_max 0.4
    .venv/bin/python demos/elastic_layer.py --coarse --W 1         # a short layer, ~1 min
"""
import argparse
import dataclasses
from pathlib import Path

import numpy as np
from mpi4py import MPI

import fem_gouge
from fem_gouge import layer, observables, render
from fem_gouge.widths import level_set_reach

FIELDS = ("a", "tau_norm", "gdot_pl")
COARSE = dict(h_min=0.1, h_max=0.4)         # --coarse: the mesh study's coarsest


def tip_positions(xdmf, x_c: float, threshold: float) -> np.ndarray:
    """(time, tip) of every step stored in xdmf: level_set_reach of gdot_pl along y = 0 from
    x_c (what the elastic kind's series column tip measures at every step)."""
    points, _, steps = render.read_fields(xdmf, ("gdot_pl",))
    on = np.flatnonzero(observables.midplane(points))
    on = on[np.argsort(points[on, 0], kind="stable")]
    return np.array([(t, level_set_reach(points[on, 0], fields["gdot_pl"][on], threshold, x_c))
                     for t, fields in steps])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--coarse", action="store_true", help="h_min = 0.1, h_max = 0.4")
    parser.add_argument("--W", type=float, help="a shorter layer (m), e.g. 2 for a quick look")
    parser.add_argument("--out", default="results/demos/elastic_layer")
    args = parser.parse_args()
    out = Path(args.out)
    rank0 = MPI.COMM_WORLD.rank == 0
    scn = fem_gouge.load("elastic-weak-spot")
    if args.coarse:
        scn = scn.with_options(**COARSE)
    if args.W:
        scn = scn.with_options(W=args.W)
    thin = dataclasses.replace(scn, name="elastic-weak-spot-thin", kind="layer")
    results = {}
    for key, s in (("elastic", scn), ("thin", thin)):
        results[key] = fem_gouge.run(s, out=out / key, force=True, quiet=not rank0)
    if not rank0:
        return
    g = scn.loading.gdot
    series = results["elastic"].series
    tips = {"elastic": np.column_stack([series["time"], series["tip"]]),
            "thin": tip_positions(out / "thin" / "fields.xdmf",
                                  layer.center(scn.initial, scn.mesh.W), g)}
    rows = []
    for k, tip in tips.items():
        rows += [(k, t, t * g, x) for t, x in tip]
    with open(out / "tip.csv", "w") as f:
        f.write("run,time,strain,tip\n")
        f.writelines(f"{k},{t:.9g},{e:.9g},{x:.9g}\n" for k, t, e, x in rows)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax, ax_v) = plt.subplots(1, 2, figsize=(10, 4))
    for k, tip in tips.items():
        ax.plot(tip[:, 0], tip[:, 1], label=k)
        moving = np.gradient(tip[:, 1], tip[:, 0]) if len(tip) > 2 else np.zeros(len(tip))
        ax_v.plot(tip[:, 0], moving, label=k)
    ax.set(xlabel="time (s)", ylabel="tip: distance from the spot (m)",
           title=f"gdot_pl > {g:g}/s on y = 0")
    ax_v.set(xlabel="time (s)", ylabel="tip speed (m/s)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "tip_position.png", dpi=120)
    for k, tip in tips.items():
        moved = tip[tip[:, 1] > 0]
        first = f"first at strain {moved[0, 0] * g:.4f}" if len(moved) else "never"
        print(f"{k}: tip {tip[-1, 1]:.3f} m at strain {tip[-1, 0] * g:.3f} ({first}); "
              f"peak stress {results[k].series['stress'].max() / 1e6:.2f} MPa")
    for path in render.render_strains(out / "elastic" / "fields.xdmf",
                                      scn.output.output_strains, g, out / "elastic",
                                      fields=FIELDS, window_size=(1500, 500)):
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
