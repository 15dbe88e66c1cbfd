"""The header every benchmark prints first: the command that made the figures, and where and when.

A measurement in docs/measurements/ quotes this header, so that the command regenerates its table.
"""
from __future__ import annotations

import os
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _cpu_model() -> str:
    """The CPU model name from /proc/cpuinfo (Linux), else the platform's processor string."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _commit() -> str:
    """The short commit of the work tree, '+' appended when it has uncommitted changes."""
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                             text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                               capture_output=True, text=True, check=True).stdout.strip()
        return rev + ("+" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def header() -> str:
    """'# command: ...' and '# date, machine, load, commit' lines for the running benchmark."""
    script = Path(sys.argv[0])
    try:
        script = script.resolve().relative_to(ROOT)
    except ValueError:
        pass
    blas = os.environ.get("OPENBLAS_NUM_THREADS")
    cmd = " ".join(shlex.quote(a) for a in [str(script), *sys.argv[1:]])
    prefix = f"OPENBLAS_NUM_THREADS={blas} " if blas else ""
    load = " / ".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "n/a"
    return (f"# command: {prefix}.venv/bin/python {cmd}\n"
            f"# {time.strftime('%Y-%m-%d %H:%M')}, {_cpu_model()}, {os.cpu_count()} cores, "
            f"{platform.system()} {platform.machine()}, Python {platform.python_version()}, "
            f"load average {load} (1/5/15 min), commit {_commit()}")


def print_header() -> None:
    """Print :func:`header` (flushed, before the first figure)."""
    print(header(), flush=True)
