"""fmpy.simulate_fmu on each FMU given, one after another, in this one process.

    python sequence.py [--print VAR] FMU...

simulate_fmu extracts each FMU to a new temporary directory and removes it after the run, so a
later FMU of the same build (whose embedded package shares this process's modules with the
earlier ones) must not need the earlier extraction. Each run is 0.02 s in steps of
0.01 s; prints "run ok <file>" per run and, with --print, "VAR <value at the end>".
"""
from __future__ import annotations

import argparse
import math
import sys

from fmpy import simulate_fmu


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--print", dest="var", default=None)
    ap.add_argument("fmus", nargs="+")
    a = ap.parse_args(argv)
    for path in a.fmus:
        result = simulate_fmu(path, stop_time=0.02, output_interval=0.01)
        last = result[-1]
        bad = [n for n in result.dtype.names if isinstance(last[n], float) and not math.isfinite(last[n])]
        if bad:
            raise SystemExit(f"{path}: non-finite outputs {bad}")
        if a.var is not None:
            print(f"{a.var} {float(last[a.var])!r}")
        print(f"run ok {path}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
