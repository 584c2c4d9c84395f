#!/usr/bin/env bash
# tests/fresh-machine.sh [COMMIT]: both README commands, from a fresh clone of COMMIT
# (default HEAD), in a throwaway Debian root that holds only what a new machine of this
# kind has: Debian 12's base system (mmdebstrap --variant=apt), Debian's python3 (no pip,
# PEP 668) and this machine's Rust toolchain (rustup's stable, the host target alone).
# and this machine's TLS setup (its egress CA). Everything else (a C linker, Python
# tools, cross toolchains, VM images) the project's own install steps must fetch;
# whatever they rely on without naming fails here.
#
# Not part of CI (it takes as long as the suite from cold caches). Needs root (mmdebstrap,
# chroot, mounts) and the package registries. Keeps the root and its log for a look
# afterwards: SIDESLIP_FRESH_KEEP=1; the log is printed at the end either way.
#
# tests/fresh-machine.sh --again ROOT [COMMIT]: in a root kept by SIDESLIP_FRESH_KEEP=1,
# which has run the suite once (its caches warm), both commands again from a new fresh
# clone, timed: the CI of a machine that has run it once (.ci/run is tests/run.sh).
set -euo pipefail
say() { echo "fresh-machine: $*" >&2; }
die() { say "error: $*"; exit 2; }
[ "$(id -u)" = 0 ] || die "needs root (mmdebstrap, chroot and its mounts)"
repo=$(cd "$(dirname "$0")/.." && pwd)
again=
if [ "${1:-}" = --again ]; then
  [ -d "${2:-}/root/sideslip" ] || die "--again needs a root kept by SIDESLIP_FRESH_KEEP=1"
  again=$(cd "$2" && pwd)
  shift 2
fi
commit=$(git -C "$repo" rev-parse "${1:-HEAD}") || die "no commit ${1:-HEAD}"
toolchain=${RUSTUP_HOME:-$HOME/.rustup}/toolchains/stable-x86_64-unknown-linux-gnu
[ -x "$toolchain/bin/cargo" ] || die "no rustup stable toolchain at $toolchain"

if ! command -v mmdebstrap >/dev/null; then
  say "installing mmdebstrap (Debian)"
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends mmdebstrap >/dev/null
fi

