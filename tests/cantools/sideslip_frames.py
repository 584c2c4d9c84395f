#!/usr/bin/env python3
"""Decodes the SIDESLIP frames of a candump log with cantools: one line per frame,
"BETA BETA_SIGMA VALID STATUS"."""
import re
import sys

import cantools

db = cantools.database.load_file(sys.argv[1])
msg = db.get_message_by_name("SIDESLIP")
for line in open(sys.argv[2]):
    m = re.match(r"^\((\S+)\) (\S+) ([0-9A-F]+)#([0-9A-F]*)", line)
    if not m or int(m.group(3), 16) != msg.frame_id:
        continue
    s = msg.decode(bytes.fromhex(m.group(4)), decode_choices=False)
    print(repr(float(s["BETA"])), repr(float(s["BETA_SIGMA"])), s["VALID"], s["STATUS"])
