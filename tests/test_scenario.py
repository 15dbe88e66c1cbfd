"""Scenario validation: every invalid-scenario rule gives a clear message (file, key, what is
allowed), exit status 2, no traceback, and nothing written; every problem of a file is reported,
and the algorithm's options are checked before anything runs."""
from __future__ import annotations

import pytest

from cosim_helpers import loop_text, write
from sasa.cli import main
from sasa.cosim.scenario import ScenarioError, load_scenario


def test_valid_loop_scenario_loads(fmus, tmp_path):
    sc = load_scenario(write(tmp_path / "ok.toml", loop_text(fmus)))
    assert list(sc.instances) == ["ctrl", "plant"]
    assert sc.n_steps == 100
    assert [str(c) for c in sc.connections] == ["plant.x -> ctrl.x", "ctrl.u -> plant.u"]
    assert sc.record == ("ctrl.u", "plant.x", "plant.steps")  # default: all outputs
    assert sc.instances["plant"].parameters == {"a": 2.0, "x0": 0.5}


def test_fmu_path_is_relative_to_the_scenario_file(fmus, tmp_path):
    d = tmp_path / "proj" / "scenarios"
    d.mkdir(parents=True)
    (d / "plant.fmu").write_bytes(fmus["sasatest_toyplant"].read_bytes())
    text = loop_text(fmus).replace(str(fmus["sasatest_toyplant"]), "plant.fmu")
    sc = load_scenario(write(d / "rel.toml", text))
    assert sc.instances["plant"].fmu == (d / "plant.fmu").resolve()


def test_bare_fmu_name_resolves_to_project_build_dir(fmus, tmp_path):
    proj = tmp_path / "proj"
    (proj / "build").mkdir(parents=True)
    (proj / "pyproject.toml").write_text("")
    (proj / "build" / "ToyPlant.fmu").write_bytes(fmus["sasatest_toyplant"].read_bytes())
    text = loop_text(fmus).replace(f'"{fmus["sasatest_toyplant"]}"', '"ToyPlant"')
    sc = load_scenario(write(proj / "scenarios" / "x" / "bare.toml", text))
    assert sc.instances["plant"].fmu == proj / "build" / "ToyPlant.fmu"


def test_vector_shorthand_expands_indexed_members(tmp_path):
    from sasa.cosim.scenario import Variable, _expand

    vars_ = {n: Variable(n, i, "Real", "output", "continuous", "0")
             for i, n in enumerate(["eta[2]", "eta[1]", "eta[10]", "theta"])}
    assert _expand(vars_, "eta") == ["eta[1]", "eta[2]", "eta[10]"]
    assert _expand(vars_, "theta") == ["theta"]
    assert _expand(vars_, "nope") == []


# (name, edit applied to the valid text, expected fragments of the message)
def _replace(old, new):
    return lambda t: t.replace(old, new, 1)