root=${again:-$(mktemp -d /var/tmp/sideslip-fresh.XXXXXX)}
mounted=()
cleanup() {
  local i try p
  # What the root still runs (a compiler cache's server) is stopped first.
  for p in /proc/[0-9]*; do
    case $(readlink "$p/root" 2>/dev/null) in "$root" | "$root"/*) kill -9 "${p#/proc/}" 2>/dev/null ;; esac
  done
  sleep 1
  # (A process of the root that is still exiting keeps a mount busy for a moment.)
  for try in 1 2 3; do
    for ((i = ${#mounted[@]} - 1; i >= 0; i--)); do
      if mountpoint -q "${mounted[i]}"; then umount -R "${mounted[i]}" 2>/dev/null || true; fi
    done
    findmnt -rn -o TARGET | grep -q "^$root/" || break
    sleep 2
  done
  if findmnt -rn -o TARGET | grep -q "^$root/"; then
    say "something is still mounted under $root: left as it is"
  elif [ "${SIDESLIP_FRESH_KEEP:-}" = 1 ] || [ -n "$again" ]; then
    say "kept $root"
  else
    # --one-file-system: never into a mount (the host's /dev, /sys), whatever happened.
    rm -rf --one-file-system "$root"
  fi
}
trap cleanup EXIT

t0=$(date +%s)
if [ -z "$again" ]; then
say "making a Debian 12 root in $root"
mmdebstrap --quiet --variant=apt --include=python3,ca-certificates bookworm "$root" \
  "deb http://deb.debian.org/debian bookworm main" \
  "deb http://deb.debian.org/debian bookworm-updates main" \
  "deb http://deb.debian.org/debian-security bookworm-security main"
say "root made in $(($(date +%s) - t0)) s"

# The Rust toolchain as rustup lays it out, the host's standard library only: a target
# that this machine's rustup added since (packaging/toolchain.sh) is removed by the
# root's rustup once /proc is mounted.
mkdir -p "$root/root/.rustup/toolchains" "$root/root/.cargo/bin"
cp -a "$toolchain" "$root/root/.rustup/toolchains/"
printf 'version = "12"\ndefault_toolchain = "stable-x86_64-unknown-linux-gnu"\nprofile = "default"\nauto_self_update = "disable"\n' \
  > "$root/root/.rustup/settings.toml"
cp -a "$(command -v rustup)" "$root/root/.cargo/bin/rustup"
for p in cargo rustc rustdoc rustfmt cargo-fmt cargo-clippy clippy-driver rust-gdb; do
  ln -sf rustup "$root/root/.cargo/bin/$p"
done

# A fresh clone (git is not part of the base system: cloned here, as a user's clone).
git clone -q "$repo" "$root/root/sideslip"
git -C "$root/root/sideslip" checkout -q "$commit"

fi
cp /etc/resolv.conf "$root/etc/resolv.conf"
# This machine's own TLS setup, which every machine of its kind has: the CA of its
# egress proxy (without it no registry answers over https) and the variables that
# point tools at the bundle (pip, for one, carries its own bundle otherwise).
if ls /usr/local/share/ca-certificates/*.crt >/dev/null 2>&1; then
  cp /usr/local/share/ca-certificates/*.crt "$root/usr/local/share/ca-certificates/"
  chroot "$root" update-ca-certificates >/dev/null
fi
tls_env=()
for v in SSL_CERT_FILE SSL_CERT_DIR CURL_CA_BUNDLE REQUESTS_CA_BUNDLE PIP_CERT GIT_SSL_CAINFO; do
  [ -n "${!v:-}" ] && tls_env+=("$v=${!v}")
done
mount -t proc proc "$root/proc" && mounted+=("$root/proc")
# rslave: what happens to these mounts in the root never reaches this machine's.
mount --rbind /sys "$root/sys" && mount --make-rslave "$root/sys" && mounted+=("$root/sys")
mount --rbind /dev "$root/dev" && mount --make-rslave "$root/dev" && mounted+=("$root/dev")
mount -t tmpfs tmpfs "$root/tmp" && mounted+=("$root/tmp")

if [ -n "$again" ]; then
  rm -rf "$root/root/sideslip-again"
  git clone -q "$repo" "$root/root/sideslip-again"
  git -C "$root/root/sideslip-again" checkout -q "$commit"
fi
# (rustup needs /proc; a kept root keeps what its first run added.)
[ -n "$again" ] || for t in $(chroot "$root" env HOME=/root /root/.cargo/bin/rustup target list --installed); do
  [ "$t" = x86_64-unknown-linux-gnu ] || chroot "$root" env HOME=/root /root/.cargo/bin/rustup target remove "$t" >/dev/null 2>&1
done

log=/var/tmp/sideslip-fresh-${commit:0:7}${again:+-again}.log
say "running the README's commands in the root (log: $log)"
set +e
# The root shares this machine's network: its sccache server (tests/run.sh) gets a port
# of its own, apart from one that this machine's own suite may run.
chroot "$root" env -i HOME=/root TERM=dumb LANG=C.UTF-8 SCCACHE_SERVER_PORT=4327 "${tls_env[@]}" \
  PATH=/root/.cargo/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
  CLONE="/root/sideslip${again:+-again}" AGAIN="$again" bash -c '
    set -o pipefail
    cd "$CLONE"
    if [ -z "$AGAIN" ]; then
      python3 -c "import sys; print(\"python\", sys.version.split()[0], sys.executable)"
      rustup target list --installed | sed "s/^/rust target /"
    fi
    timed() { # NAME COMMAND...: runs it, says its exit status and time
      local name=$1 t rc
      shift
      t=$(date +%s)
      "$@"; rc=$?
      echo "fresh-machine: ${AGAIN:+again, }$name exit $rc in $(($(date +%s) - t)) s"
      return $rc
    }
    # The README commands: the test command first (it installs the C linker).
    timed "bash tests/run.sh" bash tests/run.sh || exit
    timed "eval --paper" cargo run --release --bin sideslip -- eval --paper
  ' > "$log" 2>&1
rc=$?
set -e
grep -E '^fresh-machine:|^(python|rust target) ' "$log" >&2 || true
tail -n 40 "$log" >&2
say "exit $rc after $(($(date +%s) - t0)) s in all (commit ${commit:0:7})"
exit $rc
