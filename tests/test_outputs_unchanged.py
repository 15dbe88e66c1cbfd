"""The FMU outputs over the first 0.1 s of the paper slew are bit-identical to a recorded result file.

``tests/data/paper_slew_0.1s.avx2.csv`` holds every output of every FMU of
``scenarios/paper/slewing_cfg1_delta0.5.toml`` (Gauss-Seidel, 5e-5 s), every 10th communication
point, written with 17 significant digits (an exact round trip). A change that moves any output by
one unit in the last place fails here: regenerate the file only for a change meant to alter
results (``python tests/test_outputs_unchanged.py --record``), and say so in its commit.

The recorded outputs include the plant's momentum projection (``sasa.stepper``: each step ends
on the invariant I = m11 theta_dot + 2 C . eta_dot + b theta), which moves the outputs by
round-off only against a plant without it (theta by 9.7e-17 rad over these 0.1 s; any column by
at most 1.5e-12 of its largest value; the angular momentum column is round-off, about 1e-20).

The last bits depend on the CPU's vector instructions (numpy's SIMD loops and OpenBLAS pick their
kernels at run time). The file was recorded on an AMD EPYC without AVX-512 (numpy's AVX2 loops);
on such a machine the test compares bit for bit. Elsewhere (an AVX-512 machine) it compares each
column to 1e-9 of the column's largest value plus 1e-15 (the angular momentum column is
round-off, about 1e-20 kg m^2/s): the two kinds of machine differ by at most 2.7e-11 in any
column (measured on both), while a change of the physics moves far more digits. (No AVX-512 file
is recorded: that needs an AVX-512 machine.)
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from sasa.cosim.master import run_scenario
from sasa.cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = Path(__file__).with_name("data") / "paper_slew_0.1s.avx2.csv"
RECORDED_KIND = "avx2"       # the SIMD kind of the machine that recorded REFERENCE
CROSS_KIND_RTOL = 1e-9       # elsewhere: per column, relative to the column's largest |value|,
CROSS_KIND_ATOL = 1e-15      # plus this (SI units): plant.angular_momentum is round-off (~1e-20)
APPENDED_SINCE_RECORDING = ["plant.V_applied[1]", "plant.V_applied[2]"]
"""Outputs the FMUs gained after REFERENCE was recorded (the plant's echo of its held voltage)."""


def simd_kind() -> str:
    """"avx512" where numpy dispatches AVX-512 (Skylake-X set) loops, else "avx2"."""
    from numpy._core._multiarray_umath import __cpu_features__ as features
    return "avx512" if features.get("AVX512_SKX") else "avx2"


def paper_slew_outputs(build_dir: Path) -> tuple[list[str], np.ndarray]:
    """Every output of every instance over [0, 0.1] s, every 10th point of the 5e-5 s grid."""
    sc = load_scenario(ROOT / "scenarios" / "paper" / "slewing_cfg1_delta0.5.toml",
                       build_dir=build_dir)
    record = [f"{name}.{v.name}" for name, inst in sc.instances.items() for v in inst.outputs()]
    sc = dataclasses.replace(sc, stop=0.1, n_steps=2000, record=record, record_every=10)
    res = run_scenario(sc, progress=False)
    assert res.ok, res
    return list(res.columns), np.asarray(res.data)


def test_paper_slew_outputs_are_bit_identical_to_the_recorded_file(fmu_dir):
    with open(REFERENCE) as f:
        columns = f.readline().strip().split(",")
    expected = np.loadtxt(REFERENCE, delimiter=",", skiprows=1, ndmin=2)
    got_columns, got = paper_slew_outputs(fmu_dir)
    # outputs appended to the variable lists after the recording (value references are
    # append-only): compared for their presence only, every recorded one bit for bit
    assert [c for c in got_columns if c not in columns] == APPENDED_SINCE_RECORDING
    got = got[:, [got_columns.index(c) for c in columns]]
    assert got.shape == expected.shape == (201, len(columns))
    if simd_kind() == RECORDED_KIND:
        differ = [c for j, c in enumerate(columns) if not np.array_equal(got[:, j], expected[:, j])]
    else:
        scale = np.max(np.abs(expected), axis=0)
        differ = [c for j, c in enumerate(columns)
                  if not np.all(np.abs(got[:, j] - expected[:, j])
                                <= CROSS_KIND_RTOL * scale[j] + CROSS_KIND_ATOL)]
    assert not differ, {c: float(np.max(np.abs(got[:, columns.index(c)] -
                                                expected[:, columns.index(c)])))
                        for c in differ}


def record(path: Path = REFERENCE) -> None:
    """Write the result file from the FMUs of this checkout (built into a temporary directory)."""
    import tempfile

    from sasa.fmi.build import build_fmus
    if simd_kind() != RECORDED_KIND:
        raise SystemExit(f"this machine is {simd_kind()}; {path.name} is the {RECORDED_KIND} file")
    with tempfile.TemporaryDirectory() as d:
        build_fmus(Path(d), quiet=True)
        columns, data = paper_slew_outputs(Path(d))
    rows = [",".join(columns)] + [",".join(f"{x:.17g}" for x in row) for row in data]
    path.write_text("\n".join(rows) + "\n")
    print(f"{path}: {data.shape[0]} rows x {data.shape[1]} columns")


if __name__ == "__main__":
    import sys
    if sys.argv[1:] != ["--record"]:
        raise SystemExit("usage: python tests/test_outputs_unchanged.py --record")
    record()