INVALID = [
    ("unknown_fmu_path", lambda t: t.replace("sasatest_toyplant.fmu", "nothere.fmu"),
     ["instances.plant.fmu", "unknown FMU", "nothere.fmu", "allowed"]),
    ("unknown_fmu_name", lambda t: t.replace(t.split('fmu = "')[2].split('"')[0], "NoSuchFmu"),
     ["instances.plant.fmu", "unknown FMU 'NoSuchFmu'", "sasa build"]),
    ("unknown_variable", _replace('"plant.x -> ctrl.x"', '"plant.xx -> ctrl.x"'),
     ["connections[0]", "unknown variable 'xx'", "allowed: a, x0, u, x, steps"]),
    ("unknown_instance", _replace('"plant.x -> ctrl.x"', '"plnt.x -> ctrl.x"'),
     ["connections[0]", "unknown instance 'plnt'", "allowed: ctrl, plant"]),
    ("unknown_parameter", _replace("k = 3.0", "kp = 3.0"),
     ["instances.ctrl.parameters.kp", "unknown parameter 'kp'", "allowed: k"]),
    ("parameter_not_a_parameter", _replace("x0 = 0.5", "x0 = 0.5\nx = 1.0"),
     ["instances.plant.parameters.x", "causality 'output'", "causality \"parameter\""]),
    ("parameter_wrong_type", _replace("k = 3.0", 'k = "three"'),
     ["instances.ctrl.parameters.k", "k is Real", "a number"]),
    ("type_mismatch", lambda t: t.replace('"plant.x -> ctrl.x"', '"plant.steps -> ctrl.x"').replace(
        '"ctrl.r" = 1.0', '"ctrl.r" = 1.0'),
     ["connections[0]", "type mismatch", "plant.steps is Integer", "ctrl.x is Real", "equal types"]),
    ("source_not_output", _replace('"ctrl.u -> plant.u"', '"ctrl.r -> plant.u"'),
     ["connections[1]", "source ctrl.r has causality 'input'", "an output as source"]),
    ("target_not_input", _replace('"ctrl.u -> plant.u"', '"ctrl.u -> plant.x"'),
     ["connections[1]", "target plant.x has causality 'output'", "an input as target"]),
    ("input_connected_twice", _replace('"ctrl.u -> plant.u"]', '"ctrl.u -> plant.u", "ctrl.u -> plant.u"]'),
     ["connections[2]", "already connected", "one connection per input"]),
    ("bad_connection_syntax", _replace('"plant.x -> ctrl.x"', '"plant.x => ctrl.x"'),
     ["connections[0]", "instance.output -> instance.input"]),
    ("unconnected_input_without_value", _replace('"ctrl.r" = 1.0\n', ""),
     ["inputs", "input ctrl.r is neither connected nor given a value", "under [inputs]"]),
    ("value_for_connected_input", _replace('"ctrl.r" = 1.0', '"ctrl.r" = 1.0\n"ctrl.x" = 0.0'),
     ['inputs."ctrl.x"', "input ctrl.x is connected", "unconnected inputs only"]),
    ("zero_step", _replace("step = 0.01", "step = 0.0"),
     ["simulation.step", "must be > 0", "allowed"]),
    ("negative_step", _replace("step = 0.01", "step = -0.01"),
     ["simulation.step", "must be > 0"]),
    ("missing_step", _replace("step = 0.01\n", ""),
     ["simulation.step", "missing"]),
    ("step_not_dividing", _replace("step = 0.01", "step = 0.3"),
     ["simulation.step", "not an integer multiple", "a step that divides stop - start"]),
    ("instance_step_non_positive", _replace('[instances.ctrl.parameters]', 'step = -1.0\n[instances.ctrl.parameters]'),
     ["instances.ctrl.step", "must be > 0"]),
    ("instance_step_not_multiple", _replace('[instances.ctrl.parameters]', 'step = 0.015\n[instances.ctrl.parameters]'),
     ["instances.ctrl.step", "not an integer multiple of simulation.step", "positive integer multiples"]),
    ("stop_before_start", _replace("stop = 1.0", "stop = -1.0"),
     ["simulation.stop", "not after start", "stop > start"]),
    ("stop_equals_start", _replace("stop = 1.0", "stop = 0.0"),
     ["simulation.stop", "not after start"]),
    ("unknown_top_key", lambda t: "colour = 1\n" + t,
     ["colour", "unknown key", "allowed: description, connections, simulation"]),
    ("unknown_simulation_key", _replace("step = 0.01", "step = 0.01\ntolerence = 1e-6"),
     ["simulation.tolerence", "unknown key", "start, stop, step, algorithm"]),
    ("unknown_instance_key", _replace('[instances.ctrl.parameters]', 'color = "red"\n[instances.ctrl.parameters]'),
     ["instances.ctrl.color", "unknown key", "fmu, step, parameters"]),
    ("connections_after_a_table", lambda t: t.replace(
        'connections = ["plant.x -> ctrl.x", "ctrl.u -> plant.u"]\n', "").replace(
        "[instances.plant]\n", '[instances.plant]\nconnections = ["plant.x -> ctrl.x"]\n'),
     ["instances.plant.connections", "unknown key", "must come before the first [table]"]),
    ("unknown_metrics_key", lambda t: t + '\n[metrics]\nattitud = "plant.x"\n',
     ["metrics.attitud", "unknown key", "kind, attitude, desired"]),
    ("unknown_algorithm", _replace('algorithm = "gauss-seidel"', 'algorithm = "newton"'),
     ["simulation.algorithm", "unknown algorithm 'newton'", "gauss-seidel", "jacobi"]),
    ("bad_order", _replace('algorithm = "gauss-seidel"', 'algorithm = "gauss-seidel"\norder = ["plant"]'),
     ["simulation.order", "every instance exactly once"]),
    ("bad_bounds", lambda t: t + '\n[bounds]\n"plant.x" = [1.0]\n',
     ['bounds."plant.x"', "[low, high]"]),
    ("unknown_record", lambda t: t + '\n[output]\nrecord = ["plant.y"]\n',
     ["output.record[0]", "unknown variable 'y'"]),
    ("toml_syntax", _replace("stop = 1.0", "stop = = 1.0"),
     ["not valid TOML"]),
]


