"""Write nanopos_cli/physics/ziggurat_tables.py: numpy's ziggurat tables for its standard
normal (ki_double, wi_double, fi_double of numpy/random/src/distributions/ziggurat_constants.h,
BSD-3-Clause), read from the installed numpy's compiled generator by their symbols (needs
``nm``).  physics/normal_draws.py checks its draws against numpy's own before it uses them.

    python docs/ziggurat_tables.py
"""

from __future__ import annotations

import glob
import os
import struct
import subprocess
from pathlib import Path

import numpy as np

NAMES = ("ki_double", "wi_double", "fi_double")
OUT = Path(__file__).resolve().parent.parent / "nanopos_cli" / "physics" / "ziggurat_tables.py"


def _tables() -> dict:
    lib = glob.glob(os.path.join(os.path.dirname(np.__file__), "random", "_generator*.so"))[0]
    addr = {}
    for line in subprocess.run(["nm", lib], capture_output=True, text=True,
                               check=True).stdout.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[2] in NAMES:
            addr[parts[2]] = int(parts[0], 16)
    data = Path(lib).read_bytes()
    shoff = struct.unpack_from("<Q", data, 0x28)[0]
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    sections = [struct.unpack_from("<IIQQQQ", data, shoff + i * shentsize)[3:6]
                for i in range(shnum)]

    def read(a, dtype):
        for start, offset, size in sections:
            if start and start <= a < start + size:
                return np.frombuffer(data, dtype=dtype, count=256, offset=offset + a - start)
        raise LookupError(a)
    return {"ki": read(addr["ki_double"], "<u8"), "wi": read(addr["wi_double"], "<f8"),
            "fi": read(addr["fi_double"], "<f8")}


def main() -> None:
    t = _tables()

    def rows(values, fmt):
        items = [fmt(v) for v in values]
        return "\n".join("    " + ", ".join(items[i:i + 4]) + "," for i in range(0, 256, 4))
    OUT.write_text(
        '"""numpy\'s ziggurat tables for its standard normal (numpy ' + np.__version__ +
        ",\nnumpy/random/src/distributions/ziggurat_constants.h, BSD-3-Clause), as\n"
        'docs/ziggurat_tables.py read them from its compiled generator."""\n\n'
        f"KI = (\n{rows(t['ki'], lambda v: hex(int(v)))}\n)\n\n"
        f"WI = (\n{rows(t['wi'], lambda v: repr(float.fromhex(float(v).hex())))}\n)\n\n"
        f"FI = (\n{rows(t['fi'], lambda v: repr(float(v)))}\n)\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
