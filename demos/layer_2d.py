"""2-D gouge layer (issue 5): the disorder-limited band of Sec. IX A on the layer
[0, W] x [-L, L], its sech amplitude modulated along x by 1 + 0.5 cos(2 pi (x - W/2) / W): the
band nucleates on the mid-line x = W/2 (where the series are taken) and spreads along x, under a
uniform stress driven by the domain mean of gdot_pl (the thin-layer assumption).

Writes into results/demos/layer_2d/
    series.csv, summary.json      the 1-D band's columns, point values along x = W/2
    fields.xdmf (+ .h5)           chi, a, gdot_pl, plastic_strain, Lambda (ParaView, meshio)
    profiles/strain_<e>.csv       y-profiles along x = W/2
    stress_strain.png, ...        the run's matplotlib plots
    layer_strain_<e>.png          pyvista renders of a and log10 gdot_pl over the layer

    mpirun -n 2 .venv/bin/python demos/layer_2d.py          # about 20 s on 2 cores
"""
from pathlib import Path

from mpi4py import MPI

import fem_gouge
from fem_gouge import render

out = Path("results/demos/layer_2d")
scn = fem_gouge.load("layer-2d")
result = fem_gouge.run(scn, out=out, overrides={"plots": True}, force=True,
                       quiet=MPI.COMM_WORLD.rank != 0)

if MPI.COMM_WORLD.rank == 0:
    s = result.series
    peak = s["stress"].argmax()
    print(f"peak stress {s['stress'][peak] / 1e6:.2f} MPa at strain {s['strain'][peak]:.3f}; "
          f"at strain {s['strain'][-1]:.2f}: band width {s['band_width'][-1]:.3f} m, "
          f"a(y = 0) = {s['a_center'][-1] * 1e6:.2f} um")
    for path in render.render_strains(out / "fields.xdmf", scn.output.output_strains,
                                      scn.loading.gdot, out):
        print(f"wrote {path}")
