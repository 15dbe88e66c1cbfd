"""SasaMarkers' shell logic (backend-free; :mod:`sasa.fmi.shell_logic`)."""
from __future__ import annotations

import math

import numpy as np

from .shell_logic import ShellLogic


class MarkersLogic(ShellLogic):
    """SasaMarkers: :class:`sasa.sensing.MarkerEstimator`, sampled at start + n T_s.

    Timing: ``doStep(t, h)`` takes one sample, from the inputs as set at the call, at every
    sample instant in (t, t + h] (with the plant stepped before the markers in a Gauss-Seidel
    master, those inputs are the plant's outputs at t + h: the sample at t + h is exact for a
    communication step of T_s). Outputs are the published estimate, held between samples; they do
    not depend directly on the inputs while stepping. The start sample (instant 0) is taken at
    fmi2ExitInitializationMode and retaken from the current inputs whenever an output is read
    before the first doStep (initial outputs depend on the inputs), so a master's initial
    propagation gives the start sample of the plant's initial outputs.
    """

    COMPONENT = "SasaMarkers"
    FEEDTHROUGH = True   # only to mark outputs stale before the first doStep (see _refresh)

    def _build(self) -> None:
        from ..sensing import MarkerEstimator
        from . import reader
        basis = None        # basis 0: the comparison functions (Eq. 55)
        if int(self.value("basis")) != 0:
            basis = reader.marker_basis(self.named_values(), self.N)
        self.estimator = MarkerEstimator(
            self.group("marker_position"), self.N, self.value("l"),
            sample_period=self.value("sample_period"), noise_std=self.value("noise_std"),
            theta_noise_std=self.value("theta_noise_std"), seed=int(self.value("seed")),
            latency=int(self.value("latency")), cutoff=self.value("cutoff"), basis=basis)
        iface = self.iface
        self._th_in = iface.by_name["theta_true"]
        self._xi_sl = iface.group_slice("marker_deflection")
        self._out = {k: iface.by_name[k] for k in ("theta", "theta_dot")}
        self._out_sl = {k: iface.group_slice(k) for k in ("eta", "eta_dot")}
        self._t0 = self._time
        self._stepped = False
        self._start_sample()

    def _start_sample(self) -> None:
        self.estimator.reset()
        self._sample()
        self._dirty = False

    def _sample(self) -> None:
        v = self._values
        est = self.estimator.sample(v[self._th_in], np.array(v[self._xi_sl], dtype=float))
        v[self._out["theta"]], v[self._out["theta_dot"]] = est.theta, est.theta_dot
        v[self._out_sl["eta"]] = est.eta.tolist()
        v[self._out_sl["eta_dot"]] = est.eta_dot.tolist()

    def _refresh(self) -> None:
        self._dirty = False
        if self._ready and not self._stepped:
            v = self._values
            if all(math.isfinite(v[i]) for i in self._input_vrs):
                self._start_sample()

    def _step(self, t: float, h: float) -> None:
        self._dirty = False
        self._stepped = True
        Ts = self.estimator.sample_period
        end = t + h
        while self._t0 + self.estimator.n_samples * Ts <= end + 1e-9 * Ts:
            self._sample()

    def _hidden_get(self) -> dict:
        return {"estimator": self.estimator.get_state(), "t0": self._t0, "stepped": self._stepped}

    def _hidden_set(self, hidden: dict) -> None:
        self.estimator.set_state(hidden["estimator"])
        self._t0 = float(hidden["t0"])
        self._stepped = bool(hidden["stepped"])
