"""Make the synthetic calibration example docs/examples/synthetic_homogeneous_fast.csv.

SYNTHETIC data, not measurements: the homogeneous-fast scenario (gdot = 10 /s, chi(0) = 0.065)
run with kappa0 = 0.15 and c0 = 0.012 (the paper's are 0.1 and 0.01) to strain 0.6, sampled at
121 strains, plus Gaussian noise: stress +-0.2 MPa, grain size +-3 % (every 10th strain, as a
sieve analysis would give), volume strain +-2e-4.  docs/calibration.md fits kappa0 and c0 back.

    PYTHONPATH=. python demos/make_synthetic_data.py [--out PATH]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from fem_gouge import calibrate, runner

HERE = Path(__file__).resolve().parent
DEFAULT = HERE.parent / "docs" / "examples" / "synthetic_homogeneous_fast.csv"
SCENARIO = "homogeneous-fast"
TRUTH = {"kappa0": 0.15, "c0": 0.012}
END, POINTS, SEED = 0.6, 121, 14
NOISE = {"stress": 0.2e6, "grain_size": "3%", "volume_strain": 2e-4}
EVERY = {"grain_size": 10}


def make(path: Path = DEFAULT) -> Path:
    scn = runner.resolve(SCENARIO, {"end_strain": END, **TRUTH})
    truth = ", ".join(f"{k} = {v:g}" for k, v in TRUTH.items())
    noise = ", ".join(f"{k} +-{v if isinstance(v, str) else f'{v:g}'}" for k, v in NOISE.items())
    comments = [
        "SYNTHETIC DATA (not a measurement), made by demos/make_synthetic_data.py:",
        f"scenario {SCENARIO} with {truth}, end_strain = {END:g}; Gaussian noise (seed {SEED}): "
        f"{noise}; grain size at every {EVERY['grain_size']}th strain",
        "units: strain 1, stress Pa, grain_size m, volume_strain 1 (dV/V0); *_sigma: 1-sigma "
        "uncertainties",
    ]
    data = calibrate.synthetic_data(scn, np.linspace(0.0, END, POINTS), NOISE, SEED, EVERY,
                                    comments)
    path.parent.mkdir(parents=True, exist_ok=True)
    calibrate.write_data(path, data)
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=DEFAULT)
    print(f"wrote {make(ap.parse_args(argv).out)}")


if __name__ == "__main__":
    main()
