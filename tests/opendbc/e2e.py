#!/usr/bin/env python3
"""opendbc's side of tests/e2e_opendbc.rs: frames packed by opendbc's own CANPacker
(with its checksums and counters), the frames captured from real cars in opendbc's
test_checksums.py, and opendbc's table of VW data IDs. Needs the opendbc 0.3.1 wheel
on PYTHONPATH (tests/setup.sh) and its dependencies.

  e2e.py pack DBC MESSAGE N SEED   N frames of MESSAGE (* = every message with a
                                   checksum), random signal values: "NAME ADDR HEX"
  e2e.py captures                  JSON: the VW MQB captures and the Honda known checksums
  e2e.py vw-data-ids               JSON: address -> the 16 data IDs
  e2e.py verify DBC LOG            every frame of a candump LOG that DBC gives a
                                   checksum: opendbc's checksum function agrees, and
                                   each COUNTER advances by one; prints the counts
"""
import ast
import json
import random
import sys
from pathlib import Path

import opendbc
from opendbc.can import CANPacker
from opendbc.can.packer import set_value
from opendbc.can.parser import get_raw_value
from opendbc.can.dbc import DBC, SignalType


def pack(dbc_name, msg_name, n, seed):
    rng = random.Random(seed)
    packer = CANPacker(dbc_name)
    dbc = DBC(dbc_name)
    if msg_name == "*":  # every message opendbc computes a checksum for
        names = [m.name for m in dbc.msgs.values()
                 if any(s.type > SignalType.COUNTER and s.calc_checksum for s in m.sigs.values())]
    else:
        names = [msg_name]
    for name in sorted(names):
        pack_one(packer, dbc.name_to_msg[name], n, rng)


def pack_one(packer, msg, n, rng):
    for _ in range(n):
        values = {}
        for name, sig in msg.sigs.items():
            if sig.type > SignalType.COUNTER:
                continue  # the checksum is the packer's to compute
            raw = rng.randrange(1 << sig.size)
            if sig.is_signed and raw >= 1 << (sig.size - 1):
                raw -= 1 << sig.size
            values[name] = raw * sig.factor + sig.offset
        addr, data, _ = packer.make_can_msg(msg.name, 0, values)
        print("%s %X %s" % (msg.name, addr, data.hex().upper()))


def captures():
    src = Path(opendbc.__file__).parent / "can" / "tests" / "test_checksums.py"
    tree = ast.parse(src.read_text())
    vw, honda = [], {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                and node.func.attr == "verify_volkswagen_mqb_crc":
            name, addr, frames = (ast.literal_eval(a) for a in node.args[:3])
            kw = {k.arg: ast.literal_eval(k.value) for k in node.keywords}
            vw.append({"dbc": "vw_mqb", "message": name, "address": addr,
                       "counter": kw.get("counter_field", "COUNTER"),
                       "frames": [f.hex().upper() for f in frames]})
        if isinstance(node, ast.FunctionDef) and node.name == "test_honda_checksum":
            for st in node.body:
                if isinstance(st, ast.Assign) and isinstance(st.targets[0], ast.Name):
                    try:
                        honda[st.targets[0].id] = ast.literal_eval(st.value)
                    except ValueError:
                        pass
    # The Honda test packs these values and knows the checksums the car sends.
    dbc = "honda_civic_hatchback_ex_2017_can_generated"
    packer = CANPacker(dbc)
    frames = []
    for _ in honda["checksum_std"]:
        for m in ("LKAS_HUD", "LKAS_HUD_A"):
            addr, data, _ = packer.make_can_msg(m, 0, honda["values"])
            frames.append({"message": m, "address": addr, "data": data.hex().upper()})
    print(json.dumps({"vw_mqb": vw, "honda": {"dbc": dbc, "frames": frames,
                      "checksum_std": honda["checksum_std"], "checksum_ext": honda["checksum_ext"]}}))


def vw_data_ids():
    from opendbc.car.volkswagen.mqbcan import VOLKSWAGEN_MQB_MEB_CONSTANTS
    print(json.dumps({str(a): v for a, v in VOLKSWAGEN_MQB_MEB_CONSTANTS.items()}))


def verify(dbc_name, log):
    import re
    dbc = DBC(dbc_name)
    n, bad, last = 0, [], {}
    for line in open(log):
        m = re.match(r"^\((\S+)\) (\S+) ([0-9A-F]+)(?:##[0-9A-F]|#)([0-9A-F]*)", line)
        if not m:
            continue
        addr = int(m.group(3), 16)
        data = bytearray.fromhex(m.group(4))
        msg = dbc.addr_to_msg.get(addr)
        if msg is None:
            continue
        chk = next((s for s in msg.sigs.values() if s.type > SignalType.COUNTER and s.calc_checksum), None)
        if chk is None:
            continue
        got = get_raw_value(data, chk)
        zeroed = bytearray(data)
        set_value(zeroed, chk, 0)
        want = chk.calc_checksum(addr, chk, zeroed)
        n += 1
        if got != want:
            bad.append("%s: checksum %d, opendbc says %d" % (line.strip(), got, want))
        ctr = msg.sigs.get("COUNTER")
        if ctr is not None:
            c = get_raw_value(data, ctr)
            if addr in last and c != (last[addr] + 1) % (1 << ctr.size):
                bad.append("%s: counter %d after %d" % (line.strip(), c, last[addr]))
            last[addr] = c
    for b in bad[:10]:
        print("BAD", b)
    print("%d frames with an opendbc checksum: %s" % (n, "all agree" if not bad else "%d errors" % len(bad)))
    sys.exit(1 if bad or n == 0 else 0)


if __name__ == "__main__":
    cmd = sys.argv[1]
    if cmd == "pack":
        pack(sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5]))
    elif cmd == "captures":
        captures()
    elif cmd == "verify":
        verify(sys.argv[2], sys.argv[3])
    elif cmd == "vw-data-ids":
        vw_data_ids()
    else:
        sys.exit("unknown command " + cmd)
