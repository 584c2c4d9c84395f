#!/usr/bin/env bash
# Installs what the test suite needs beyond cargo: Python cantools (the independent DBC
# decoder we compare against), python-can (the independent ASC and BLF reader and writer), asammdf (the same for MDF 4) and the opendbc 0.3.1 wheel (115 production DBC files),
# cached under ~/.cache/sideslip so reruns skip the download. Idempotent.
set -euo pipefail
cache="${SIDESLIP_CACHE:-$HOME/.cache/sideslip}"
mkdir -p "$cache"

if ! python3 -c 'import cantools' 2>/dev/null; then
  echo "setup: installing Python cantools from PyPI" >&2
  python3 -m pip install --quiet --disable-pip-version-check cantools
fi

# python-can: the independent reader and writer of Vector ASC (tests/suite/log_formats.rs).
if ! python3 -c 'import can' 2>/dev/null; then
  echo "setup: installing python-can from PyPI" >&2
  python3 -m pip install --quiet --disable-pip-version-check python-can
fi

# asammdf: the independent reader and writer of ASAM MDF 4 bus logging (tests/suite/log_formats.rs).
if ! python3 -c 'import asammdf' 2>/dev/null; then
  echo "setup: installing asammdf from PyPI" >&2
  python3 -m pip install --quiet --disable-pip-version-check asammdf
fi

# python-can's own test logs (test/data/*.asc, *.blf of its 4.6.1 sdist, LGPL-3.0, made
# with Vector tools or by hand from Vector's structures): real files for tests/suite/log_formats.rs.
pcan="$cache/python-can-4.6.1"
if [ ! -f "$pcan/.complete" ]; then
  echo "setup: fetching python-can 4.6.1's test logs (sdist) from PyPI" >&2
  tmp=$(mktemp -d)
  python3 -m pip download --quiet --disable-pip-version-check --no-deps --no-binary :all: python-can==4.6.1 -d "$tmp"
  rm -rf "$pcan" && mkdir -p "$pcan"
  tar xzf "$tmp"/python_can-4.6.1.tar.gz -C "$pcan" --strip-components=1 python_can-4.6.1/test/data python_can-4.6.1/LICENSE.txt
  rm -rf "$tmp"
  touch "$pcan/.complete"
fi

odbc="$cache/opendbc-0.3.1"
if [ ! -f "$odbc/.complete" ]; then
  echo "setup: fetching opendbc 0.3.1 (production DBC files) from PyPI" >&2
  tmp=$(mktemp -d)
  python3 -m pip download --quiet --disable-pip-version-check --no-deps opendbc==0.3.1 -d "$tmp"
  rm -rf "$odbc" && mkdir -p "$odbc"
  python3 -m zipfile -e "$tmp"/opendbc-0.3.1-*.whl "$odbc"
  rm -rf "$tmp"
  n=$(find "$odbc/opendbc/dbc" -name '*.dbc' | wc -l)
  if [ "$n" -lt 100 ]; then
    echo "setup: expected over 100 DBC files in the opendbc wheel, found $n" >&2
    exit 1
  fi
  touch "$odbc/.complete"
fi

# opendbc's Python side (its CANPacker and checksum functions, tests/suite/e2e_opendbc.rs)
# imports opendbc.car, which needs pycapnp and numpy.
if ! python3 -c 'import capnp, numpy' 2>/dev/null; then
  echo "setup: installing pycapnp and numpy (for opendbc's CANPacker) from PyPI" >&2
  python3 -m pip install --quiet --disable-pip-version-check pycapnp numpy
fi

# opendbc makes its car DBCs (hyundai_canfd_generated, toyota_*_generated, honda_*_generated)
# from parts at import time; write them out as files for the Rust side.
if [ ! -f "$odbc/generated/.complete" ]; then
  echo "setup: writing opendbc's generated DBC files" >&2
  mkdir -p "$odbc/generated"
  PYTHONPATH="$odbc" python3 -c '
import sys
from opendbc.dbc.generator.generator import generate_all
for name, text in generate_all().items():
    open(sys.argv[1] + "/" + name + ".dbc", "w").write(text)
' "$odbc/generated"
  n=$(find "$odbc/generated" -name '*.dbc' | wc -l)
  if [ "$n" -lt 30 ]; then
    echo "setup: expected over 30 generated DBC files, found $n" >&2
    exit 1
  fi
  touch "$odbc/generated/.complete"
fi

# The eval plots lay text out with a TrueType font (plotters bundles none).
if [ ! -f /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf ]; then
  echo "setup: installing fonts-dejavu-core (font for the eval plots)" >&2
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq fonts-dejavu-core >/dev/null
  else
    sudo apt-get update -qq && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq fonts-dejavu-core >/dev/null
  fi
fi

# The unit tests rate systemd/sideslipd.service with systemd-analyze.
if ! command -v systemd-analyze >/dev/null; then
  echo "setup: installing systemd (systemd-analyze for the unit tests)" >&2
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq systemd >/dev/null
  else
    sudo apt-get update -qq && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq systemd >/dev/null
  fi
fi