@pytest.mark.parametrize("name,edit,fragments", INVALID, ids=[c[0] for c in INVALID])
def test_invalid_scenario_gives_one_clear_message_exit_2_and_writes_nothing(fmus, tmp_path, capsys, name, edit, fragments):
    text = edit(loop_text(fmus))
    assert text != loop_text(fmus), "the edit did not apply"
    path = write(tmp_path / f"{name}.toml", text)
    with pytest.raises(ScenarioError) as ei:
        load_scenario(path, build_missing=None)
    msg = str(ei.value)
    assert msg.startswith(str(path)), msg
    for f in fragments:
        assert f in msg, f"{f!r} not in message: {msg}"

    out = tmp_path / "out"
    for cmd in (["run", str(path), "--out", str(out), "--no-build"], ["validate", str(path), "--no-build"]):
        rc = main(cmd)
        err = capsys.readouterr().err
        assert rc == 2, err
        assert err.count("\n") == 1 and err.startswith("error: ") and str(path) in err, err
        assert "Traceback" not in err
    assert not out.exists(), "an invalid scenario wrote output"


def test_run_validates_every_scenario_before_running_any(fmus, tmp_path, capsys):
    good = write(tmp_path / "good.toml", loop_text(fmus))
    bad = write(tmp_path / "bad.toml", loop_text(fmus).replace("step = 0.01", "step = 0"))
    out = tmp_path / "out"
    assert main(["run", str(good), str(bad), "--out", str(out), "--no-build"]) == 2
    assert "bad.toml" in capsys.readouterr().err
    assert not out.exists()


def test_dotted_keys_in_inputs_are_accepted(fmus, tmp_path):
    text = loop_text(fmus).replace('"ctrl.r" = 1.0', "ctrl.r = 1.0")
    sc = load_scenario(write(tmp_path / "dotted.toml", text))
    assert sc.inputs[("ctrl", "r")] == 1.0


# -- algorithm options are checked when the scenario is validated ---------------------------------

def _with_options(fmus, algorithm: str, options: str) -> str:
    return loop_text(fmus, algorithm).replace(
        f'algorithm = "{algorithm}"', f'algorithm = "{algorithm}"\noptions = {{ {options} }}')


