"""Diffusion-limited shear band (Sec. IX B; Figs. 2b, 8, 9 and 10 of the paper).

A looser gouge (chibar = 0.065) sheared fast (gdot = 10 /s), with slightly more disorder at the
centre (chip = chibar/8, k = 10), with breakage (kappa0 = 0.1) and without (kappa0 = 0), beside
the homogeneous runs.  With breakage the whole layer is comminuted, most at the centre, with no
sharp edge; without it, the strain rate becomes uniform.

The band runs use the figure mesh fem_gouge.studies.FIGURE_MESH (426 cells), not the scenario's
cheaper default, so that the profiles are smooth.

    mpirun -n 2 .venv/bin/python demos/diffusion_limited.py
"""
from fem_gouge.studies import FIGURE_MESH, breakage_comparison

figure = breakage_comparison("diffusion-limited", "homogeneous-fast", "results/demos/diffusion_limited",
                             overrides=FIGURE_MESH, title="diffusion-limited, $\\dot\\gamma$ = 10/s")
if figure is not None:
    print(f"runs in results/demos/diffusion_limited/kappa0=*/, figure {figure}")
