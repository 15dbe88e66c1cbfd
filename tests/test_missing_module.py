"""A pythonfmu FMU in a host whose Python lacks scipy fails cleanly and says why.

A pythonfmu FMU runs in the host's own Python. The host here is ``fmpy simulate`` in a venv that
has FMPy and numpy but no scipy (made offline from this interpreter's packages:
:func:`make_venv_without`). Every pythonfmu FMU (FMI 2.0 and FMI 3.0), 20 fresh processes each:

* every process exits with FMPy's error status 1, never by a signal (before: FMI 2.0 hosts now
  and then aborted at exit with "corrupted double-linked list", FMI 3.0 hosts segfaulted in
  pythonfmu3 every time);
* the host's logger shows, without debug logging, a line at error level (FMI 2.0: ERROR, from
  the status shim) or above (FMI 3.0: FATAL, from pythonfmu3) naming the missing module scipy.

And, under valgrind memcheck, one such failing run of an FMI 2.0 FMU has no invalid read in
``finalizePythonInterpreter``: the slave script installs the exit-time repair
(:func:`sasa.fmi.native.prepare_slave`) before it imports anything that can fail.
"""
from __future__ import annotations

import importlib.metadata as md
import os
import re
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from sasa.fmi.registry import NAMES

RUNS = 20
"""Fresh host processes per FMU."""
_MODULE_LINE = re.compile(r"^\[(ERROR|FATAL)\] (?:.*\n)??.*no module named 'scipy'", re.MULTILINE)
"""A log line of the host (FMPy prints "[STATUS] message") at error level or above naming scipy
(pythonfmu3's fatal message has the exception on its second line)."""


def _requirements(dist: md.Distribution) -> list[str]:
    """The names of a distribution's unconditional requirements."""
    names = []
    for req in dist.requires or []:
        if ";" in req and "extra" in req.split(";", 1)[1]:
            continue
        names.append(re.split(r"[ ;<>=!~\[(]", req.strip(), maxsplit=1)[0])
    return names


def make_venv_without(out: Path, roots: tuple[str, ...], missing: str) -> Path:
    """A venv at ``out`` holding the installed distributions ``roots`` and their requirements,
    linked from this interpreter's site-packages (no download, no build), and not ``missing``;
    return its python. Raises RuntimeError when that cannot be made here."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(out)], check=True,
                   capture_output=True, timeout=120)
    site = next(out.glob("lib/python*/site-packages"))
    seen, todo = set(), list(roots)
    while todo:
        name = todo.pop()
        key = re.sub(r"[-_.]+", "-", name).lower()
        if key in seen:
            continue
        seen.add(key)
        if key == missing:
            raise RuntimeError(f"{missing} is a requirement of {roots}")
        try:
            dist = md.distribution(name)
        except md.PackageNotFoundError:
            continue   # an optional or platform-specific requirement that is not installed
        tops = {f.parts[0] for f in dist.files or []
                if f.parts[0] not in ("..", "__pycache__") and not f.parts[0].endswith(".pth")}
        for top in tops:
            src = Path(dist.locate_file(top))
            if src.exists() and not (site / top).exists():
                (site / top).symlink_to(src)
        todo.extend(_requirements(dist))
    python = out / "bin" / "python"
    probe = subprocess.run([str(python), "-c", "import importlib.util, fmpy, numpy; "
                            f"print(importlib.util.find_spec({missing!r}) is None)"],
                           capture_output=True, text=True, timeout=120)
    if probe.returncode != 0 or probe.stdout.strip() != "True":
        raise RuntimeError(f"the venv does not import fmpy and numpy without {missing}: "
                           f"{probe.stderr.strip()[-500:]}")
    return python


@pytest.fixture(scope="module")
def python_without_scipy(tmp_path_factory) -> Path:
    try:
        return make_venv_without(tmp_path_factory.mktemp("noscipy") / "venv", ("fmpy", "numpy"),
                                 "scipy")
    except (RuntimeError, OSError, subprocess.SubprocessError) as e:
        pytest.skip(f"cannot make a venv with fmpy and numpy but without scipy here: {e}")


def simulate_runs(python: Path, fmus: list[Path], runs: int, tmp: Path,
                  env_extra: dict[str, str] | None = None) -> list[tuple[str, int, str]]:
    """``fmpy simulate`` on each FMU ``runs`` times in fresh processes, two at a time; return
    (FMU, exit status, stdout + stderr) per run (a negative status: killed by that signal)."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "TMPDIR": str(tmp), **(env_extra or {})}
    env.pop("PYTHONPATH", None)

    def run(fmu: Path):
        p = subprocess.run([str(python), "-m", "fmpy", "simulate", str(fmu)], capture_output=True,
                           text=True, timeout=300, env=env, cwd=tmp)
        return f"{fmu.parent.name}/{fmu.name}", p.returncode, p.stdout + p.stderr

    with ThreadPoolExecutor(2) as ex:
        return list(ex.map(run, [f for f in fmus for _ in range(runs)]))


