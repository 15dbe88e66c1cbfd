"""The FMUs never make their host read or write freed memory.

pythonfmu's library destructor resets a shared_ptr that the C++ exit handlers had already
destroyed (an invalid read in ``finalizePythonInterpreter`` on every run under valgrind, and now
and then "corrupted double-linked list" at exit); :func:`sasa.fmi.native.make_exit_safe` repairs
that. And every FMU of one build shares the embedded package's modules, so a module must never
read files of an earlier FMU's extraction directory, which a host may have removed.

The checks, each in fresh processes so that the interpreter's exit is part of the test:

* one full lifecycle of each of the paper loop's FMUs (FMI 2.0 and FMI 3.0) under valgrind
  memcheck: no memory error with a frame in the FMUs' files; and, as a control that the check can
  fail, the same lifecycle with the repair switched off shows the invalid read;
* 200 lifecycles in fresh processes, the paper loop's FMUs of both versions, two at a time with a
  busy loop beside them: every process exits with status 0;
* ``fmpy.simulate_fmu`` on every ordered pair of all the FMUs in one process, each extraction removed
  before the next run; and two builds from different sources in one process each run their own
  code.

valgrind is installed by ``scripts/install-system-deps`` (run by ``.ci/run``); where it is
missing the valgrind tests skip, unless ``SASA_REQUIRE_VALGRIND=1`` (set by ``.ci/run``) makes
them fail.
"""
from __future__ import annotations

import itertools
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from sasa.fmi.registry import NAMES

HOSTS = Path(__file__).with_name("hosts")
LIFECYCLE = HOSTS / "lifecycle.py"
SEQUENCE = HOSTS / "sequence.py"
ERROR_CYCLES = HOSTS / "error_cycles.py"
COMPONENTS = ("SasaPlant", "SasaController", "SasaReference", "SasaMarkers", "SasaVoltage")
"""The paper loop's FMUs: the valgrind and fresh-process lifecycles (serial, the costly ones)."""
ALL_COMPONENTS = NAMES
"""Every FMU of the registry: the ordered pairs in one process."""
MEMORY_ERRORS = frozenset({"InvalidRead", "InvalidWrite", "InvalidFree", "MismatchedFree",
                           "InvalidMemPool", "Overlap", "UninitValue", "UninitCondition",
                           "SyscallParam"})
"""valgrind memcheck error kinds that count (leaks do not: the interpreter keeps its objects)."""


def _env(**extra: str) -> dict[str, str]:
    return {**os.environ, "OPENBLAS_NUM_THREADS": "1", **extra}


# --------------------------------------------------------------------------------------------
# valgrind memcheck

def _valgrind() -> str:
    exe = shutil.which("valgrind")
    if exe is None:
        if os.environ.get("SASA_REQUIRE_VALGRIND") == "1":
            pytest.fail("SASA_REQUIRE_VALGRIND=1 but valgrind is not installed "
                        "(scripts/install-system-deps installs it)")
        pytest.skip("valgrind is not installed (scripts/install-system-deps installs it)")
    return exe


def _errors_in(xml_file: Path, root: Path) -> tuple[list[str], dict[str, int]]:
    """Memory errors with a frame in a file under root (the FMUs' extraction), and all counts."""
    try:
        tree = ET.parse(xml_file).getroot()
    except (ET.ParseError, FileNotFoundError) as e:
        raise AssertionError(f"no complete valgrind report in {xml_file}: {e}") from e
    found, counts = [], {}
    for err in tree.findall("error"):
        kind = err.findtext("kind") or "?"
        counts[kind] = counts.get(kind, 0) + 1
        if kind not in MEMORY_ERRORS:
            continue
        frames = [(fr.findtext("fn") or "?", fr.findtext("obj") or "")
                  for stack in err.findall("stack") for fr in stack.findall("frame")]
        if any(obj.startswith(str(root)) for _, obj in frames):
            what = err.findtext("what") or err.findtext("xwhat/text") or ""
            found.append(f"{kind}: {what}\n    " + "\n    ".join(
                f"{fn} ({obj})" for fn, obj in frames[:8]))
    return found, counts


