"""Write the bearing-friction scenarios of this directory: `python generate.py`.

The paper's law (SasaController) on the finite-element testbed plant (8 clamped modes of 60
Hermite elements, the testbed parameters with the 0.8 g marker masses) slewing 0 -> 1 mrad, with
the bus bearing frictionless or with Coulomb friction (SasaPlant's ``bearing_coulomb``,
``bearing_breakaway``; docs/model.md section 12). ``<loop>_<bearing>.toml`` for each loop of
LOOPS and each bearing of BEARINGS, and ``<variant>_<bearing>.toml`` for the other conditions of
VARIANTS (horizon, rate filter, delta, the sampled-data hold, the design-model plant) without
friction and with a 1e-6 N m bearing (the hold: with every bearing).
"""
from pathlib import Path

from sasa.study.loops import closed_loop, toml_array

HERE = Path(__file__).resolve().parent

# The authors' testbed (as scenarios/testbed/generate.py): marker masses of 0.8 g.
TESTBED = {
    "E_b": 70e9, "E_p": 52e9, "rho_b": 2758.0, "m_b": 0.040426488,
    "patch_start[1]": 0.011, "patch_end[1]": 0.0834,
    "patch_start[2]": 0.0881, "patch_end[2]": 0.1605,
    **{f"marker_mass[{k}]": 0.8e-3 for k in range(1, 7)},
}
MARKERS = {"sample_period": 0.01, "cutoff": 40.0, "noise_std": 0.0, "theta_noise_std": 0.0,
           "seed": 1, "latency": 0}
EXPERIMENT = {"lambda_theta": 1.0, "K_theta": 0.25, "K_xi": 0.5, "delta": 1.0}   # Figs. 22-31
SIMULATION = {"lambda_theta": 3.0, "K_theta": 0.5, "K_xi": 0.5, "delta": 1.0}    # Sec. V.B-C

# loop: (description, gains, feedback, controller sample_period, step [s], stop [s]); every loop
# runs with every bearing of BEARINGS
LOOPS = {
    "experiment_markers": ("the paper's experiment gains, sampled-data law at 100 Hz behind the "
                           "marker chain (scenarios/testbed/sampled_slew_fem.toml)",
                           EXPERIMENT, "markers", 0.01, 0.01, 20.0),
    "experiment_state": ("the paper's experiment gains, sampled-data law at 100 Hz fed the "
                         "plant's state", EXPERIMENT, "state", 0.01, 0.01, 20.0),
    "simulation_markers": ("the paper's simulation gains (delta = 1), sampled-data law at 100 Hz "
                           "behind the marker chain", SIMULATION, "markers", 0.01, 0.01, 20.0),
    "simulation_continuous": ("the paper's simulation gains (delta = 1), the continuous law fed "
                              "the plant's state (Gauss-Seidel at 5e-5 s, as scenarios/converged)",
                              SIMULATION, "state", 0.0, 5e-5, 10.0),
}
# bearing: (bearing_coulomb [N m], bearing_breakaway [N m]; 0: = bearing_coulomb)
BEARINGS = {"none": (0.0, 0.0), "coulomb1e-7": (1e-7, 0.0), "coulomb1e-6": (1e-6, 0.0),
            "coulomb1e-5": (1e-5, 0.0), "coulomb1e-4": (1e-4, 0.0),
            "coulomb1e-6_breakaway2e-6": (1e-6, 2e-6)}
# the other conditions, each without friction and with a 1e-6 N m bearing (or the bearings
# given): (base loop, changes of the loop's controller, markers, stop and plant, description[,
# bearings])
VARIANTS = {
    "experiment_markers_200s": ("experiment_markers", {}, {}, 200.0, 1, "a 200 s horizon"),
    "experiment_markers_cutoff10": ("experiment_markers", {}, {"cutoff": 10.0}, None, 1,
                                    "the marker rates low-passed at 10 rad/s"),
    "experiment_markers_cutoff200": ("experiment_markers", {}, {"cutoff": 200.0}, None, 1,
                                     "the marker rates low-passed at 200 rad/s"),
    "experiment_state_delta0.5": ("experiment_state", {"delta": 0.5}, {}, None, 1, "delta = 0.5"),
    "experiment_state_delta0": ("experiment_state", {"delta": 0.0}, {}, None, 1, "delta = 0"),
    "experiment_state_hold_model": ("experiment_state", {"sample_hold": 1}, {}, None, 1,
                                    "the held voltage from the controller's internal model "
                                    "(sample_hold = 1, docs/model.md section 9)", tuple(BEARINGS)),
    "experiment_markers_hold_model": ("experiment_markers", {"sample_hold": 1}, {}, None, 1,
                                      "the held voltage from the controller's internal model "
                                      "(sample_hold = 1)", tuple(BEARINGS)),
    "simulation_continuous_delta0.5": (
        "simulation_continuous", {"delta": 0.5}, {}, None, 1,
        "delta = 0.5 (the law of scenarios/converged/fem8plant_galerkin4_euclidean_delta0.5.toml, "
        "on the testbed plant)"),
    "experiment_markers_galerkin": ("experiment_markers", {}, {}, None, 0,
                                    "the design model (4 Galerkin functions) as the plant"),
}
VARIANT_BEARINGS = ("none", "coulomb1e-6")

