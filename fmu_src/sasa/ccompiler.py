"""The system C compiler, for the two small C libraries sasa builds (the plant kernel,
:mod:`sasa.stepper_kernel`, and the FMU status shim, :mod:`sasa.fmi.native`)."""
from __future__ import annotations

import os
import shlex
import shutil


def find_compiler() -> list[str] | None:
    """The C compiler command: $CC if set, else the first of cc, gcc, clang on PATH (or None)."""
    cc = os.environ.get("CC", "").strip()
    if cc:
        cmd = shlex.split(cc)
        if shutil.which(cmd[0]):
            return cmd
        return None
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return [path]
    return None
