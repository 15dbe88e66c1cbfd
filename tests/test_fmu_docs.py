"""docs/fmus.md is what the registry gives (``make docs`` rewrites it)."""
from __future__ import annotations

from pathlib import Path

from sasa.fmi import docs, registry
from sasa.fmi.interface import fmi3_variables

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs/fmus.md"


def test_docs_fmus_md_is_up_to_date():
    assert PAGE.read_text() == docs.render(), (
        "docs/fmus.md is stale: run `make docs` (python -m sasa.fmi.docs --out docs/fmus.md)")


def test_check_flags_a_stale_page_and_passes_a_fresh_one(tmp_path, capsys):
    page = tmp_path / "fmus.txt"
    assert docs.main(["--out", str(page), "--check"]) == 1          # missing
    page.write_text(docs.render().replace("| 0 | 0 | `V[1]`", "| 0 | 0 | `V[0]`", 1))
    assert docs.main(["--out", str(page), "--check"]) == 1          # one cell changed
    assert "stale" in capsys.readouterr().err
    assert docs.main(["--out", str(page)]) == 0
    assert docs.main(["--out", str(page), "--check"]) == 0
    assert page.read_text() == docs.render()


def test_every_variable_of_every_fmu_has_its_row():
    """Each section lists its FMU's variables in value-reference order, with the FMI 3.0 value
    reference of the array or scalar holding each, and its items."""
    text = docs.render()
    sections = text.split("\n## ")[1:]
    assert [s.split("\n", 1)[0] for s in sections] == list(registry.NAMES)
    for section, entry in zip(sections, registry.COMPONENTS.values()):
        iface = entry.interface(**docs.DEFAULT_SIZES)
        rows = [line for line in section.splitlines() if line.startswith("| ") and "`" in line]
        assert len(rows) == len(iface)
        vr3 = {p: k for k, v in enumerate(fmi3_variables(iface)) for p in v.positions}
        for vr, (row, spec) in enumerate(zip(rows, iface)):
            cells = [c.strip() for c in row.strip("|").split(" | ")]
            assert cells[:5] == [str(vr), str(vr3[vr]), f"`{spec.name}`", spec.causality,
                                 spec.variability]
            assert cells[6] == (spec.unit or "")
        for name, pairs in entry.enumerations(**docs.DEFAULT_SIZES).items():
            for code, (item, _) in enumerate(pairs):
                assert f"  * {code} `{item}`" in section
