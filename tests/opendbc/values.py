#!/usr/bin/env python3
"""Decodes MESSAGE of a candump LOG with opendbc's own DBC parser and signal reader
(independent of our codec; cantools refuses vw_meb.dbc) and prints one line per
frame: the timestamp and SIGNAL=value pairs, physical values. Needs the opendbc 0.3.1
wheel on PYTHONPATH (tests/setup.sh).

  values.py DBC_NAME LOG MESSAGE
"""
import re
import sys

from opendbc.can.dbc import DBC
from opendbc.can.parser import get_raw_value

msg = DBC(sys.argv[1]).name_to_msg[sys.argv[3]]
for line in open(sys.argv[2]):
    m = re.match(r"^\((\S+)\) (\S+) ([0-9A-F]+)(?:##[0-9A-F]|#)([0-9A-F]*)", line)
    if not m or int(m.group(3), 16) != msg.address:
        continue
    data = bytes.fromhex(m.group(4))
    values = []
    for name, sig in sorted(msg.sigs.items()):
        raw = get_raw_value(data, sig)
        if sig.is_signed and raw >> (sig.size - 1):
            raw -= 1 << sig.size
        values.append("%s=%r" % (name, raw * sig.factor + sig.offset))
    print(m.group(1), " ".join(values))