@pytest.fixture(scope="module")
def memcheck(fmu_dir, fmu3_dir, fmu_noshim_dir, tmp_path_factory) -> dict[str, tuple]:
    """Four valgrind runs, two at a time: lifecycles of all FMI 2.0 FMUs and of all FMI 3.0 FMUs;
    error/reset/free cycles of SasaPlant with and without the status shim; and the control
    (SasaReference FMI 2.0 with the repair off)."""
    exe = _valgrind()
    base = tmp_path_factory.mktemp("memcheck")
    plants = [fmu_dir / "SasaPlant.fmu", fmu_noshim_dir / "SasaPlant.fmu"]
    runs = {"fmi2": ([LIFECYCLE, "--fmi", 2, *(fmu_dir / f"{c}.fmu" for c in COMPONENTS)], {}),
            "fmi3": ([LIFECYCLE, "--fmi", 3, *(fmu3_dir / f"{c}.fmu" for c in COMPONENTS)], {}),
            "errors": ([ERROR_CYCLES, "--cycles", 4, *plants], {}),
            "control": ([LIFECYCLE, "--fmi", 2, fmu_dir / "SasaReference.fmu"],
                        {"SASA_EXIT_REPAIR": "0"})}

    def run(name):
        args, extra = runs[name]
        root = base / name       # every extraction of this run (TMPDIR: fmpy.extract's default)
        root.mkdir()
        xml = base / f"{name}.xml"
        keep = ["--unzip-root", root] if args[0] == LIFECYCLE else []   # keep the files
        cmd = [exe, "--tool=memcheck", "--leak-check=no", "--num-callers=40", "--xml=yes",
               f"--xml-file={xml}", sys.executable, *map(str, [args[0], *keep, *args[1:]])]
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=1800,
                           env=_env(PYTHONMALLOC="malloc", TMPDIR=str(root), **extra))
        return name, (p, *_errors_in(xml, root))

    with ThreadPoolExecutor(2) as ex:
        return dict(ex.map(run, runs))


@pytest.mark.serial
@pytest.mark.slow
@pytest.mark.parametrize("version", ["fmi2", "fmi3"])
def test_fmu_lifecycles_under_valgrind_have_no_memory_error_in_the_fmus(memcheck, version):
    p, found, counts = memcheck[version]
    assert p.returncode == 0 and "lifecycle ok: 5 FMUs" in p.stdout, (p.returncode, p.stdout,
                                                                      p.stderr[-3000:])
    assert not found, (f"{len(found)} memory errors with a frame in the FMUs (all kinds seen: "
                       f"{counts}):\n" + "\n".join(found[:10]))


@pytest.mark.serial
@pytest.mark.slow
def test_error_reset_free_cycles_under_valgrind_have_no_memory_error_in_the_fmus(memcheck):
    """With the status shim (fmi2Error) and without it (fmi2Fatal / fmi2Discard: the no-compiler
    fallback, whose shell balances pythonfmu's spurious reference releases)."""
    p, found, counts = memcheck["errors"]
    assert p.returncode == 0 and "errors ok: [[3], [2, 4]]" in p.stdout, (
        p.returncode, p.stdout, p.stderr[-3000:])
    assert not found, (f"{len(found)} memory errors with a frame in the FMUs (all kinds seen: "
                       f"{counts}):\n" + "\n".join(found[:10]))


@pytest.mark.serial
@pytest.mark.slow
def test_valgrind_check_finds_the_exit_fault_when_the_repair_is_off(memcheck):
    """The control: without sasa.fmi.native.make_exit_safe, pythonfmu's library destructor reads
    the freed PyState block at exit."""
    p, found, counts = memcheck["control"]
    assert "lifecycle ok: 1 FMUs" in p.stdout, (p.returncode, p.stdout, p.stderr[-3000:])
    assert any(f.startswith("InvalidRead") and "finalizePythonInterpreter" in f for f in found), (
        counts, found[:5])


# --------------------------------------------------------------------------------------------
# many fresh processes