@pytest.mark.slow
def test_fmpy_simulate_without_scipy_fails_cleanly_and_names_scipy(
        python_without_scipy, fmu_dir, fmu3_dir, tmp_path):
    fmus = [d / f"{c}.fmu" for d in (fmu_dir, fmu3_dir) for c in NAMES]
    t0 = time.perf_counter()
    results = simulate_runs(python_without_scipy, fmus, RUNS, tmp_path)
    wall = time.perf_counter() - t0
    print(f"{len(results)} runs of fmpy simulate in {wall:.1f} s wall")
    assert len(results) == RUNS * 2 * len(NAMES)
    signalled = [(f, rc, out[-600:]) for f, rc, out in results if rc < 0 or rc > 128]
    assert not signalled, f"{len(signalled)} runs ended by a signal: {signalled[:5]}"
    wrong = [(f, rc, out[-600:]) for f, rc, out in results
             if rc != 1 or "Failed to instantiate" not in out or not _MODULE_LINE.search(out)]
    assert not wrong, f"{len(wrong)} runs without a clean failure naming scipy: {wrong[:3]}"
    fmi2 = [out for f, _, out in results if f.startswith(fmu_dir.name + "/")]
    assert all(re.search(r"^\[ERROR\] Sasa\w+: .*no module named 'scipy'", out, re.MULTILINE)
               for out in fmi2)


@pytest.mark.slow
def test_without_the_status_shim_the_reason_goes_to_stderr(python_without_scipy, fmu_noshim_dir,
                                                          tmp_path):
    """An FMI 2.0 FMU built without the shim (no C compiler) has no channel to the host's
    logger at instantiation: the script prints the reason on stderr; the host still fails
    cleanly."""
    results = simulate_runs(python_without_scipy, [fmu_noshim_dir / "SasaPlant.fmu"], 2, tmp_path)
    for _, rc, out in results:
        assert rc == 1 and "Failed to instantiate" in out, (rc, out[-1000:])
        assert re.search(r"^\[ERROR\] SasaPlant: .*no module named 'scipy'", out, re.MULTILINE), out


def _valgrind() -> str:
    exe = shutil.which("valgrind")
    if exe is None:
        if os.environ.get("SASA_REQUIRE_VALGRIND") == "1":
            pytest.fail("SASA_REQUIRE_VALGRIND=1 but valgrind is not installed "
                        "(scripts/install-system-deps installs it)")
        pytest.skip("valgrind is not installed (scripts/install-system-deps installs it)")
    return exe


@pytest.mark.serial
@pytest.mark.slow
@pytest.mark.parametrize("repair", ["1", "0"])
def test_failed_import_under_valgrind_reads_no_freed_memory_at_exit(
        python_without_scipy, fmu_dir, tmp_path, repair):
    """With the repair (the default) no invalid read in finalizePythonInterpreter; with it off
    (SASA_EXIT_REPAIR=0, the control) the same run shows it."""
    import xml.etree.ElementTree as ET

    exe = _valgrind()
    xml = tmp_path / "memcheck.xml"
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "PYTHONMALLOC": "malloc",
           "TMPDIR": str(tmp_path), "SASA_EXIT_REPAIR": repair}
    env.pop("PYTHONPATH", None)
    # --undef-value-errors=no: only addressability matters here (the invalid read); without it
    # the interpreter's uninitialised-value reports make a 100 MB report and a slow run
    p = subprocess.run([exe, "--tool=memcheck", "--leak-check=no", "--undef-value-errors=no",
                        "--num-callers=40", "--xml=yes", f"--xml-file={xml}",
                        str(python_without_scipy), "-m", "fmpy",
                        "simulate", str(fmu_dir / "SasaReference.fmu")],
                       capture_output=True, text=True, timeout=1800, env=env, cwd=tmp_path)
    assert p.returncode == 1 and _MODULE_LINE.search(p.stdout), (p.returncode, p.stdout,
                                                                 p.stderr[-2000:])
    reads = [err for err in ET.parse(xml).getroot().findall("error")
             if err.findtext("kind") == "InvalidRead"
             and any(fr.findtext("fn") == "finalizePythonInterpreter" for fr in err.iter("frame"))]
    assert (len(reads) == 0) if repair == "1" else (len(reads) >= 1), len(reads)


def test_slave_scripts_repair_first_with_the_standard_library_only():
    """The generated script's first import is sasa.fmi.native, which needs neither numpy nor
    scipy: the repair and the failure report run in a host that lacks them."""
    from sasa.fmi.build import _script

    for version in (2, 3):
        text = _script("SasaPlant", "pkg_x", {"N": 4, "n": 2, "M": 6}, version)
        code = [line for line in text.splitlines() if line and not line.startswith(("#", '"'))]
        assert code[0] == "from pkg_x.fmi import native as _native", text
        assert code[1] == "_RESOURCES = _native.prepare_slave(__file__, 'SasaPlant')", text
        assert code[2] == "try:" and code[4].startswith("except Exception"), text
    p = subprocess.run([sys.executable, "-c", "import sys, sasa.fmi.native; "
                        "print(sorted({'numpy', 'scipy'} & set(sys.modules)))"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and p.stdout.strip() == "[]", (p.stdout, p.stderr)


def test_import_failure_message_names_the_missing_module_and_what_the_host_needs():
    from sasa.fmi import native

    try:
        import scipy_missing_here  # noqa: F401
    except ImportError as e:
        msg = native.import_failure_message("SasaPlant", e)
    assert msg.startswith("SasaPlant: ") and "no module named 'scipy_missing_here'" in msg
    assert "numpy and scipy" in msg and sys.version.split()[0] in msg
    slave = native.unavailable_slave(object, msg)
    with pytest.raises(ImportError, match="scipy_missing_here"):
        slave(instance_name="x")
