"""The spacecraft-beam plant as a steppable object: model, internal integrator and outputs.

The plant's state is y = [theta, eta, theta_dot, eta_dot] in its own model coordinates (Galerkin
amplitudes, or finite-element modal coordinates). Its outputs are always given in the Galerkin
coordinates of N comparison functions (for a finite-element plant, the least-squares projection of
its deflection field), so a Galerkin controller can be fed from either.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from .beam import outer_fibre_distance
from .dynamics import angular_momentum
from .friction import BearingFriction
from .galerkin import comparison_functions, galerkin_model, piecewise_gauss
from .model import StructuralModel
from .params import (DISCRETISATIONS, ParameterError, SasaParams, default_marker_positions,
                     validate_n_functions)
from .stepper import PlantStepper


def plant_model(p: SasaParams, N: int = 4, discretisation: str = "galerkin", fem_modes: int = 8,
                fem_elements: int = 60, clamped: bool = False) -> StructuralModel:
    """The structural model a plant integrates: Galerkin with N functions, or FE truncated to K modes."""
    if discretisation == "galerkin":
        return galerkin_model(p, N, clamped=clamped)
    if discretisation == "fem":
        from .fem import fem_model, modal_truncation
        return modal_truncation(fem_model(p, fem_elements, clamped=clamped), fem_modes)
    raise ParameterError("discretisation", discretisation, f"one of {DISCRETISATIONS}")


def basis_change(src_basis, dst_basis, edges: np.ndarray, n_points: int = 24) -> np.ndarray:
    """Matrix P with dst coordinates = P @ src coordinates: the L2 least-squares fit of the deflection
    field src_basis(x) @ a by dst_basis(x) @ b over [0, l] (composite Gauss on ``edges``)."""
    x, w, _ = piecewise_gauss(edges, n_points)
    phi = dst_basis(x)
    psi = src_basis(x)
    G = (phi * w[:, None]).T @ phi
    return np.linalg.solve(G, (phi * w[:, None]).T @ psi)


class Plant:
    """Bus + two beams under patch voltages, stepped with V held constant (zero-order hold).

    Args:
        params: the physical parameters
        N: number of Galerkin functions of the outputs (and of the model, for "galerkin")
        discretisation: "galerkin" or "fem"; fem_modes K and fem_elements for "fem"
        marker_positions: positions [m] of the deflection outputs (default: six,
            :func:`sasa.params.default_marker_positions`, as SasaPlant's)
        max_substep: internal integrator step bound [s]
        clamped: bus held fixed (theta = theta_dot = 0)
        friction: Coulomb friction and stiction of the bus bearing (:mod:`sasa.friction`;
            default none)
    """

    def __init__(self, params: SasaParams, N: int = 4, discretisation: str = "galerkin",
                 fem_modes: int = 8, fem_elements: int = 60,
                 marker_positions: Sequence[float] | None = None, max_substep: float = 1e-3,
                 clamped: bool = False, friction: BearingFriction | None = None):
        self.params = params
        self.N = validate_n_functions(N)
        self.model = plant_model(params, N, discretisation, fem_modes, fem_elements, clamped)
        self.stepper = PlantStepper(self.model, max_substep, friction=friction)
        l = params.l
        pos = np.asarray(default_marker_positions(6, l) if marker_positions is None
                         else marker_positions, dtype=float)
        for k, x in enumerate(pos, start=1):
            if not (0.0 <= x <= l):
                raise ParameterError(f"marker_position[{k}]", float(x), f"0 <= position <= l = {l} m")
        self.marker_positions = pos
        n = self.model.n
        if discretisation == "galerkin":
            self.to_galerkin = np.eye(n)
        else:
            gal = lambda x: comparison_functions(x, self.N, l)  # noqa: E731
            edges = self.model.info.get("edges", np.linspace(0.0, l, 41))
            self.to_galerkin = basis_change(self.model.deflection_basis, gal, edges)
            self.from_galerkin = basis_change(gal, self.model.deflection_basis, edges)
        self.marker_map = self.model.deflection_basis(pos) if len(pos) else np.zeros((0, n))
        self.tip_map = self.model.tip_map()
        self.root_strain_map = outer_fibre_distance(params, 0.0) * self.model.curvature_basis(np.array([0.0]))[0]
        self.output_matrix = self._output_matrix()
        self.y = np.zeros(2 * n + 2)
        self.t = 0.0

    def reset(self, theta: float = 0.0, theta_dot: float = 0.0,
              eta: Sequence[float] | None = None, eta_dot: Sequence[float] | None = None) -> None:
        """Initial state; eta, eta_dot [m, m/s] are Galerkin amplitudes (mapped for a FE plant)."""
        n = self.model.n
        eta = np.zeros(self.N) if eta is None else np.asarray(eta, dtype=float)
        eta_dot = np.zeros(self.N) if eta_dot is None else np.asarray(eta_dot, dtype=float)
        if n == self.N and self.model.kind == "galerkin":
            e, ed = eta, eta_dot
        else:
            e, ed = self.from_galerkin @ eta, self.from_galerkin @ eta_dot
        self.y = np.concatenate([[theta], e, [theta_dot], ed])
        self.t = 0.0

    def do_step(self, V: np.ndarray, h: float, V_rate: np.ndarray | None = None) -> None:
        """Advance h [s] with voltages V [V] held, or ramped at V_rate [V/s] (first-order hold)."""
        self.y = self.stepper.step(self.y, V, h, V_rate)
        self.t += h

    OUTPUT_ORDER = ("theta", "theta_dot", "eta", "eta_dot", "tip_deflection", "marker_deflection",
                    "root_strain")
    """The linear outputs in the order of :meth:`output_vector` (then ``angular_momentum``)."""

    def _output_matrix(self) -> np.ndarray:
        """Rows mapping the state y to the linear outputs, in OUTPUT_ORDER."""
        n, N = self.model.n, self.N
        rows = np.zeros((2 + 2 * N + 1 + len(self.marker_positions) + 1, 2 * n + 2))
        rows[0, 0] = rows[1, n + 1] = 1.0
        rows[2:2 + N, 1:n + 1] = self.to_galerkin
        rows[2 + N:2 + 2 * N, n + 2:] = self.to_galerkin
        k = 2 + 2 * N
        rows[k, 1:n + 1] = self.tip_map
        rows[k + 1:k + 1 + len(self.marker_positions), 1:n + 1] = self.marker_map
        rows[-1, 1:n + 1] = self.root_strain_map
        return rows

    def output_vector(self) -> np.ndarray:
        """All outputs as one vector: OUTPUT_ORDER flattened, then angular_momentum (Eq. 30)."""
        out = np.empty(self.output_matrix.shape[0] + 1)
        out[:-1] = self.output_matrix @ self.y
        out[-1] = angular_momentum(self.model, self.y)
        return out

    def outputs(self) -> dict:
        """theta [rad], theta_dot [rad/s], eta, eta_dot [m, m/s] (Galerkin), tip_deflection [m],
        marker_deflection [m], root_strain [1], angular_momentum [kg m^2/s] (from output_vector)."""
        v = self.output_vector()
        N, M = self.N, len(self.marker_positions)
        return {
            "theta": float(v[0]), "theta_dot": float(v[1]),
            "eta": v[2:2 + N], "eta_dot": v[2 + N:2 + 2 * N],
            "tip_deflection": float(v[2 + 2 * N]),
            "marker_deflection": v[3 + 2 * N:3 + 2 * N + M],
            "root_strain": float(v[3 + 2 * N + M]),
            "angular_momentum": float(v[-1]),
        }

    def get_state(self) -> np.ndarray:
        """Everything needed to resume: [t, y]."""
        return np.concatenate([[self.t], self.y])

    def set_state(self, s: np.ndarray) -> None:
        s = np.asarray(s, dtype=float)
        self.t, self.y = float(s[0]), s[1:].copy()
