#!/usr/bin/env bash
# Builds the Dockerfile's image for Debian 12 or 13 with buildah (no Docker engine needed) and runs
# the README's commands in it.
#   tools/docker.sh [bookworm|trixie] [--test]       (default bookworm; needs root)
#  1. debian:<release>: a minbase debootstrap root, cached once in
#     $FEM_GOUGE_CACHE (default ~/.cache/fem_gouge)/base-<release> (a stamp file marks it complete),
#     copied into a `buildah from scratch` container and committed, in buildah's vfs storage;
#  2. fem_gouge:<release>: `buildah bud --build-arg DEBIAN_RELEASE=<release>` on a clean clone of
#     the checkout's committed HEAD; this machine's CA bundle and a pip.conf naming it are mounted
#     read-only for the RUN steps (pip reaches its index through a proxy that a bare image does not
#     trust), so neither is baked into the image;
#  3. in a container of that image, with the same mounts: `fem-gouge run homogeneous-fast` and
#     `make demo` (the disorder-limited band on 2 MPI ranks); with --test also `make test`.
# The image: `buildah --storage-driver vfs images`; a shell in it: buildah from + buildah run.
set -euo pipefail

release=bookworm test=0
for a in "$@"; do
    case "$a" in
        bookworm|trixie) release=$a ;;
        --test) test=1 ;;
        *) echo "usage: tools/docker.sh [bookworm|trixie] [--test]" >&2; exit 2 ;;
    esac
done
[ "$(id -u)" -eq 0 ] || { echo "docker.sh: needs root (debootstrap, buildah)" >&2; exit 2; }
here=$(cd "$(dirname "$0")/.." && pwd)
cache=${FEM_GOUGE_CACHE:-${HOME:-/root}/.cache/fem_gouge}
root=$cache/base-$release
stamp=$root/.fem_gouge-root-complete
mirror=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
ca=/etc/ssl/certs/ca-certificates.crt
for tool in buildah debootstrap; do
    command -v $tool >/dev/null || { apt-get update -q && apt-get install -y -q $tool; }
done
b() { buildah --storage-driver vfs "$@"; }
mkdir -p "$cache"
exec 9>"$cache/docker-$release.lock"            # one run at a time per release
flock -n 9 || { echo "docker.sh: waiting for another run for $release"; flock 9; }

t0=$SECONDS
took() { echo "docker.sh: $1 took $((SECONDS - t0)) s"; t0=$SECONDS; }
tmp=$(mktemp -d) ctrs=()
cleanup() { for c in "${ctrs[@]}"; do b rm "$c" >/dev/null || true; done; rm -rf "$tmp"; }
trap cleanup EXIT
trap 'exit 130' INT; trap 'exit 143' TERM; trap 'exit 129' HUP

# 1. the base image, as Debian's official one: no apt lists, an empty /dev
if [ ! -e "$stamp" ]; then
    rm -rf --one-file-system "$root"
    debootstrap --variant=minbase "$release" "$root" "$mirror"
    printf '%s\n' "deb $mirror $release main" "deb $mirror $release-updates main" \
        "deb http://deb.debian.org/debian-security $release-security main" > "$root/etc/apt/sources.list"
    chroot "$root" apt-get clean
    rm -rf "$root"/var/lib/apt/lists/* "$root"/dev/* "$root/etc/hostname"
    touch "$stamp"
    took "debootstrap of $release"
    fresh=1                                   # (re)commit: an image of an older root is stale
fi
if [ -n "${fresh:-}" ] || ! b inspect --type image "debian:$release" >/dev/null 2>&1; then
    c=$(b from scratch); ctrs+=("$c")
    tar -C "$root" --exclude=./.fem_gouge-root-complete --numeric-owner --xattrs -cf - . \
        | tar -C "$(b mount "$c")" --numeric-owner --xattrs -xpf -
    b umount "$c" >/dev/null
    b config --env PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin --cmd bash "$c"
    b commit -q --rm "$c" "debian:$release" >/dev/null; ctrs=()
    took "base image debian:$release"
fi

# 2. the image, from a clean clone of HEAD; the CA bundle and pip.conf only as read-only mounts
git clone -q --no-hardlinks "$here" "$tmp/src"
echo "docker.sh: building fem_gouge:$release from $(git -C "$tmp/src" log -1 --format='%h %s' | cut -c1-80)"
# One directory, mounted where pip reads a site-wide pip.conf: a file mount point would be left
# in the image as an empty file (buildah 1.28), this leaves an empty /etc/xdg/pip.
mkdir "$tmp/pip"
cp "$ca" "$tmp/pip/ca-certificates.crt"
printf '[global]\ncert = /etc/xdg/pip/ca-certificates.crt\n' > "$tmp/pip/pip.conf"
mounts=(-v "$tmp/pip:/etc/xdg/pip:ro")
old=$(b images -q "fem_gouge:$release" 2>/dev/null || true)
b bud --isolation chroot --pull-never "${mounts[@]}" --build-arg "DEBIAN_RELEASE=$release" \
    -t "fem_gouge:$release" "$tmp/src"
new=$(b images -q "fem_gouge:$release")
[ -n "$old" ] && [ "$old" != "$new" ] && { b rmi "$old" >/dev/null || true; }   # the replaced build
took "build of fem_gouge:$release"
b images --format '{{.Name}}:{{.Tag}} {{.ID}} {{.Size}}' | grep -E "/(debian|fem_gouge):$release "

# 3. the README's commands in the image
c=$(b from --pull-never "fem_gouge:$release"); ctrs+=("$c")
inside() { echo "docker.sh: in fem_gouge:$release: $*"; b run --isolation chroot "${mounts[@]}" "$c" -- "$@"; }
inside fem-gouge run homogeneous-fast --out results/homogeneous-fast --force
took "fem-gouge run homogeneous-fast"
inside make demo
took "make demo"
if [ "$test" = 1 ]; then inside make test; took "make test"; fi
echo "docker.sh: fem_gouge:$release passed"
