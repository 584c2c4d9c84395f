# packaging/install-lib.sh: what the install steps share (sourced by packaging/toolchain.sh,
# tests/setup.sh and tests/vm/run.sh). Each Debian package is named: never a Recommends
# (apt runs with --no-install-recommends, so a package that only a Recommends brought
# would be missing on a new machine), and each is checked installed afterwards.

# install_say and install_die print with the sourcing script's prefix ($install_prefix).
install_say() { echo "${install_prefix:-install}: $*" >&2; }
install_die() { install_say "error: $*"; exit 2; }

install_sudo=
[ "$(id -u)" = 0 ] || install_sudo=sudo

# deb_installed PACKAGE: dpkg has it installed (":ARCH" allowed).
deb_installed() {
  dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q 'install ok installed'
}

# need_debs PACKAGE...: installs those not installed, without Recommends, then checks
# each; a missing one is an error naming it and the command that installs it.
need_debs() {
  local missing=() p log
  for p in "$@"; do deb_installed "$p" || missing+=("$p"); done
  [ ${#missing[@]} -eq 0 ] && return 0
  install_say "installing Debian packages: ${missing[*]}"
  log=$(mktemp)
  if ! { $install_sudo apt-get update -qq &&
    $install_sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"; } >"$log" 2>&1; then
    cat "$log" >&2
    rm -f "$log"
    install_die "apt-get could not install ${missing[*]}: ${install_sudo:+sudo }apt-get install --no-install-recommends ${missing[*]}"
  fi
  rm -f "$log"
  for p in "${missing[@]}"; do
    deb_installed "$p" || install_die "Debian package $p is not installed after apt-get install: ${install_sudo:+sudo }apt-get install --no-install-recommends $p"
  done
}

# manifest_write DIR: records the SHA-256 of every file under DIR in DIR/.complete (the
# cache entry is whole from here on).
manifest_write() {
  (cd "$1" && find . -type f ! -name .complete -print0 | sort -z | xargs -0 sha256sum) > "$1/.complete.tmp"
  mv "$1/.complete.tmp" "$1/.complete"
}

# manifest_ok DIR: DIR/.complete exists and every file it lists has its bytes.
manifest_ok() {
  [ -s "$1/.complete" ] && (cd "$1" && sha256sum --quiet --status -c .complete) 2>/dev/null
}

# sha256_is FILE SUM: FILE's SHA-256 is SUM (a download checked against its pin).
sha256_is() {
  [ "$(sha256sum "$1" | cut -d' ' -f1)" = "$2" ]
}