@pytest.mark.serial
@pytest.mark.slow
def test_200_lifecycles_in_fresh_processes_under_load_all_exit_with_status_0(fmu_dir, fmu3_dir):
    jobs = [(fmi, d / f"{c}.fmu") for _ in range(20) for fmi, d in ((2, fmu_dir), (3, fmu3_dir))
            for c in COMPONENTS]
    assert len(jobs) == 200

    def run(job):
        fmi, path = job
        p = subprocess.run([sys.executable, str(LIFECYCLE), "--fmi", str(fmi), str(path)],
                           capture_output=True, text=True, timeout=300, env=_env())
        return fmi, path.name, p.returncode, p.stdout, p.stderr

    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])   # the other core
    try:
        with ThreadPoolExecutor(2) as ex:
            results = list(ex.map(run, jobs))
    finally:
        busy.kill()
        busy.wait()
    bad = [r for r in results if r[2] != 0 or "lifecycle ok: 1 FMUs" not in r[3]]
    assert not bad, (f"{len(bad)} of {len(results)} processes ended abnormally:\n" + "\n".join(
        f"FMI {fmi} {name}: exit {rc}: {err.strip()[-400:]}" for fmi, name, rc, _, err in bad[:10]))


# --------------------------------------------------------------------------------------------
# FMUs one after another in one process

def de_bruijn_pairs(k: int) -> list[int]:
    """A sequence of k*k + 1 symbols 0..k-1 whose consecutive pairs are every ordered pair once."""
    seq, a = [], [0] * (k * 2)

    def db(t, p):   # the classic recursive construction (Ruskey), order 2
        if t > 2:
            if 2 % p == 0:
                seq.extend(a[1:p + 1])
        else:
            a[t] = a[t - p]
            db(t + 1, p)
            for j in range(a[t - p] + 1, k):
                a[t] = j
                db(t + 1, t)

    db(1, 1)
    return seq + seq[:1]


def test_de_bruijn_sequence_covers_every_ordered_pair():
    seq = de_bruijn_pairs(5)
    pairs = list(zip(seq, seq[1:]))
    assert len(seq) == 26 and sorted(pairs) == sorted(itertools.product(range(5), repeat=2))


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
def test_simulate_fmu_on_every_ordered_pair_in_one_process(fmu_dir, fmu3_dir, version):
    """fmpy.simulate_fmu removes each run's extraction directory; the next FMU (of the same build,
    sharing the embedded package's modules) must not need anything from it."""
    d = fmu_dir if version == 2 else fmu3_dir
    order = [str(d / f"{ALL_COMPONENTS[i]}.fmu") for i in de_bruijn_pairs(len(ALL_COMPONENTS))]
    assert len(order) == len(ALL_COMPONENTS) ** 2 + 1
    p = subprocess.run([sys.executable, str(SEQUENCE), *order], capture_output=True, text=True,
                       timeout=600, env=_env())
    assert p.returncode == 0, (p.returncode, p.stdout[-2000:], p.stderr[-3000:])
    assert p.stdout.count("run ok") == len(order), p.stdout


@pytest.mark.slow
def test_two_builds_from_different_sources_in_one_process_each_run_their_own_code(
        fmu_dir, tmp_path):
    """A second build from a copy of the package whose reference profile is doubled: loaded in
    one process with the first, each SasaReference gives its own profile."""
    import sasa
    src = tmp_path / "src"
    shutil.copytree(Path(sasa.__file__).parent, src / "sasa",
                    ignore=shutil.ignore_patterns("__pycache__", "*.so"))
    traj = src / "sasa" / "trajectory.py"
    traj.write_text(traj.read_text() + '''

_unscaled_call = Trajectory.__call__


def _doubled_call(self, t):   # test build (tests/test_host_safety.py): twice the profile
    return tuple(2.0 * x for x in _unscaled_call(self, t))


Trajectory.__call__ = _doubled_call
''')
    out = tmp_path / "fmus_b"
    p = subprocess.run([sys.executable, "-c", "import sys; from sasa.fmi.build import build_fmus; "
                        "build_fmus(sys.argv[1], quiet=True)", str(out)], capture_output=True,
                       text=True, timeout=600, env=_env(PYTHONPATH=str(src)), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    a, b = fmu_dir / "SasaReference.fmu", out / "SasaReference.fmu"
    p = subprocess.run([sys.executable, str(SEQUENCE), "--print", "theta_d", str(a), str(b),
                        str(a), str(b)], capture_output=True, text=True, timeout=600, env=_env())
    assert p.returncode == 0, (p.stdout, p.stderr[-3000:])
    values = [float(line.split()[-1]) for line in p.stdout.splitlines()
              if line.startswith("theta_d")]
    assert len(values) == 4 and values[0] != 0.0, p.stdout
    assert values[0] == values[2] and values[1] == values[3], values
    assert values[1] == pytest.approx(2.0 * values[0], rel=1e-12), values
