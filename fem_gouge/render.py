"""Off-screen pyvista renders of a 2-D layer run: the fields of its fields.xdmf (written by
output.FieldWriter, read back with meshio, so rendering is serial and needs no dolfinx) at chosen
strains, one PNG per strain with a panel per field.

    paths = render_strains("out/layer-2d/fields.xdmf", strains=(0.16, 0.3), gdot=0.1,
                           out_dir="out/layer-2d")      # -> layer_strain_0.16.png, ...

read_fields(xdmf, names) reads the nodal fields of every stored step back (for observables:
fem_gouge.observables).

gdot_pl spans many decades (exp(-1/chi), eq:chidot2), so it is drawn as log10; a in um.

The rendering runs in a child Python process that imports only meshio, numpy and pyvista: the
vtk wheel and the Debian dolfinx/PETSc stack do not share a process (vtk 9.7 aborts with
std::bad_alloc in its regex code once dolfinx is loaded), and the child neither sees MPI nor
needs the caller to be serial -- call it from one rank.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

FIELDS = ("a", "gdot_pl")
LOG_FIELDS = {"gdot_pl": 1e-12}    # drawn as log10(max(value, floor)) (1/s)
UNIT_SCALE = {"a": 1e6}             # a drawn in um
LABELS = {"a": "a (um)", "gdot_pl": "log10 gdot_pl (1/s)", "chi": "chi",
          "plastic_strain": "plastic strain", "Lambda": "Lambda", "tau_norm": "|tau| (Pa)"}


def read_times(xdmf) -> np.ndarray:
    """The times of the steps stored in an XDMF time series."""
    return np.array([t for t, _ in read_fields(xdmf, ())[2]])


def read_fields(xdmf, names) -> tuple:
    """(points, cells, steps) of an XDMF time series: meshio's points and cell blocks, and per
    stored step (time, {name: nodal values}) of the fields `names` (a vector field's first
    component, as drawn)."""
    import meshio
    with meshio.xdmf.TimeSeriesReader(str(xdmf)) as reader:
        points, cells = reader.read_points_cells()
        steps = []
        for k in range(reader.num_steps):
            t, data, _ = reader.read_data(k)
            steps.append((t, {name: np.asarray(data[name]).reshape(len(points), -1)[:, 0]
                              for name in names}))
    return points, cells, steps


def render_strains(xdmf, strains, gdot: float, out_dir, fields=FIELDS,
                   window_size=(1000, 900)) -> list[Path]:
    """One PNG per strain (the stored step nearest to it): a panel per field over the layer,
    drawn by a child process.  Returns the paths written."""
    args = dict(xdmf=str(xdmf), strains=[float(e) for e in strains], gdot=float(gdot),
                out_dir=str(out_dir), fields=list(fields), window_size=list(window_size))
    env = {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_", "PMIX_"))}
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), json.dumps(args)],
                          capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        raise RuntimeError(f"rendering {xdmf} failed:\n{proc.stderr[-2000:]}")
    return [Path(p) for p in json.loads(proc.stdout.strip().splitlines()[-1])]


def _render(xdmf, strains, gdot, out_dir, fields, window_size) -> list[Path]:
    import meshio
    import pyvista
    pyvista.OFF_SCREEN = True
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    times = read_times(xdmf)
    paths = []
    with meshio.xdmf.TimeSeriesReader(str(xdmf)) as reader:
        points, cells = reader.read_points_cells()
        for strain in strains:
            k = int(np.argmin(np.abs(times * gdot - strain)))
            t, data, _ = reader.read_data(k)
            grid = pyvista.from_meshio(meshio.Mesh(points, cells))
            plotter = pyvista.Plotter(off_screen=True, shape=(1, len(fields)),
                                      window_size=list(window_size))
            for j, name in enumerate(fields):
                values = np.asarray(data[name]).reshape(len(points), -1)[:, 0]
                if name in LOG_FIELDS:
                    values = np.log10(np.maximum(values, LOG_FIELDS[name]))
                values = values * UNIT_SCALE.get(name, 1.0)
                lo, hi = float(values.min()), float(values.max())
                if hi - lo <= 1e-6 * max(abs(hi), 1e-300):    # uniform: no rounding noise
                    lo, hi = lo - 0.5 * max(abs(lo), 1.0), hi + 0.5 * max(abs(hi), 1.0)
                plotter.subplot(0, j)
                grid.point_data[name] = values
                plotter.add_mesh(grid.copy(), scalars=name, cmap="viridis", clim=(lo, hi),
                                 scalar_bar_args=dict(title=LABELS.get(name, name),
                                                      vertical=True, fmt="%.3g",
                                                      position_x=0.72, position_y=0.1,
                                                      height=0.8, width=0.08))
                plotter.add_text(f"{name}, strain {t * gdot:.3g}", font_size=10)
                plotter.view_xy()
                plotter.camera.zoom(1.6)
            path = out_dir / f"layer_strain_{strain:g}.png"
            plotter.screenshot(str(path))
            plotter.close()
            paths.append(path)
    return paths


if __name__ == "__main__":
    print(json.dumps([str(p) for p in _render(**json.loads(sys.argv[1]))]))
