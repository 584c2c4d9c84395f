"""asammdf as the independent writer and reader of ASAM MDF 4 bus logging for
tests/log_formats.rs.

  asam.py to-mf4 IN.log OUT.mf4 [deflate|transpose]
        candump log (read by python-can) -> MF4 written by asammdf: one channel group
        each for CAN_DataFrame, CAN_RemoteFrame and CAN_ErrorFrame (asammdf's sorted
        layout, merged by time when read), optionally compressed (DZ blocks in HL/DL
        lists; `transpose` is asammdf's transposed deflate)
  asam.py dump IN.mf4
        MF4 read by asammdf -> one JSON object per frame, in time order
  asam.py signals IN.csv OUT.mf4
        a measurement CSV -> an MF4 of decoded signals in two channel groups (its
        first three columns after the time, the rest), the second column stored as
        integers with a linear conversion (raw × 0.5)
"""
import json
import sys
from datetime import datetime, timedelta, timezone

import can
import numpy as np
from asammdf import MDF, Signal
from asammdf.blocks import v4_constants as v4c
from asammdf.blocks.source_utils import Source

EPOCH = datetime(1970, 1, 1, tzinfo=timezone.utc)
BUS = Source("CAN", "CAN", "", v4c.SOURCE_BUS, v4c.BUS_TYPE_CAN)


def bus_channel(msg):
    # python-can's channel numbers, from 0; MDF's from 1.
    digits = "".join(c for c in str(msg.channel) if c.isdigit())
    return int(digits or 0) + 1


def to_mf4(src, dst, compression):
    msgs = list(can.CanutilsLogReader(src))
    # Whole microseconds, as candump has them: no float rounding of the start.
    us = lambda m: round(m.timestamp * 1e6)
    start = us(msgs[0])
    kinds = {
        "CAN_DataFrame": [m for m in msgs if not m.is_remote_frame and not m.is_error_frame],
        "CAN_RemoteFrame": [m for m in msgs if m.is_remote_frame],
        "CAN_ErrorFrame": [m for m in msgs if m.is_error_frame],
    }
    mdf = MDF(version="4.10")
    for name, ms in kinds.items():
        if not ms:
            continue
        fields = [("BusChannel", "u1"), ("ID", "<u4"), ("IDE", "u1"), ("DLC", "u1"),
                  ("DataLength", "u1"), ("Dir", "u1")]
        if name == "CAN_DataFrame":
            fields += [("EDL", "u1"), ("BRS", "u1"), ("ESI", "u1"), ("DataBytes", "u1", (64,))]
        dtype = np.dtype([(f"{name}.{f[0]}",) + tuple(f[1:]) for f in fields])
        rec = np.zeros(len(ms), dtype=dtype)
        for k, m in enumerate(ms):
            r = rec[k]
            r[f"{name}.BusChannel"] = bus_channel(m)
            r[f"{name}.ID"] = 0 if m.is_error_frame else m.arbitration_id
            r[f"{name}.IDE"] = int(m.is_extended_id and not m.is_error_frame)
            n = 0 if m.is_error_frame else (m.dlc if m.is_remote_frame else len(m.data))
            r[f"{name}.DataLength"] = n
            if m.is_fd:
                r[f"{name}.DLC"] = can.util.len2dlc(n)
            else:
                r[f"{name}.DLC"] = n
            if name == "CAN_DataFrame":
                r[f"{name}.EDL"] = int(m.is_fd)
                r[f"{name}.BRS"] = int(m.bitrate_switch)
                r[f"{name}.ESI"] = int(m.error_state_indicator)
                r[f"{name}.DataBytes"][:n] = list(m.data)
        t = np.array([(us(m) - start) / 1e6 for m in ms])
        mdf.append(Signal(rec, t, name=name, source=BUS))
    mdf.header.start_time = EPOCH + timedelta(microseconds=start)
    mdf.save(dst, overwrite=True, compression={"none": 0, "deflate": 1, "transpose": 2}[compression])


def dump(src):
    mdf = MDF(src)
    start_us = (mdf.header.start_time - EPOCH) // timedelta(microseconds=1)
    out = []
    for name in ("CAN_DataFrame", "CAN_RemoteFrame", "CAN_ErrorFrame"):
        try:
            sig = mdf.get(name, raw=True)
        except Exception:
            continue
        s = sig.samples
        for k, t in enumerate(sig.timestamps):
            n = int(s[f"{name}.DataLength"][k])
            data = bytes(s[f"{name}.DataBytes"][k][:n]).hex() if f"{name}.DataBytes" in s.dtype.names else ""
            d = {
                "t_ns_after_start": round(float(t) * 1e9),
                "start_us": start_us,
                "kind": name,
                "channel": int(s[f"{name}.BusChannel"][k]),
                "id": int(s[f"{name}.ID"][k]),
                "ext": int(s[f"{name}.IDE"][k]),
                "dlc": int(s[f"{name}.DLC"][k]),
                "len": n,
                "data": data,
            }
            for f in ("EDL", "BRS", "ESI"):
                if f"{name}.{f}" in s.dtype.names:
                    d[f.lower()] = int(s[f"{name}.{f}"][k])
            out.append(d)
    out.sort(key=lambda d: d["t_ns_after_start"])
    for d in out:
        print(json.dumps(d))


def signals(src, dst):
    import csv
    with open(src) as f:
        rows = list(csv.reader(f))
    head, body = rows[0], np.array(rows[1:], dtype=float)
    t = body[:, 0]
    mdf = MDF(version="4.10")
    for cols in (range(1, 4), range(4, len(head))):
        sigs = []
        for c in cols:
            if c == 1:
                sigs.append(Signal((body[:, c] * 2).astype("<i4"), t, name=head[c],
                                   conversion={"a": 0.5, "b": 0.0}))
            else:
                sigs.append(Signal(body[:, c], t, name=head[c]))
        mdf.append(sigs)
    mdf.save(dst, overwrite=True)


if __name__ == "__main__":
    cmd = sys.argv[1]
    if cmd == "to-mf4":
        to_mf4(sys.argv[2], sys.argv[3], sys.argv[4] if len(sys.argv) > 4 else "none")
    elif cmd == "dump":
        dump(sys.argv[2])
    elif cmd == "signals":
        signals(sys.argv[2], sys.argv[3])
    else:
        sys.exit(f"unknown command {cmd}")