# (algorithm, options, the key named, a fragment of the allowed range)
BAD_OPTIONS = [
    ("implicit", "theta = 7.5", "simulation.options.theta", "0 <= theta <= 1"),
    ("implicit", "tol = 0.0", "simulation.options.tol", "tol > 0"),
    ("implicit", "max_iter = 0", "simulation.options.max_iter", "an integer >= 1"),
    ("implicit", "predictor = 3", "simulation.options.predictor", "0, 1 or 2"),
    ("implicit", "fd_step = -1e-6", "simulation.options.fd_step", "fd_step > 0"),
    ("implicit", "input_rates = 1", "simulation.options.input_rates", "true or false"),
    ("implicit", 'adaptive = "yes"', "simulation.options.adaptive", "true or false"),
    ("implicit", "v_tol = 0.0", "simulation.options.v_tol", "v_tol > 0"),
    ("implicit", "max_level = 21", "simulation.options.max_level", "0 <= max_level <= 20"),
    ("implicit", "start_level = -1", "simulation.options.start_level", "0 <= start_level"),
    ("implicit", "start_level = 7, max_level = 6", "simulation.options.start_level",
     "0 <= start_level <= max_level"),
    ("implicit", "theta = inf", "simulation.options.theta", "0 <= theta <= 1"),
    ("implicit", "thta = 0.5", "simulation.options.thta", "theta, tol, max_iter"),
    ("gauss-seidel", "theta = 0.5", "simulation.options.theta", "none"),
    ("jacobi", "tol = 1e-6", "simulation.options.tol", "none"),
]


@pytest.mark.parametrize("algorithm,options,key,allowed", BAD_OPTIONS,
                         ids=[f"{a}-{o}" for a, o, _, _ in BAD_OPTIONS])
def test_sasa_validate_refuses_an_invalid_algorithm_option_naming_it(fmus, tmp_path, capsys,
                                                                    algorithm, options, key,
                                                                    allowed):
    path = write(tmp_path / "opt.toml", _with_options(fmus, algorithm, options))
    assert main(["validate", str(path), "--no-build"]) == 2
    err = capsys.readouterr().err
    assert key in err and f"allowed: {allowed}" in err and "Traceback" not in err, err


def test_every_implicit_option_has_a_refusal_case():
    from sasa.cosim.algorithms import ALGORITHMS
    named = {key.rsplit(".", 1)[1] for a, _, key, _ in BAD_OPTIONS if a == "implicit"}
    assert set(ALGORITHMS["implicit"].options) <= named
    assert set(ALGORITHMS) == {"gauss-seidel", "jacobi", "implicit"}


def test_valid_implicit_options_pass_validation(fmus, tmp_path):
    text = _with_options(fmus, "implicit", "theta = 0.5, tol = 1e-6, max_iter = 8, predictor = 2, "
                         "fd_step = 1e-6, input_rates = true, adaptive = true, v_tol = 1e-3, "
                         "max_level = 6, start_level = 4")
    sc = load_scenario(write(tmp_path / "ok.toml", text))
    assert sc.algorithm == "implicit" and sc.options["start_level"] == 4


def test_implicit_refuses_multi_rate_instances_at_validation(fmus, tmp_path, capsys):
    text = loop_text(fmus, "implicit").replace("[instances.ctrl.parameters]",
                                              "step = 0.02\n[instances.ctrl.parameters]")
    path = write(tmp_path / "multi.toml", text)
    assert main(["validate", str(path), "--no-build"]) == 2
    err = capsys.readouterr().err
    assert "instances.ctrl.step" in err and "multi-rate" in err, err


def test_validation_reports_every_problem_not_only_the_first(fmus, tmp_path, capsys):
    text = (loop_text(fmus).replace("k = 3.0", "kp = 3.0")
            .replace('"plant.x -> ctrl.x"', '"plant.xx -> ctrl.x"')
            + '\n[bounds]\n"plant.x" = [1.0]\n')
    path = write(tmp_path / "three.toml", text)
    with pytest.raises(ScenarioError) as ei:
        load_scenario(path)
    keys = [p.key for p in ei.value.problems]
    assert keys == ["instances.ctrl.parameters.kp", "connections[0]", 'bounds."plant.x"'], keys
    assert main(["validate", str(path), "--no-build"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {path}: 3 problems:") and err.count("\n") == 4, err
