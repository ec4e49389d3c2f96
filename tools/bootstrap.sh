#!/usr/bin/env bash
# Installs everything fem_gouge needs on Debian 12 (bookworm) or 13 (trixie); safe to run again.
#  1. Debian packages: FEniCSx (dolfinx 0.5.2 on 12, 0.9 on 13) for /usr/bin/python3, gmsh, meshio,
#     SciPy, matplotlib.  `bootstrap.sh --debs-only` stops after this step (tools/debian13.sh).
#  2. A virtual environment .venv that sees those system packages.
#  3. pip packages (pytest, tqdm, pyvista, SALib with pandas, emcee, corner) with numpy pinned to
#     Debian's version, because another numpy wheel breaks Debian's petsc4py (on bookworm's numpy
#     1.24, a 2.x wheel: "numpy.dtype size changed"); trixie's is 2.2.
set -euo pipefail
cd "$(dirname "$0")/.."

DEBS="python3-dolfinx python3-gmsh python3-meshio python3-h5py python3-scipy python3-matplotlib python3-venv
      python3-pip libgl1 libxrender1 libegl1 libegl-mesa0 libgl1-mesa-dri openmpi-bin"
# (libegl1, libegl-mesa0, libgl1-mesa-dri: the vtk wheel renders off screen through EGL + Mesa's
#  software rasteriser when there is no X display)
# The same names on bookworm and trixie (checked with apt-cache in a trixie root, tools/debian13.sh);
# a name that comes to differ is set in its release's branch.
CODENAME=$( (. /etc/os-release && echo "${VERSION_CODENAME:-}") 2>/dev/null || true)
case "$CODENAME" in
    bookworm|trixie) ;;
    *) echo "bootstrap: warning: '${CODENAME:-unknown}' is untested (Debian bookworm and trixie are)" >&2 ;;
esac
missing=""
for pkg in $DEBS; do
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing="$missing $pkg"
done
if [ -n "$missing" ]; then
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    echo "bootstrap: installing Debian packages:$missing"
    $SUDO apt-get update -q
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends $missing
fi
[ "${1:-}" = "--debs-only" ] && exit 0

if [ ! -x .venv/bin/python ]; then
    echo "bootstrap: creating .venv (with system site packages)"
    /usr/bin/python3 -m venv --system-site-packages .venv
fi

NUMPY_VERSION=$(/usr/bin/python3 -c "import numpy; print(numpy.__version__)")
echo "numpy==$NUMPY_VERSION" > .venv/constraints.txt
.venv/bin/python -m pip install -q --disable-pip-version-check -c .venv/constraints.txt -e ".[dev]"
.venv/bin/python -c "import dolfinx, petsc4py, fem_gouge" \
    || { echo "bootstrap: the environment does not import dolfinx/petsc4py/fem_gouge" >&2; exit 1; }
touch .venv/.bootstrap-stamp
echo "bootstrap: environment ready in .venv"
