"""The marker sensing chain of the testbed (paper Section V.B, Eqs. 70-71).

The laboratory measures the bus angle theta and the positions of M markers on each beam with a
motion-capture system at 100 Hz. The controller needs theta, theta_dot, eta and eta_dot in the
Galerkin coordinates of N comparison functions (Eq. 55), or, with a finite-element design model,
in the coordinates of its N clamped modes (the ``basis`` argument). This module turns
the measurements into those estimates:

1. Eq. 70: a marker's position (X, Y) in the inertial frame centred on the bus is rotated into the
   body frame with theta, [r + x, xi]^T = R(theta)^T [X, Y]^T; the body-frame y coordinate is the
   deflection xi at the marker (:func:`body_frame_deflection`).
2. Eq. 71: the M deflections xi_k = sum_j phi_j(l_vk) eta_j give eta by least squares,
   eta_hat = H^+ xi with the M x N matrix H[k, j] = phi_j(l_vk) (:func:`marker_matrix`,
   :func:`least_squares_eta`). H must have full column rank (M >= N distinct positions).
3. Rates by backward differences of successive samples, (z_n - z_{n-1}) / T_s, optionally passed
   through a first-order low-pass filter of cutoff omega_c [rad/s], discretised exactly for a
   held input: y_n = a y_{n-1} + (1 - a) u_n, a = exp(-omega_c T_s) (the authors' model filters
   at 40 rad/s). Only the rates are filtered; theta and eta are the raw estimates.
4. Measurement noise: independent zero-mean Gaussian noise of standard deviation ``noise_std`` [m]
   on every marker deflection and ``theta_noise_std`` [rad] on theta, from a seeded
   ``numpy.random.Generator`` (PCG64). Noise on the deflections stands for marker-position noise
   across the beam; at small theta the two are the same.
5. Latency: the estimate published at sample n is the one computed at sample n - L (L whole
   samples; before L samples exist, the first estimate is repeated).

The estimate's covariance from deflection noise alone is sigma^2 (H^T H)^-1
(:func:`eta_covariance`).

:class:`MarkerEstimator` is the stateful object (what SasaMarkers.fmu wraps): ``sample`` takes one
measurement and returns the published estimate; ``get_state``/``set_state`` capture everything,
the generator's state included, so a rollback reproduces the same noise.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from .errors import InvalidValue
from .galerkin import comparison_functions
from .params import ParameterError, validate_n_functions


# ---------------------------------------------------------------------------------------------
# Equations

def body_frame_deflection(theta: float, X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 70: inertial marker positions (X, Y) [m] (bus-centred frame) to the body frame.

    Returns (x_b, xi): x_b = r + x is the body-frame distance from the bus centre [m] and xi the
    deflection [m]: [x_b, xi] = [[cos, sin], [-sin, cos]](theta) [X, Y].
    """
    c, s = math.cos(theta), math.sin(theta)
    X, Y = np.asarray(X, dtype=float), np.asarray(Y, dtype=float)
    return c * X + s * Y, -s * X + c * Y


