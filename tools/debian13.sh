#!/usr/bin/env bash
# Runs fem_gouge on Debian 13 "trixie" (dolfinx 0.9) from this Debian 12 machine, in a chroot.
#   tools/debian13.sh [CHECKOUT] [-- COMMAND...]     (default: this repo, `make test`; needs root)
# e.g. tools/debian13.sh -- make demo;  tools/debian13.sh /work/main -- .venv/bin/python -m pytest -x tests
#  1. debootstrap a minimal trixie root in $FEM_GOUGE_CACHE (default ~/.cache/fem_gouge)/debian13-root,
#     once: a stamp file marks a complete root, which later runs reuse;
#  2. copy in this machine's CA bundle and /etc/pip.conf (pip reaches its index through a proxy
#     whose certificate a bare root does not trust) and install the Debian packages that
#     tools/bootstrap.sh names for trixie (`bootstrap.sh --debs-only`; quick when all are there);
#  3. clone CHECKOUT's committed HEAD (a clean clone, as CI's) to /opt/fem_gouge in the root;
#  4. mount /proc /sys /dev /dev/pts /dev/shm, run COMMAND there as root, unmount on every exit.
# Exits with COMMAND's exit code.
set -euo pipefail

here=$(cd "$(dirname "$0")/.." && pwd)
src=$here
if [ $# -gt 0 ] && [ "$1" != "--" ]; then src=$1; shift; fi
[ "${1:-}" = "--" ] && shift
[ $# -gt 0 ] || set -- make test
[ "$(id -u)" -eq 0 ] || { echo "debian13: needs root (debootstrap, chroot, mount)" >&2; exit 2; }
git -C "$src" rev-parse --verify -q HEAD >/dev/null || { echo "debian13: $src: no git HEAD" >&2; exit 2; }

cache=${FEM_GOUGE_CACHE:-${HOME:-/root}/.cache/fem_gouge}
root=$cache/debian13-root
stamp=$root/.fem_gouge-root-complete
mirror=${DEBIAN13_MIRROR:-http://deb.debian.org/debian}
mkdir -p "$cache"
exec 9>"$cache/debian13.lock"                 # one run at a time per root
flock -n 9 || { echo "debian13: waiting for another run on $root"; flock 9; }

t0=$SECONDS
took() { echo "debian13: $1 took $((SECONDS - t0)) s"; t0=$SECONDS; }

# Unmounts whatever is mounted under the root, deepest first (also what a killed run left).
unmount_all() {
    local m
    for m in $(awk -v r="$root/" 'index($2, r) == 1 {print $2}' /proc/mounts | sort -r); do
        umount "$m" 2>/dev/null || umount -l "$m"
    done
}
trap unmount_all EXIT
trap 'exit 130' INT; trap 'exit 143' TERM; trap 'exit 129' HUP
in_root() { chroot "$root" /usr/bin/env -i HOME=/root LANG=C.UTF-8 DEBIAN_FRONTEND=noninteractive \
                PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin "$@"; }

# 1. the root
if [ ! -e "$stamp" ]; then
    command -v debootstrap >/dev/null || { apt-get update -q && apt-get install -y -q debootstrap; }
    unmount_all
    rm -rf --one-file-system "$root"
    debootstrap --variant=minbase trixie "$root" "$mirror"
    took "debootstrap"
    printf '%s\n' "deb $mirror trixie main" "deb $mirror trixie-updates main" \
        "deb http://deb.debian.org/debian-security trixie-security main" > "$root/etc/apt/sources.list"
    in_root apt-get update -q
    in_root apt-get install -y -q --no-install-recommends git make ca-certificates
    touch "$stamp"
    took "base packages (git, make, ca-certificates)"
fi

# 2. certificates, pip's configuration, DNS; the Debian packages bootstrap.sh wants
mkdir -p "$root/etc/ssl/certs"
cp /etc/ssl/certs/ca-certificates.crt "$root/etc/ssl/certs/ca-certificates.crt"
[ -e /etc/pip.conf ] && cp /etc/pip.conf "$root/etc/pip.conf"
cp -L /etc/resolv.conf "$root/etc/resolv.conf"
cp "$here/tools/bootstrap.sh" "$root/tmp/bootstrap.sh"
in_root bash /tmp/bootstrap.sh --debs-only
took "Debian packages"

# 3. a clean clone of the checkout's HEAD
rm -rf --one-file-system "$root/opt/fem_gouge"
git clone -q --no-hardlinks "$src" "$root/opt/fem_gouge"
echo "debian13: $(git -C "$root/opt/fem_gouge" log -1 --format='%h %s' | cut -c1-100)"
took "clone"

# 4. the command, with the kernel file systems mounted for it
unmount_all                                    # what a killed run may have left
mount -t proc proc "$root/proc"
mount --bind /sys "$root/sys"
mount --bind /dev "$root/dev"
mount --bind /dev/pts "$root/dev/pts"
mount -t tmpfs -o mode=1777,nosuid,nodev shm "$root/dev/shm"
echo "debian13: running in the root: $*"
rc=0
in_root OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 TERM="${TERM:-dumb}" ${CI:+CI=$CI} \
    ${OPENBLAS_CORETYPE:+OPENBLAS_CORETYPE=$OPENBLAS_CORETYPE} ${OPENBLAS_L2_SIZE:+OPENBLAS_L2_SIZE=$OPENBLAS_L2_SIZE} \
    bash -c 'cd /opt/fem_gouge && exec "$@"' bash "$@" || rc=$?
took "command (exit $rc)"
exit "$rc"
