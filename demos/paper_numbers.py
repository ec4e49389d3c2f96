"""The numbers the paper quotes in Secs. V, VIII and IX, next to what fem_gouge computes.

Prints a Markdown table; with --write-readme it also replaces the table in README.md
(tests/test_docs.py checks that the README's table is what this script prints).

    .venv/bin/python demos/paper_numbers.py
"""
import re
import sys
from pathlib import Path

import numpy as np

import fem_gouge
from fem_gouge import laws

P = fem_gouge.Params()


def at(series, column, strain):
    return float(np.interp(strain, series["strain"], series[column]))


def peak_strain(series):
    return float(series["strain"][np.argmax(series["stress"])])


slow = fem_gouge.run("homogeneous-slow", quiet=True).series
fast = fem_gouge.run("homogeneous-fast", quiet=True).series
fast0 = fem_gouge.run("homogeneous-fast", overrides={"kappa0": 0.0}, quiet=True).series
slow0 = fem_gouge.run("homogeneous-slow", overrides={"kappa0": 0.0}, quiet=True).series
dis = fem_gouge.run("disorder-limited", quiet=True).series
dif = fem_gouge.run("diffusion-limited", quiet=True).series
a_center_dif = at(dif, "a_center", 0.4)
g_center_dif = at(dif, "gdot_pl_center", 0.4)

rows = [
    ("Sec. VIII", "inertial time tau(a0)", "8e-7 s", f"{laws.tau(P, P.a0):.2g} s"),
    ("Sec. V", "threshold pressure p_th(a0)", "~20 MPa", f"{laws.p_th(P, P.a0) / 1e6:.1f} MPa"),
    ("Sec. VIII", "fracture / plastic work rate at the onset of flow, kappa(a0)", "~3 %",
     f"{100 * laws.kappa(P, P.a0):.1f} %"),
    ("Sec. VIII", "fracture energy / plastic work at strain 0.5 (slow, fast)", "~3 %",
     f"{100 * at(slow, 'fracture_energy', 0.5) / at(slow, 'plastic_work', 0.5):.1f} %, "
     f"{100 * at(fast, 'fracture_energy', 0.5) / at(fast, 'plastic_work', 0.5):.1f} %"),
    ("Sec. VIII", "volume compaction -dV/V0 at strain 0.5 (slow, fast)", "~3.5 %",
     f"{-100 * at(slow, 'compaction_work', 0.5) / P.p:.2f} %, "
     f"{-100 * at(fast, 'compaction_work', 0.5) / P.p:.2f} %"),
    ("Sec. VIII", "grain splitting (stress peak) strain, slow and fast", "0.18, 0.27",
     f"{peak_strain(slow):.3f}, {peak_strain(fast):.3f}"),
    ("Fig. 2a", "homogeneous slow: steady stress with / without breakage", "no discernible effect",
     f"{slow['stress'][-1] / 1e6:.2f} / {slow0['stress'][-1] / 1e6:.2f} MPa"),
    ("Fig. 2b", "homogeneous fast: stress at strain 1 with / without breakage",
     "significant reduction", f"{fast['stress'][-1] / 1e6:.2f} / {fast0['stress'][-1] / 1e6:.2f} MPa"),
    ("Sec. IX A", "disorder-limited: onset of plastic deformation (stress peak)", "~0.15",
     f"{peak_strain(dis):.3f}"),
    ("Sec. IX A", "disorder-limited: a(y=0) at strain 0.3", "~5 um, 5 % of a(L)",
     f"{at(dis, 'a_center', 0.3) * 1e6:.2f} um, "
     f"{100 * at(dis, 'a_center', 0.3) / at(dis, 'a_edge', 0.3):.1f} %"),
    ("Sec. IX A", "disorder-limited: comminuted band width / layer width at 0.5", "~10 %",
     f"{100 * at(dis, 'comminuted_width', 0.5) / 2:.0f} %"),
    ("Sec. IX B", "diffusion-limited: stress peak strain", "~0.27 (yield)", f"{peak_strain(dif):.3f}"),
    ("Sec. IX B", "diffusion-limited: gdot_pl(y=0) at strain 0.5", "~17 /s (70 % above gdot)",
     f"{at(dif, 'gdot_pl_center', 0.5):.1f} /s"),
    ("Sec. IX B", "diffusion-limited: gdot_pl(y=0), a(y=0) at strain 0.4", "18.5 /s, 6.5 um",
     f"{g_center_dif:.1f} /s, {a_center_dif * 1e6:.2f} um"),
    ("Sec. IX B", "diffusion-limited: q = tau(a) gdot_pl at y=0, strain 0.4", "9.62e-7",
     f"{laws.tau(P, a_center_dif) * g_center_dif:.3e}"),
    ("Sec. IX B", "diffusion-limited: a(y=L) at strain 0.4 (whole layer comminuted)", "< a0",
     f"{at(dif, 'a_edge', 0.4) * 1e6:.1f} um"),
]
table = "\n".join(["| where | quantity | paper | fem_gouge |", "|---|---|---|---|"]
                  + ["| " + " | ".join(row) + " |" for row in rows])
print(table)
if "--write-readme" in sys.argv:
    readme = Path(__file__).resolve().parents[1] / "README.md"
    text = re.sub(r"(<!-- paper-numbers:begin -->\n).*?(<!-- paper-numbers:end -->)",
                  lambda m: m.group(1) + table + "\n" + m.group(2), readme.read_text(), flags=re.S)
    readme.write_text(text)
