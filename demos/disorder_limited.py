"""Disorder-limited shear band (Sec. IX A; Figs. 2a, 5, 6 and 7 of the paper).

An aged gouge (chibar = 0.055) sheared slowly (gdot = 0.1 /s), with slightly more disorder at the
centre (chip = chibar/8, k = 10), with breakage (kappa0 = 0.1) and without (kappa0 = 0), beside
the homogeneous runs.  With breakage a finely comminuted band forms at y = 0 and stays narrow.

    mpirun -n 2 .venv/bin/python demos/disorder_limited.py
"""
from fem_gouge.studies import breakage_comparison

figure = breakage_comparison("disorder-limited", "homogeneous-slow", "results/demos/disorder_limited",
                             title="disorder-limited, $\\dot\\gamma$ = 0.1/s")
if figure is not None:
    print(f"runs in results/demos/disorder_limited/kappa0=*/, figure {figure}")
