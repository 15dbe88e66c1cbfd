"""The FMU outputs over the first 0.1 s of the paper slew are bit-identical to a result file
recorded before the co-simulation layer was restructured (issue 16).

``tests/data/paper_slew_0.1s.csv`` holds every output of every FMU of
``scenarios/paper/slewing_cfg1_delta0.5.toml`` (Gauss-Seidel, 5e-5 s), every 10th communication
point, written with 17 significant digits (an exact round trip), by the code at commit 1ed5c94
(the physics and FMUs of ecd8074 with the issue-12 repair, which changes no value). A change that
moves any output by one unit in the last place fails here: regenerate the file only for a change
meant to alter results, and say so in its commit.

The last bits depend on the CPU's vector instructions (numpy's SIMD loops and OpenBLAS pick their
kernels at run time): the file above was recorded on an AVX-512 machine;
``tests/data/paper_slew_0.1s.avx2.csv`` holds the same run by the same code (commit c789b03,
outputs unchanged since 1ed5c94 on AVX-512) recorded on an AMD EPYC without AVX-512 on
2026-12-17. The two differ by at most 2.7e-11 (absolute, in any column). The test compares with
the file of the machine's kind, bit for bit.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from sasa.cosim.master import run_scenario
from sasa.cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
REFERENCES = {"avx512": Path(__file__).with_name("data") / "paper_slew_0.1s.csv",
              "avx2": Path(__file__).with_name("data") / "paper_slew_0.1s.avx2.csv"}


def simd_kind() -> str:
    """"avx512" where numpy dispatches AVX-512 (Skylake-X set) loops, else "avx2"."""
    from numpy._core._multiarray_umath import __cpu_features__ as features
    return "avx512" if features.get("AVX512_SKX") else "avx2"


REFERENCE = REFERENCES[simd_kind()]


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
    assert got_columns == columns
    assert got.shape == expected.shape == (201, len(columns))
    differ = [c for j, c in enumerate(columns) if not np.array_equal(got[:, j], expected[:, j])]
    assert not differ, {c: float(np.max(np.abs(got[:, columns.index(c)] -
                                                expected[:, columns.index(c)])))
                        for c in differ}
