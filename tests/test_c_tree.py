"""The package's C tree (sasa/c): the native FMUs export every function of their FMI version, and
the optional model hooks of config.h agree with the model files."""
from __future__ import annotations

import dataclasses
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

from sasa.ccompiler import C_DIR, find_compiler
from sasa.fmi import cbuild, registry

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")


def header_functions(version: int) -> set[str]:
    """The functions fmi<version>Functions.h (FMPy's copy of the standard header) declares."""
    text = (cbuild.fmi_headers() / f"fmi{version}Functions.h").read_text()
    return set(re.findall(rf"FMI{version}_Export\s+fmi{version}\w+TYPE\s+(fmi{version}\w+)\s*;",
                          text))


def test_the_header_parser_finds_the_standard_functions():
    assert len(header_functions(2)) == 44
    assert len(header_functions(3)) == 75
    assert {"fmi2DoStep", "fmi2GetNominalsOfContinuousStates"} <= header_functions(2)
    assert {"fmi3DoStep", "fmi3GetFloat32", "fmi3ActivateModelPartition"} <= header_functions(3)


@pytest.fixture(scope="module")
def small_native(tmp_path_factory) -> Path:
    """SasaReference and SasaVoltage, native, FMI 2.0 and 3.0 (the quickest to compile)."""
    out = tmp_path_factory.mktemp("native_small")
    cbuild.build_native_fmus(out, components=("SasaReference", "SasaVoltage"), quiet=True)
    return out


def _exports(fmu: Path, platform: str, tmp: Path) -> set[str]:
    name = f"binaries/{platform}/{fmu.stem}.so"
    with zipfile.ZipFile(fmu) as z:
        z.extract(name, tmp)
    out = subprocess.run(["nm", "-D", "--defined-only", str(tmp / name)], capture_output=True,
                         text=True, check=True).stdout
    return {line.split()[-1] for line in out.splitlines() if line.strip()}


@needs_cc
@pytest.mark.skipif(shutil.which("nm") is None, reason="no nm")
@pytest.mark.parametrize("version,platform,subdir", [(2, "linux64", "."), (3, "x86_64-linux", "fmi3")])
@pytest.mark.parametrize("component", ["SasaReference", "SasaVoltage"])
def test_native_binary_exports_exactly_the_functions_of_its_fmi_version(
        small_native, tmp_path, version, platform, subdir, component):
    """Every function of fmi2Functions.h / fmi3Functions.h is exported under its unprefixed name
    (importers such as FMPy resolve them all), and no other fmi function."""
    exports = _exports(small_native / subdir / f"{component}.fmu", platform, tmp_path)
    fmi = {s for s in exports if s.startswith("fmi")}
    assert fmi == header_functions(version), (sorted(header_functions(version) - fmi),
                                              sorted(fmi - header_functions(version)))


def test_config_h_sets_each_model_hook_flag():
    """config.h defines every HAS_<hook> flag, 1 exactly for the registry entry's c_hooks."""
    for component in cbuild.NATIVE_COMPONENTS:
        hooks = registry.component(component).c_hooks
        assert set(hooks) <= set(registry.C_HOOKS), component
        text = cbuild.generate_config(cbuild.interface(component))
        for hook in registry.C_HOOKS:
            assert f"#define HAS_{hook} {int(hook in hooks)}\n" in text, (component, hook)


def test_fmi2_and_fmi3_share_config_h_and_differ_in_the_token_only_where_they_must():
    """config.h is the same for both FMI versions (so every unit that does not include a
    version's header compiles to one object for both); each version's variables.c defines its
    own instantiation token, the one its model description declares."""
    for component in cbuild.NATIVE_COMPONENTS:
        _, tok2, f2 = cbuild.stage_sources(component, 4, 2, 6, 2)
        _, tok3, f3 = cbuild.stage_sources(component, 4, 2, 6, 3)
        assert f2["config.h"] == f3["config.h"], component
        assert tok2 != tok3, component
        for tok, files in ((tok2, f2), (tok3, f3)):
            assert f'const char INSTANTIATION_TOKEN[] = "{tok}";' in files["variables.c"].decode()
            assert b"INSTANTIATION_TOKEN" not in files["config.h"]


def _model_defines(component: str, hook: str) -> bool:
    """Does one of the component's C sources define the hook's function?"""
    name = {"FIXED_AT_BUILD": "model_fixed_at_build", "REFRESH": "model_refresh",
            "INPUTS_SET": "model_inputs_set"}[hook]
    return any(re.search(rf"^\w[\w \*]*\b{name}\s*\(ModelInstance", (C_DIR / path).read_text(),
                         re.M) is not None
               for path in registry.component(component).c_sources if path.endswith(".c"))


@pytest.mark.parametrize("component", cbuild.NATIVE_COMPONENTS)
def test_model_hooks_are_those_the_model_file_defines(component):
    assert {h for h in registry.C_HOOKS if _model_defines(component, h)} == \
        set(registry.component(component).c_hooks)


def _with_hooks(monkeypatch, component: str, hooks: tuple[str, ...]) -> None:
    entry = dataclasses.replace(registry.component(component), c_hooks=hooks)
    monkeypatch.setitem(registry.COMPONENTS, component, entry)


@needs_cc
def test_a_hook_flag_without_its_definition_fails_the_build(tmp_path, monkeypatch):
    """HAS_REFRESH 1 for SasaReference (no model_refresh): the link fails (-Wl,--no-undefined)."""
    _with_hooks(monkeypatch, "SasaReference", ("REFRESH",))
    with pytest.raises(cbuild.NativeBuildError, match="model_refresh"):
        cbuild.build_native_fmu("SasaReference", tmp_path)


@needs_cc
def test_a_hook_definition_without_its_flag_fails_the_build(tmp_path, monkeypatch):
    """HAS_REFRESH 0 for SasaMarkers (which defines model_refresh): the compilation fails."""
    _with_hooks(monkeypatch, "SasaMarkers", ("FIXED_AT_BUILD",))
    with pytest.raises(cbuild.NativeBuildError, match="model_refresh"):
        cbuild.build_native_fmu("SasaMarkers", tmp_path)


@needs_cc
def test_shared_objects_link_the_same_fmus_as_a_build_alone(tmp_path):
    """cbuild.compile_binary with an object directory shared by the FMUs of one build (what
    build_native_fmus passes): the FMI 2.0 and then the FMI 3.0 SasaRobustController, each the
    same file byte for byte as built alone (its own objects); the second build reuses the first
    one's objects of the translation units they share, and compiles again those whose includes
    differ (the layer, the variable table)."""
    objects = tmp_path / "objects"
    objects.mkdir()
    for version in (2, 3):
        alone = cbuild.build_native_fmu("SasaRobustController", tmp_path / f"alone{version}",
                                        fmi_version=version)
        shared = cbuild.build_native_fmu("SasaRobustController", tmp_path / f"shared{version}",
                                         fmi_version=version, object_dir=objects)
        assert alone.read_bytes() == shared.read_bytes()
        made = {p.name for p in objects.glob("*.o")}
        if version == 2:
            first = made
        else:
            again = {n.rsplit("-", 1)[0] for n in made - first}
            reused = {n.rsplit("-", 1)[0] for n in first} - again
            assert {"fmi3_layer", "variables"} <= again, again
            assert {"eigen", "fem", "linalg"} <= reused, reused
