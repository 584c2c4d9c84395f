"""python-can as the independent reader and writer of Vector ASC and BLF for
tests/log_formats.rs.

  pycan.py to-asc IN.log OUT.asc   candump log -> ASC, written by python-can
  pycan.py to-blf IN.log OUT.blf   candump log -> BLF (4 KiB containers, so a log of a
                                   few seconds spans many), written by python-can
  pycan.py dump IN.asc|IN.blf      ASC or BLF read by python-can -> one JSON object per
                                   frame

Times are UTC (TZ=UTC is set by the caller: python-can reads and writes ASC dates in
local time)."""
import json
import sys

import can


def to_asc(src, dst):
    with can.ASCWriter(dst) as w:
        for msg in can.CanutilsLogReader(src):
            w.on_message_received(msg)


def to_blf(src, dst):
    with can.BLFWriter(dst, max_container_size=4096) as w:
        for msg in can.CanutilsLogReader(src):
            w.on_message_received(msg)


def dump(src):
    if src.endswith(".blf"):
        reader = can.BLFReader(src)
    else:
        reader = can.ASCReader(src, relative_timestamp=False)
    for m in reader:
        print(json.dumps({
            "t_us": round(m.timestamp * 1e6),
            "id": m.arbitration_id,
            "ext": m.is_extended_id,
            "remote": m.is_remote_frame,
            "error": m.is_error_frame,
            "fd": m.is_fd,
            "brs": m.bitrate_switch,
            "esi": m.error_state_indicator,
            "dlc": m.dlc,
            "data": bytes(m.data).hex(),
            "channel": m.channel,
        }))


if __name__ == "__main__":
    cmd = sys.argv[1]
    if cmd == "to-asc":
        to_asc(sys.argv[2], sys.argv[3])
    elif cmd == "to-blf":
        to_blf(sys.argv[2], sys.argv[3])
    elif cmd == "dump":
        dump(sys.argv[2])
    else:
        sys.exit(f"unknown command {cmd}")
