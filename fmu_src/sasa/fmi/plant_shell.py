"""SasaPlant's shell logic (backend-free; :mod:`sasa.fmi.shell_logic`)."""
from __future__ import annotations

import numpy as np

from ..params import SasaParams
from . import reader
from .shell_logic import ShellLogic


def model_params_from(shell: ShellLogic) -> tuple[SasaParams, np.ndarray]:
    """SasaParams from the model-parameter variables of a shell, and the marker positions [m]
    (:func:`sasa.fmi.reader.model_params`)."""
    return reader.model_params(shell.named_values())


class PlantLogic(ShellLogic):
    """SasaPlant: :class:`sasa.plant.Plant` stepped with V held (or ramped) over each communication step."""

    COMPONENT = "SasaPlant"

    def _build(self) -> None:
        self.plant = self.read()     # reader.plant: built and reset to the initial state
        iface = self.iface
        self._V_slice = iface.group_slice("V")
        self._rate_slice = iface.group_slice("V_rate")
        self._echo_slice = iface.group_slice("V_applied")
        self._values[self._echo_slice] = [float(x) for x in self._values[self._V_slice]]
        # the outputs, in Plant.output_vector's order, as value references
        vrs: list[int] = []
        for k in (*self.plant.OUTPUT_ORDER, "angular_momentum"):
            vr = iface.by_name.get(k)
            sl = iface.group_slice(k) if vr is None else slice(vr, vr + 1)
            vrs.extend(range(sl.start, sl.stop))
        contiguous = vrs == list(range(vrs[0], vrs[0] + len(vrs)))
        self._out_block = slice(vrs[0], vrs[0] + len(vrs)) if contiguous else None
        self._out_vrs = vrs
        self._publish()

    def _publish(self) -> None:
        out = self.plant.output_vector().tolist()
        if self._out_block is not None:
            self._values[self._out_block] = out
        else:
            v = self._values
            for vr, x in zip(self._out_vrs, out):
                v[vr] = x

    def _step(self, t: float, h: float) -> None:
        v = self._values
        rate = v[self._rate_slice]
        V = v[self._V_slice]
        self.plant.do_step(V, h, rate if any(rate) else None)
        v[self._echo_slice] = [float(x) for x in V]    # the voltage held over this step
        self._publish()

    def _hidden_get(self) -> dict:
        return {"plant": self.plant.get_state()}

    def _hidden_set(self, hidden: dict) -> None:
        self.plant.set_state(np.asarray(hidden["plant"], dtype=float))
