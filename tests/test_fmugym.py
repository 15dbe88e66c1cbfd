"""fmugym (a gymnasium environment over one FMU, from the package registry) as a host: the native
SasaPlant is the environment, and the agent is the native SasaReference + SasaController stepped
through FMPy; one macro step is ``reference, plant, controller`` (Gauss-Seidel, the plant first),
as ``scenarios/sampled/slewing_cfg1_delta1.toml`` orders it. theta over 10 s agrees with
``sasa run`` of that scenario.

fmugym 0.2.0's observations are float32; the agent reads the plant's outputs at full precision
from the environment's FMU (``env.fmu.getReal``), as a controller in a co-simulation does.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sasa.cosim.master import run_scenario
from sasa.cosim.scenario import load_scenario
from sasa.fmi import cbuild

fmugym = pytest.importorskip("fmugym")

ROOT = Path(__file__).resolve().parents[1]
SLEW = ROOT / "scenarios" / "sampled" / "slewing_cfg1_delta1.toml"


class PlantEnv(fmugym.FMUGym):
    """SasaPlant as an environment: actions V[1..2], observations theta, theta_dot."""

    def _noisy_init(self):
        return {}   # the plant runs at its defaults (the scenario sets none of its parameters)

    def compute_reward(self, *args, **kwargs):
        return 0.0


@pytest.fixture(scope="module")
def native_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("native_fmugym")
    cbuild.build_native_fmus(out, components=("SasaPlant", "SasaController", "SasaReference"),
                             quiet=True, fmi_versions=(2,))
    return out


class Agent:
    """An FMU of the scenario stepped through FMPy's FMU2Slave, its parameters set as the
    scenario gives them."""

    def __init__(self, scenario, name: str):
        from fmpy import extract
        from fmpy.fmi2 import FMU2Slave

        inst = scenario.instances[name]
        md = inst.model_description
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(inst.fmu)),
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for var, value in inst.parameters.items():
            self.set(var, value)

    def set(self, name: str, value) -> None:
        kind = self.types[name]
        setter = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
                  "Enumeration": self.fmu.setInteger, "Boolean": self.fmu.setBoolean}[kind]
        setter([self.vr[name]], [value])

    def get(self, names: list[str]) -> list[float]:
        return self.fmu.getReal([self.vr[n] for n in names])


def test_fmugym_plant_with_the_scenarios_controller_gives_sasa_run_result(native_dir, tmp_path):
    sc = load_scenario(SLEW, build_dir=native_dir)
    h, steps = sc.step, round(sc.stop / sc.step)
    plant_out = ["theta", "theta_dot", *(f"eta[{j}]" for j in range(1, 5)),
                 *(f"eta_dot[{j}]" for j in range(1, 5)), "V_applied[1]", "V_applied[2]"]
    ref_out = ["theta_d", "theta_d_dot", "theta_d_ddot"]
    inputs, outputs = fmugym.VarSpace("inputs"), fmugym.VarSpace("outputs")
    for k in (1, 2):
        inputs.add_var_box(f"V[{k}]", -200.0, 200.0)
    for name in ("theta", "theta_dot"):
        outputs.add_var_box(name, -1.0, 1.0)
    config = fmugym.FMUGymConfig(fmu_path=str(sc.instances["plant"].fmu), start_time=0.0,
                                 stop_time=sc.stop + h, sim_step_size=h, action_step_size=h,
                                 inputs=inputs, outputs=outputs,
                                 random_vars=fmugym.VarSpace("random_vars"))
    env = PlantEnv(config)
    env.reset()
    reference, controller = Agent(sc, "reference"), Agent(sc, "controller")
    reference.fmu.exitInitializationMode()
    plant_vr = [env.fmu_description.modelVariables[i].valueReference
                for i, v in enumerate(env.fmu_description.modelVariables) if v.name in plant_out]
    names = [v.name for v in env.fmu_description.modelVariables if v.name in plant_out]

    def feed() -> None:   # the controller's connected inputs, from the sources' outputs now
        for name, x in zip(names, env.fmu.getReal(plant_vr)):
            controller.set(name, x)
        for name, x in zip(ref_out, reference.get(ref_out)):
            controller.set(name, x)

    feed()
    controller.fmu.exitInitializationMode()
    theta = [env.fmu.getReal([plant_vr[names.index("theta")]])[0]]
    t = 0.0
    for k in range(steps):
        t = k * h
        reference.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        action = np.array(controller.get(["V[1]", "V[2]"]))
        env.step(action)
        feed()
        controller.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        theta.append(env.fmu.getReal([plant_vr[names.index("theta")]])[0])
    env.close()
    for agent in (reference, controller):
        agent.fmu.terminate()
        agent.fmu.freeInstance()

    ref = run_scenario(sc, progress=False)
    assert ref.ok, ref.error
    want = np.interp(np.arange(steps + 1) * h, ref.column("time"), ref.column("plant.theta"))
    theta = np.array(theta)
    print(f"fmugym against sasa run: max |theta - theta_sasa| = {np.max(np.abs(theta - want)):.3g} "
          f"rad, theta(10 s) = {theta[-1]:.6g} rad")
    assert np.all(np.abs(theta[-100:] - 1e-3) <= 2e-5)          # settled within 2 % of 1 mrad
    assert np.max(np.abs(theta - want)) <= 1e-9, np.max(np.abs(theta - want))