def fmt(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v)


def table(d):
    return "\n".join(f'"{k}" = {fmt(v)}' if "[" in k else f"{k} = {fmt(v)}" for k, v in d.items())


def scenario(loop: str, bearing: str, variant: str | None = None) -> str:
    text, gains, feedback, period, step, stop = LOOPS[loop]
    ctrl_changes, marker_changes, disc = {}, {}, 1
    if variant is not None:
        _, ctrl_changes, marker_changes, vstop, disc, vtext, *_ = VARIANTS[variant]
        stop = vstop or stop
        text = f"{text}; {vtext}"
    coulomb, breakaway = BEARINGS[bearing]
    plant = dict(TESTBED, discretisation=disc, bearing_coulomb=coulomb,
                 bearing_breakaway=breakaway)
    ctrl = dict(gains, **{"drive[1]": True, "drive[2]": False, "V_max": 200.0})
    ctrl.update(TESTBED)
    ctrl["sample_period"] = period
    if period > 0:
        ctrl["sample_delay"] = 0
    ctrl.update(ctrl_changes)
    every = max(1, round(0.01 / step))
    order = (["reference", "plant", "markers", "controller"] if feedback == "markers"
             else ["reference", "plant", "controller"])
    markers = (f"\n[instances.markers]\nfmu = \"SasaMarkers\"\n[instances.markers.parameters]\n"
               f"{table(dict(MARKERS, **marker_changes))}\n" if feedback == "markers" else "")
    name = variant or loop
    plant_name = ("galerkin", "fem")[disc]
    return f'''description = "{('FE', 'Galerkin')[disc == 0]} testbed plant, bearing {bearing} (bearing_coulomb = {coulomb} N m, bearing_breakaway = {breakaway} N m): slew 0 -> 1 mrad (step); {text}"
# Generated by scenarios/friction/generate.py: edit that file, not this one.
{toml_array(closed_loop(feedback))}

[simulation]
start = 0.0
stop = {stop}
step = {step}
algorithm = "gauss-seidel"
order = {fmt(order).replace("'", '"')}

[output]
every = {every}

[instances.reference]
fmu = "SasaReference"
[instances.reference.parameters]
profile = 1
amplitude = 0.001

[instances.plant]
fmu = "SasaPlant"
[instances.plant.parameters]
{table(plant)}
{markers}
[instances.controller]
fmu = "SasaController"
[instances.controller.parameters]
{table(ctrl)}

[metrics]
kind = "slew"
attitude = "plant.theta"
desired = "reference.theta_d"
voltages = ["controller.V"]
tip = "plant.tip_deflection"
saturated = "controller.saturated"
v_limit = 200.0
[metrics.tags]
loop = "{name}"
plant = "{plant_name}"
bearing = "{bearing}"
bearing_coulomb = {coulomb}
bearing_breakaway = {breakaway}

[bounds]
"plant.theta" = [-0.05, 0.05]
'''


if __name__ == "__main__":
    for loop in LOOPS:
        for bearing in BEARINGS:
            path = HERE / f"{loop}_{bearing}.toml"
            path.write_text(scenario(loop, bearing))
            print(path)
    for variant, (loop, *spec) in VARIANTS.items():
        for bearing in (spec[5] if len(spec) > 5 else VARIANT_BEARINGS):
            path = HERE / f"{variant}_{bearing}.toml"
            path.write_text(scenario(loop, bearing, variant))
            print(path)