def inertial_marker_positions(theta: float, positions: np.ndarray, deflections: np.ndarray,
                              r: float) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of Eq. 70: markers at body coordinates (r + l_vk, xi_k) seen in the inertial frame [m]."""
    c, s = math.cos(theta), math.sin(theta)
    xb = r + np.asarray(positions, dtype=float)
    xi = np.asarray(deflections, dtype=float)
    return c * xb - s * xi, s * xb + c * xi


def marker_matrix(positions: Sequence[float], N: int, l: float,
                  basis: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
    """H[k, j] = phi_j(l_vk), shape (M, N) [1] (Eq. 71).

    basis: x [m] -> psi(x), shape (k, N), the basis the deflection is fitted onto (e.g.
    the clamped finite-element modes, ``StructuralModel.deflection_basis``); None: the N
    comparison functions of Eq. 55.
    """
    x = np.asarray(positions, dtype=float)
    if basis is None:
        return comparison_functions(x, N, l)
    H = np.asarray(basis(x), dtype=float)
    if H.shape != (x.size, N):
        raise InvalidValue(f"basis gives shape {H.shape} at {x.size} markers, expected ({x.size}, {N})")
    return H


def least_squares_eta(H: np.ndarray, deflections: np.ndarray) -> np.ndarray:
    """Eq. 71: eta [m] minimising |H eta - xi|, by the pseudo-inverse of H."""
    return np.linalg.lstsq(H, np.asarray(deflections, dtype=float), rcond=None)[0]


def eta_covariance(H: np.ndarray, noise_std: float) -> np.ndarray:
    """Covariance [m^2] of the least-squares eta for i.i.d. deflection noise: sigma^2 (H^T H)^-1."""
    return noise_std**2 * np.linalg.inv(H.T @ H)


def lowpass_coefficient(cutoff: float, sample_period: float) -> float:
    """a = exp(-omega_c T_s) of the discrete first-order low-pass (0 cutoff: no filter, a = 0)."""
    return math.exp(-cutoff * sample_period) if cutoff > 0 else 0.0


# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Estimate:
    """One published estimate: theta [rad], theta_dot [rad/s], eta [m], eta_dot [m/s]."""

    theta: float
    theta_dot: float
    eta: np.ndarray
    eta_dot: np.ndarray

    def vector(self) -> np.ndarray:
        return np.concatenate([[self.theta, self.theta_dot], self.eta, self.eta_dot])


class MarkerEstimator:
    """The sampled marker chain: noise, Eq. 71, differences, low-pass, latency.

    Args:
        positions: marker positions l_vk from the beam root [m], M >= N distinct values in (0, l]
        N: coordinates of the estimate (Galerkin functions, or the basis' columns)
        l: beam length [m]
        sample_period: T_s [s] (the testbed: 0.01)
        noise_std: standard deviation of the deflection noise [m]
        theta_noise_std: standard deviation of the theta noise [rad]
        seed: seed of the noise generator (PCG64)
        latency: L, whole samples of delay of the published estimate
        cutoff: omega_c [rad/s] of the rate low-pass (0: no filter; the authors: 40)
        basis: the basis of the Eq. 71 fit, x [m] -> psi(x) of shape (k, N) (:func:`marker_matrix`);
            None: the comparison functions. The estimate's eta are its coordinates.
    """

    def __init__(self, positions: Sequence[float], N: int, l: float, sample_period: float = 0.01,
                 noise_std: float = 0.0, theta_noise_std: float = 0.0, seed: int = 0,
                 latency: int = 0, cutoff: float = 0.0,
                 basis: Callable[[np.ndarray], np.ndarray] | None = None):
        self.N = validate_n_functions(N)
        pos = np.asarray(positions, dtype=float)
        for name, v in (("sample_period", sample_period),):
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(name, v, "a finite value > 0 s")
        for name, v in (("noise_std", noise_std), ("theta_noise_std", theta_noise_std),
                        ("cutoff", cutoff)):
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(name, v, "a finite value >= 0")
        if isinstance(latency, bool) or int(latency) != latency or latency < 0:
            raise ParameterError("latency", latency, "an integer >= 0 (samples)")
        if isinstance(seed, bool) or int(seed) != seed or seed < 0:
            raise ParameterError("seed", seed, "an integer >= 0")
        for k, x in enumerate(pos, start=1):
            if not (math.isfinite(x) and 0.0 < x <= l):
                raise ParameterError(f"marker_position[{k}]", float(x), f"(0, l = {l:g}] m")
        if pos.size < self.N or np.unique(pos).size < self.N:
            raise ParameterError("marker_position", pos.tolist(),
                                 f"at least N = {self.N} distinct positions (Eq. 71 needs H of full rank)")
        self.positions, self.l = pos, float(l)
        self.sample_period = float(sample_period)
        self.noise_std, self.theta_noise_std = float(noise_std), float(theta_noise_std)
        self.seed, self.latency, self.cutoff = int(seed), int(latency), float(cutoff)
        self.H = marker_matrix(pos, self.N, l, basis)
        if np.linalg.matrix_rank(self.H) < self.N:
            raise ParameterError("marker_position", pos.tolist(), "positions giving H full column rank")
        self.H_pinv = np.linalg.pinv(self.H)
        self.a = lowpass_coefficient(self.cutoff, self.sample_period)
        self.reset()

    @property
    def M(self) -> int:
        return self.positions.size

    def reset(self) -> None:
        """No samples taken, generator re-seeded."""
        self.rng = np.random.Generator(np.random.PCG64(self.seed))
        self.n_samples = 0
        self._prev = None                     # last raw [theta, eta]
        self._rate = np.zeros(1 + self.N)     # filtered [theta_dot, eta_dot]
        self._buffer: deque = deque(maxlen=self.latency + 1)

    # -- one sample ---------------------------------------------------------------------------
    def measure(self, theta: float, deflections: np.ndarray) -> np.ndarray:
        """Raw [theta, eta] of one noisy measurement (advances the generator when noise > 0)."""
        xi = np.asarray(deflections, dtype=float)
        if xi.shape != (self.M,):
            raise InvalidValue(f"deflections: {xi.size} given, allowed {self.M} (one per marker)")
        th = float(theta)
        if self.theta_noise_std > 0:
            th += self.theta_noise_std * self.rng.standard_normal()
        if self.noise_std > 0:
            xi = xi + self.noise_std * self.rng.standard_normal(self.M)
        return np.concatenate([[th], self.H_pinv @ xi])

    def sample(self, theta: float, deflections: np.ndarray) -> Estimate:
        """Take one sample of theta [rad] and the marker deflections [m]; return the published estimate."""
        z = self.measure(theta, deflections)
        if self._prev is not None:
            raw_rate = (z - self._prev) / self.sample_period
            self._rate = self.a * self._rate + (1.0 - self.a) * raw_rate
        self._prev = z
        self._buffer.append(np.concatenate([z[:1], self._rate[:1], z[1:], self._rate[1:]]))
        self.n_samples += 1
        return self.output()

    def sample_inertial(self, theta: float, X: np.ndarray, Y: np.ndarray) -> Estimate:
        """A sample from inertial marker positions (Eq. 70 first); noise is added to the deflections."""
        _, xi = body_frame_deflection(theta, X, Y)
        return self.sample(theta, xi)

    def output(self) -> Estimate:
        """The published estimate: the one of L samples ago (the oldest held before L samples)."""
        if not self._buffer:
            N = self.N
            return Estimate(0.0, 0.0, np.zeros(N), np.zeros(N))
        v = self._buffer[0]
        N = self.N
        return Estimate(float(v[0]), float(v[1]), v[2:2 + N].copy(), v[2 + N:].copy())

    # -- state -------------------------------------------------------------------------------
    def get_state(self) -> dict:
        """Everything needed to resume, JSON-friendly (lists, ints, the PCG64 state dict)."""
        return {"n_samples": self.n_samples,
                "prev": None if self._prev is None else self._prev.tolist(),
                "rate": self._rate.tolist(),
                "buffer": [b.tolist() for b in self._buffer],
                "rng": self.rng.bit_generator.state}

    def set_state(self, s: dict) -> None:
        self.n_samples = int(s["n_samples"])
        self._prev = None if s["prev"] is None else np.array(s["prev"], dtype=float)
        self._rate = np.array(s["rate"], dtype=float)
        self._buffer = deque((np.array(b, dtype=float) for b in s["buffer"]), maxlen=self.latency + 1)
        bg = np.random.PCG64()
        bg.state = s["rng"]
        self.rng = np.random.Generator(bg)
