#!/bin/sh
# The README's "On a fresh machine" commands on a fresh Debian 12 chroot (as root; needs
# mmdebstrap, `apt-get install mmdebstrap`): a minimal Debian with only what Rust itself needs
# (its C linker), this machine's Rust toolchain mounted read-only, a clean clone of this
# repository, then the README's apt line and its first command, crates from crates.io.
#
#   sudo tools/bare-debian-check.sh [CHROOT_DIR]      # default /tmp/conductor-bare
set -eu

root=${1:-/tmp/conductor-bare}
repo=$(git -C "$(dirname "$0")/.." rev-parse --show-toplevel)
rustup_home=${RUSTUP_HOME:-$HOME/.rustup}
cargo_bin=$(dirname "$(command -v cargo)")

if [ -e "$root" ]; then
    echo "$root exists: give a new directory" >&2
    exit 2
fi
mmdebstrap --variant=minbase --include=ca-certificates,gcc,libc6-dev \
    bookworm "$root" http://deb.debian.org/debian

mounted=""
cleanup() {
    for m in $mounted; do umount "$m" || true; done
}
trap cleanup EXIT INT TERM
bind() { # bind SOURCE TARGET_IN_ROOT
    mkdir -p "$root$2"
    mount --bind "$1" "$root$2"
    mounted="$root$2 $mounted"
}
bind /proc /proc
bind /sys /sys
bind /dev /dev
bind /dev/pts /dev/pts # the simulator's pseudo-terminal
bind "$rustup_home" /root/.rustup
bind "$cargo_bin" /opt/cargo-bin
cp /etc/resolv.conf "$root/etc/resolv.conf"
# A machine behind a TLS-inspecting proxy has its own CA: the chroot needs it too.
if ls /usr/local/share/ca-certificates/*.crt >/dev/null 2>&1; then
    cp /usr/local/share/ca-certificates/*.crt "$root/usr/local/share/ca-certificates/"
    chroot "$root" update-ca-certificates >/dev/null
fi
git clone -q "$repo" "$root/root/conductor"

chroot "$root" /bin/bash -eu -c '
    export HOME=/root PATH=/opt/cargo-bin:$PATH
    apt-get update -q
    apt-get install -y -q libasound2-dev pkg-config    # the README line
    cd /root/conductor
    time cargo run --release -p conductor-host --bin conductor -- conduct
    test -s conductor-recording/view.html
    test -s conductor-recording/report.json
'
echo "the README's first command works on a fresh Debian 12 ($root)"
