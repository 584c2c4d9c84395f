#!/usr/bin/env bash
# Installs what the test suite needs beyond cargo, and proves it is there:
# - Debian packages, each named (packaging/install-lib.sh): the host's C compiler and
#   linker, python3-venv, a font for the plots, systemd-analyze;
# - in a Python virtual environment in the cache ($cache/venv: a stock Debian Python
#   refuses pip outside one, PEP 668), the independent checks: cantools (the DBC
#   decoder we compare against), python-can (ASC and BLF), asammdf (MDF 4), and pycapnp
#   with numpy for opendbc's CANPacker; tests/requirements.txt pins them;
# - in the cache, downloads pinned by SHA-256: python-can 4.6.1's own test logs and the
#   opendbc 0.3.1 wheel (115 production DBC files), with opendbc's generated DBC files.
# Cached under ${SIDESLIP_CACHE:-~/.cache/sideslip}; every cached tree is checked against
# its manifest on each run and fetched again if it does not match. Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
install_prefix=setup
# shellcheck source=packaging/install-lib.sh
. packaging/install-lib.sh
cache="${SIDESLIP_CACHE:-$HOME/.cache/sideslip}"
mkdir -p "$cache"

# gcc and libc6-dev: cargo links every test binary with the host's cc (gcc only
# Recommends libc6-dev, whose crt1.o the link needs); g++: the fuzz crate's libFuzzer
# (C++, built by the suite's clippy --workspace). fonts-dejavu-core: plotters
# bundles no font. systemd: systemd-analyze rates the unit; procps: its ExecReload's
# /bin/kill (systemd-analyze verify, the package's Depends) and the tests' kill. sccache: tests/run.sh's
# compiler cache. python3-venv: the venv (Debian's python3 has no ensurepip without it).
debs=(gcc g++ libc6-dev binutils fonts-dejavu-core systemd procps xz-utils sccache)
python3 -c 'import ensurepip, venv' 2>/dev/null || debs+=(python3-venv)
need_debs "${debs[@]}"
[ -f /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf ] || install_die "no DejaVuSans.ttf after installing fonts-dejavu-core"
systemd-analyze --version >/dev/null || install_die "systemd-analyze does not run: apt-get install --no-install-recommends systemd"
sccache --version >/dev/null || install_die "sccache does not run: apt-get install --no-install-recommends sccache"

# --- the Python tools, in a virtual environment ------------------------------------
venv=$cache/venv
py=$venv/bin/python3
modules=(cantools can asammdf capnp numpy)
want=$(sha256sum tests/requirements.txt | cut -d' ' -f1)
if ! { [ -x "$py" ] && [ "$(cat "$venv/.requirements" 2>/dev/null)" = "$want" ] &&
  "$py" -c "import $(IFS=,; echo "${modules[*]}")" 2>/dev/null; }; then
  install_say "making the Python virtual environment $venv (tests/requirements.txt, from PyPI)"
  rm -rf "$venv"
  python3 -m venv "$venv" || install_die "python3 -m venv failed: apt-get install --no-install-recommends python3-venv"
  "$py" -m pip install --quiet --disable-pip-version-check -r tests/requirements.txt
  echo "$want" > "$venv/.requirements"
fi
for m in "${modules[@]}"; do
  "$py" -c "import $m" || install_die "the venv's Python cannot import $m: rm -rf $venv && bash tests/setup.sh"
done

# pip download FILE SHA256 ARGS...: fetches one file from PyPI into a new temp folder
# (printed) and checks it against its pin.
fetch_pinned() {
  local file=$1 sum=$2 tmp
  shift 2
  tmp=$(mktemp -d)
  "$py" -m pip download --quiet --disable-pip-version-check --no-deps "$@" -d "$tmp" >&2
  [ -f "$tmp/$file" ] || install_die "PyPI gave no $file (pip download $*)"
  sha256_is "$tmp/$file" "$sum" || install_die "$file from PyPI is not the pinned one (SHA-256 $sum)"
  echo "$tmp"
}

# python-can's own test logs (test/data/*.asc, *.blf of its 4.6.1 sdist, LGPL-3.0, made
# with Vector tools or by hand from Vector's structures): real files for tests/suite/log_formats.rs.
pcan="$cache/python-can-4.6.1"
if ! manifest_ok "$pcan"; then
  install_say "fetching python-can 4.6.1's test logs (sdist) from PyPI"
  tmp=$(fetch_pinned python_can-4.6.1.tar.gz 290fea135d04b8504ebff33889cc6d301e2181a54099116609f940825ffe5005 \
    --no-binary :all: python-can==4.6.1)
  rm -rf "$pcan" && mkdir -p "$pcan"
  tar xzf "$tmp"/python_can-4.6.1.tar.gz -C "$pcan" --strip-components=1 python_can-4.6.1/test/data python_can-4.6.1/LICENSE.txt
  rm -rf "$tmp"
  manifest_write "$pcan"
fi

odbc="$cache/opendbc-0.3.1"
if ! manifest_ok "$odbc"; then
  install_say "fetching opendbc 0.3.1 (production DBC files) from PyPI"
  tmp=$(fetch_pinned opendbc-0.3.1-py3-none-any.whl 5552994344a885d85836f2487b85e958e69ab1a0e8d11e30ec508d316bf58ae1 \
    opendbc==0.3.1)
  rm -rf "$odbc" && mkdir -p "$odbc"
  "$py" -m zipfile -e "$tmp"/opendbc-0.3.1-py3-none-any.whl "$odbc"
  rm -rf "$tmp"
  n=$(find "$odbc/opendbc/dbc" -name '*.dbc' | wc -l)
  [ "$n" -ge 100 ] || install_die "expected over 100 DBC files in the opendbc wheel, found $n"
  # opendbc makes its car DBCs (hyundai_canfd_generated, toyota_*_generated,
  # honda_*_generated) from parts at import time; written out as files for the Rust side.
  mkdir -p "$odbc/generated"
  PYTHONPATH="$odbc" "$py" -c '
import sys
from opendbc.dbc.generator.generator import generate_all
for name, text in generate_all().items():
    open(sys.argv[1] + "/" + name + ".dbc", "w").write(text)
' "$odbc/generated"
  n=$(find "$odbc/generated" -name '*.dbc' | wc -l)
  [ "$n" -ge 30 ] || install_die "expected over 30 generated DBC files, found $n"
  # opendbc's Python side (its CANPacker, tests/suite/e2e_opendbc.rs) must import.
  PYTHONPATH="$odbc" "$py" -c 'import opendbc.car' || install_die "opendbc 0.3.1's Python side does not import"
  manifest_write "$odbc"
fi
install_say "ok: Python ${modules[*]} in $venv; python-can's logs and opendbc in $cache"
