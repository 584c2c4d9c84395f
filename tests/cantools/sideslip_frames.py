#!/usr/bin/env python3
"""Decodes the output frames of a candump log with cantools: one line per frame of the
message, its signals' values separated by spaces.

  sideslip_frames.py DBC LOG                       SIDESLIP: "BETA BETA_SIGMA VALID STATUS"
  sideslip_frames.py DBC LOG MESSAGE SIGNAL...     MESSAGE: the SIGNALs in that order
"""
import re
import sys

import cantools

db = cantools.database.load_file(sys.argv[1])
name = sys.argv[3] if len(sys.argv) > 3 else "SIDESLIP"
signals = sys.argv[4:] if len(sys.argv) > 4 else ["BETA", "BETA_SIGMA", "VALID", "STATUS"]
msg = db.get_message_by_name(name)
for line in open(sys.argv[2]):
    m = re.match(r"^\((\S+)\) (\S+) ([0-9A-F]+)#([0-9A-F]*)", line)
    if not m or int(m.group(3), 16) != msg.frame_id:
        continue
    s = msg.decode(bytes.fromhex(m.group(4)), decode_choices=False)
    print(" ".join(repr(float(s[k])) for k in signals))
