"""Interface descriptions of the SASA FMUs: one list of variable specs per component.

A :class:`VarSpec` says everything the FMU exposes about one scalar variable: name, causality,
variability, type, unit, description, start value and, for parameters, the allowed range. The
same list drives

* the FMI 2.0 shells (:mod:`sasa.fmi.shells`): registration of the variables with pythonfmu,
  parameter validation, NaN checks, the value references (= position in the list);
* the build (:mod:`sasa.fmi.build`): ``unit`` attributes, <UnitDefinitions>, ``min``/``max``
  and ModelStructure (Outputs with their direct input dependencies, InitialUnknowns) written into
  modelDescription.xml, which pythonfmu leaves out.

The variable lists depend on the build-time sizes N (beam coordinates: Galerkin functions, or
the clamped modes of the controller's and the markers' fem basis), n (patches) and
M (markers). Each component's list is one function here (``plant_variables``...); the registry
(:mod:`sasa.fmi.registry`) names the components and turns a list into an :class:`Interface`.
Names and value references are a contract (the rule: :mod:`sasa.fmi.registry`).

The item names of the integer codes (FMI <Enumeration> variables) are written once, here or in
the physics module that validates them (:data:`sasa.params.ACTUATOR_READINGS`,
:data:`sasa.params.DISCRETISATIONS`); :mod:`sasa.fmi.reader` decodes the codes with the same
tuples.
"""
from __future__ import annotations

import re
import math
from dataclasses import dataclass, field

from ..cosim.conventions import rate_input_name
from ..errors import InvalidValue, UnknownName
from ..params import (ACTUATOR_READINGS, DISCRETISATIONS, ControlGains,
                      default_marker_positions, table1)

__all__ = ["UNITS", "Range", "VarSpec", "Interface", "Fmi3Variable", "fmi3_variables",
           "item_names", "default_marker_positions", "default_patches", "model_parameters",
           "design_parameters", "plant_variables", "controller_variables", "reference_variables",
           "markers_variables", "voltage_variables", "robust_controller_variables",
           "integral_controller_variables",
           "CONTROLLER_INPUTS", "CONTROLLER_OUTPUTS", "METRICS", "SAMPLE_DELAYS", "SAMPLE_HOLDS",
           "ECHO_DELAY", "SAMPLE_PERIOD_STEP",
           "REFERENCE_PROFILES", "VOLTAGE_PROFILES", "rate_input_name"]

# --------------------------------------------------------------------------------------------
# Units: name -> SI base-unit exponents (FMI 2.0 BaseUnit attributes kg, m, s, A, K, mol, cd, rad)
UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "V/s": {"kg": 1, "m": 2, "s": -4, "A": -1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "J": {"kg": 1, "m": 2, "s": -2},
    "kg": {"kg": 1},
    "kg/m": {"kg": 1, "m": -1},
    "kg/m3": {"kg": 1, "m": -3},
    "kg.m2": {"kg": 1, "m": 2},
    "kg.m2/s": {"kg": 1, "m": 2, "s": -1},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "m/V": {"kg": -1, "m": -1, "s": 3, "A": 1},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "Hz": {"s": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.s/rad": {"kg": 1, "m": 1, "s": -1, "rad": -1},
    "N.s/m2": {"kg": 1, "m": -1, "s": -1},
    "V.s/rad": {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1},
    "V/rad": {"kg": 1, "m": 2, "s": -3, "A": -1, "rad": -1},
    "V/(rad.s)": {"kg": 1, "m": 2, "s": -4, "A": -1, "rad": -1},
}


@dataclass(frozen=True)
class Range:
    """Allowed values of a parameter: lo/hi bounds (None: unbounded), open or closed."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple | None = None  # for enumerations: the allowed values with their meaning
    labels: tuple | None = None
    items: tuple | None = None    # FMI <Enumeration> item names of the choices (identifiers)

    def contains(self, v) -> bool:
        if self.choices is not None:
            return v in self.choices
        if isinstance(v, float) and not math.isfinite(v):
            return False
        if self.lo is not None and (v < self.lo or (self.lo_open and v == self.lo)):
            return False
        if self.hi is not None and (v > self.hi or (self.hi_open and v == self.hi)):
            return False
        return True

    def text(self, unit: str | None = None) -> str:
        if self.choices is not None:
            return "one of " + ", ".join(
                f"{c} ({lab})" if self.labels else str(c)
                for c, lab in zip(self.choices, self.labels or self.choices))
        u = f" {unit}" if unit and unit != "1" else ""
        if self.lo is not None and self.hi is not None:
            return (f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}"
                    f"{')' if self.hi_open else ']'}{u}")
        if self.lo is not None:
            return f"finite, {'>' if self.lo_open else '>='} {self.lo:g}{u}"
        if self.hi is not None:
            return f"finite, {'<' if self.hi_open else '<='} {self.hi:g}{u}"
        return "a finite number"

    def xml_min_max(self) -> dict[str, str]:
        """min/max attributes for modelDescription.xml (only closed bounds are exact in FMI)."""
        attrs = {}
        if self.choices is not None and all(isinstance(c, int) and not isinstance(c, bool)
                                            for c in self.choices):
            attrs["min"], attrs["max"] = str(min(self.choices)), str(max(self.choices))
        else:
            if self.lo is not None and not self.lo_open:
                attrs["min"] = repr(float(self.lo)) if isinstance(self.lo, float) else str(self.lo)
            if self.hi is not None and not self.hi_open:
                attrs["max"] = repr(float(self.hi)) if isinstance(self.hi, float) else str(self.hi)
        return attrs


POSITIVE = Range(0.0, None, lo_open=True)
NON_NEGATIVE = Range(0.0, None)
FINITE = Range()


@dataclass(frozen=True)
class VarSpec:
    """One scalar FMI variable.

    Attributes:
        name: FMI name (structured naming: ``eta[1]``)
        causality: "parameter", "input" or "output"
        variability: "fixed", "tunable", "discrete" or "continuous"
        type: "Real", "Integer" or "Boolean"
        unit: unit name from :data:`UNITS` (Real only; Integer/Boolean carry none in FMI 2.0)
        description: one line, ends with the unit in brackets for a human reader
        start: start value (parameters, inputs)
        range: allowed values of a parameter (checked at fmi2ExitInitializationMode)
        depends_on: for outputs, the names of the inputs they depend on directly (feedthrough)
        key: group name (``eta`` for ``eta[1]``...) and index (0-based) for array members
    """

    name: str
    causality: str
    variability: str
    type: str = "Real"
    unit: str | None = None
    description: str = ""
    start: float | int | bool | None = None
    range: Range | None = None
    depends_on: tuple[str, ...] = ()
    key: tuple[str, int | None] = (None, None)

    def __post_init__(self):
        if self.type == "Real" and self.unit not in UNITS:
            raise InvalidValue(f"{self.name}: unknown unit {self.unit!r} (allowed: {', '.join(UNITS)})")
        if self.type != "Real" and self.unit is not None:
            raise InvalidValue(f"{self.name}: unit {self.unit!r} on a {self.type} variable (allowed: "
                               "None; only Real variables carry a unit in FMI 2.0)")
        if self.key == (None, None):
            base, _, rest = self.name.partition("[")
            idx = int(rest[:-1]) - 1 if rest else None
            object.__setattr__(self, "key", (base, idx))

    @property
    def group(self) -> str:
        return self.key[0]

    @property
    def index(self) -> int | None:
        return self.key[1]

    @property
    def initial(self) -> str | None:
        """FMI initial attribute: outputs are "calculated" (listed in InitialUnknowns)."""
        return "calculated" if self.causality == "output" else None

    @property
    def items(self) -> tuple[str, ...] | None:
        """Item names of an FMI <Enumeration> variable (codes 0, 1, ...); None otherwise."""
        return self.range.items if self.range is not None else None

    @property
    def declared_type(self) -> str | None:
        """Name of the enumeration's type definition (``actuator_reading`` -> ``ActuatorReading``)."""
        if self.items is None:
            return None
        return "".join(w[:1].upper() + w[1:] for w in self.name.split("_"))


@dataclass
class Interface:
    """The variable list of one FMU, with lookups by name and by group."""

    model_name: str
    description: str
    variables: list[VarSpec]
    dims: dict = field(default_factory=dict)

    def __post_init__(self):
        names = [v.name for v in self.variables]
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise InvalidValue(f"{self.model_name}: duplicate variable names {dup} (allowed: distinct names)")
        self.by_name = {v.name: vr for vr, v in enumerate(self.variables)}

    def vrs(self, causality: str | None = None, group: str | None = None) -> list[int]:
        """Value references (positions) of the variables with the given causality / group."""
        return [vr for vr, v in enumerate(self.variables)
                if (causality is None or v.causality == causality)
                and (group is None or v.group == group)]

    def group_slice(self, group: str) -> slice:
        """The contiguous range of value references of an array group (``eta`` -> eta[1..N])."""
        vrs = self.vrs(group=group)
        if not vrs or vrs != list(range(vrs[0], vrs[-1] + 1)):
            raise UnknownName(f"{self.model_name}: group {group!r} is not a contiguous array (allowed: "
                              "the name of an array group)")
        return slice(vrs[0], vrs[-1] + 1)

    def __iter__(self):
        return iter(self.variables)

    def __len__(self):
        return len(self.variables)


# --------------------------------------------------------------------------------------------
# Builders for variable groups

def _par(name, start, unit, desc, rng=FINITE, type_="Real", variability="fixed"):
    if type_ == "Real":
        start = float(start)
        desc = f"{desc} [{unit}]"
    return VarSpec(name, "parameter", variability, type_, unit if type_ == "Real" else None,
                   desc, start, rng)


def _pairs(items) -> list[tuple[str, str]]:
    """(item name, meaning) of each entry of an items tuple (a bare name means itself)."""
    return [(it, it) if isinstance(it, str) else tuple(it) for it in items]


def item_names(items) -> tuple[str, ...]:
    """The item names of an items tuple (names, or (name, meaning) pairs): code k is entry k."""
    return tuple(name for name, _ in _pairs(items))


def _enum(name, start, items, desc):
    """An integer code parameter written as an FMI <Enumeration>: ``items`` are the
    item names (identifiers a scenario may give instead of the number) or (name, meaning) pairs;
    codes are 0, 1, ... in order. Get and set it as an Integer (FMI 2.0) or Int64 (FMI 3.0)."""
    pairs = _pairs(items)
    names = tuple(n for n, _ in pairs)
    labels = tuple(lab for _, lab in pairs)
    if any(not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", n) for n in names) or len(set(names)) < len(names):
        raise InvalidValue(f"{name}: enumeration item names {names} (allowed: distinct identifiers)")
    choices = tuple(range(len(pairs)))
    return VarSpec(name, "parameter", "fixed", "Integer", None,
                   f"{desc}: " + ", ".join(f"{i} {lab}" for i, lab in enumerate(labels)),
                   int(start), Range(choices=choices, labels=labels, items=names))


def default_patches(n: int, l: float) -> list[tuple[float, float]]:
    """Default patch spans [m]: Table 1 for the first two; more patches share the rest evenly."""
    base = [(p.start, p.end) for p in table1().patches]
    if n <= len(base):
        return base[:n]
    out = list(base)
    start = base[-1][1] + 0.0047
    width = (l - start) / (n - len(base))
    for k in range(n - len(base)):
        a = start + k * width
        out.append((a, a + 0.9 * width))
    return out


def model_parameters(n: int, M: int) -> list[VarSpec]:
    """The model quantities of docs/model.md section 1 (SasaParams field names), Table 1 defaults."""
    p = table1()
    v = [
        _par("l", p.l, "m", "beam length", POSITIVE),
        _par("w", p.w, "m", "beam and PZT width", POSITIVE),
        _par("t_b", p.t_b, "m", "beam thickness", POSITIVE),
        _par("t_p", p.t_p, "m", "PZT thickness", POSITIVE),
        _par("E_b", p.E_b, "Pa", "Young's modulus of the beam", POSITIVE),
        _par("E_p", p.E_p, "Pa", "Young's modulus of the PZT", POSITIVE),
        _par("rho_b", p.rho_b, "kg/m3", "density of the beam", POSITIVE),
        _par("rho_p", p.rho_p, "kg/m3", "density of the PZT", POSITIVE),
        _par("d31", p.d31, "m/V", "piezoelectric coefficient (its sign sets the voltage polarity; "
             "non-zero)", FINITE),
        _par("r", p.r, "m", "bus radius (beam root radius)", NON_NEGATIVE),
        _par("J_theta", p.J_theta, "kg.m2", "bus inertia", POSITIVE),
        _par("mu", p.mu, "s", "Kelvin-Voigt damping constant", NON_NEGATIVE),
        _par("V_max", p.V_max, "V", "actuator saturation: voltages are clipped to +-V_max", POSITIVE),
    ]
    for i, (a, b) in enumerate(default_patches(n, p.l)):
        v.append(_par(f"patch_start[{i + 1}]", a, "m", f"start of PZT patch {i + 1} from the beam root "
                      "(0 <= start < end <= l, no overlap)", NON_NEGATIVE))
        v.append(_par(f"patch_end[{i + 1}]", b, "m", f"end of PZT patch {i + 1} from the beam root",
                      POSITIVE))
    # reorder so that each array is contiguous: patch_start[1..n], then patch_end[1..n]
    v = v[:13] + [x for x in v[13:] if x.group == "patch_start"] + \
        [x for x in v[13:] if x.group == "patch_end"]
    for k, pos in enumerate(default_marker_positions(M, p.l)):
        v.append(_par(f"marker_position[{k + 1}]", pos, "m",
                      f"position of marker {k + 1} from the beam root (0 < position <= l): "
                      "point mass and deflection output", POSITIVE))
    for k in range(M):
        v.append(_par(f"marker_mass[{k + 1}]", 0.0, "kg",
                      f"point mass of marker {k + 1} on each beam (testbed: 0.8e-3)", NON_NEGATIVE))
    v += [
        _par("m_b", 0.0, "kg/m", "beam mass per length override; 0 means rho_b w t_b "
             "(testbed: 0.040426488)", NON_NEGATIVE),
        _enum("actuator_reading", 0, ACTUATOR_READINGS,
              "reading of the actuator constant c (docs/model.md section 3)"),
        _par("bearing_friction", p.bearing_friction, "N.m.s/rad",
             "viscous friction of the bus bearing", NON_NEGATIVE),
    ]
    return v


METRICS = ("euclidean", "mass", "pullback")
"""``metric`` codes 0, 1, 2 of SasaController (sasa.control.metric_matrix, pullback_metric)."""
SAMPLE_DELAYS = (("none", "the host applies V from the instant the inputs were measured "
                          "(Gauss-Seidel, either order)"),
                 ("one_period", "one period later (Jacobi): predict over it first"),
                 ("echo", "read at each sample from the plant's echo V_applied (none while it "
                          "equals the last V, one period while it equals the one before; none "
                          "while V_applied is unconnected)"))
"""``sample_delay`` codes 0, 1, 2 of SasaController: periods between measurement and application,
or (2) that number read from the plant's echo of the voltage it held (:data:`ECHO_DELAY`)."""
ECHO_DELAY = 2
"""The ``sample_delay`` code that reads the delay from the ``V_applied`` echo."""
SAMPLE_PERIOD_STEP = -1.0
"""The default ``sample_period``: any value < 0 means the communication step of each doStep."""
SAMPLE_HOLDS = (("theta", "each prediction starts from the measured state"),
                ("model", "from the controller's internal model, the plant's attitude put where "
                          "the law puts the model's (needs the plant state: diverges behind the "
                          "marker chain)"))
"""``sample_hold`` codes 0, 1 of SasaController: the hold of :class:`sasa.sampled.SampledController`."""
REFERENCE_PROFILES = ("sine", "step", ("septic", "smooth rest-to-rest (septic)"))
"""``profile`` codes 0, 1, 2 of SasaReference (:class:`sasa.trajectory.Trajectory`)."""
VOLTAGE_PROFILES = ("step", "sine")
"""``profile`` codes 0, 1 of SasaVoltage."""


def design_parameters(N: int, what: str = "design_model") -> list[VarSpec]:
    """The basis of the beam coordinates eta: ``what`` (0 Galerkin, 1 FE clamped modes)
    and ``design_elements``. The number of coordinates is the build size N for either basis, so
    the variable list does not depend on the choice."""
    return [
        _enum(what, 0, DISCRETISATIONS, f"basis of the {N} beam coordinates eta[1..{N}] (the build "
              f"size N; docs/model.md section 11): the comparison functions of Eq. 55 "
              f"(galerkin) or the {N} lowest clamped modes of the finite-element beam (fem)"),
        VarSpec("design_elements", "parameter", "fixed", "Integer", None,
                f"number of Hermite finite elements per beam of the fem basis ({what} = 1), "
                "like SasaPlant's fem_elements [1]", 60, Range(2, None)),
    ]


# --------------------------------------------------------------------------------------------
# The variable lists of the components (sasa.fmi.registry names them)

def reference_variables() -> list[VarSpec]:
    """SasaReference.fmu: the desired trajectory (see :mod:`sasa.trajectory`)."""
    v = [
        VarSpec("theta_d", "output", "continuous", unit="rad", description="desired attitude [rad]"),
        VarSpec("theta_d_dot", "output", "continuous", unit="rad/s",
                description="desired attitude rate [rad/s]"),
        VarSpec("theta_d_ddot", "output", "continuous", unit="rad/s2",
                description="desired attitude acceleration [rad/s2]"),
        _enum("profile", 0, REFERENCE_PROFILES, "reference profile"),
        _par("amplitude", 1e-3, "rad", "amplitude: sine amplitude or final slew angle", FINITE),
        _par("frequency", 0.02, "Hz", "sine frequency", NON_NEGATIVE),
        _par("start_time", 0.0, "s", "time the profile starts (0 before)", FINITE),
        _par("duration", 10.0, "s", "duration of the smooth slew", POSITIVE),
    ]
    return v


def plant_variables(N: int = 4, n: int = 2, M: int = 6) -> list[VarSpec]:
    """SasaPlant.fmu: bus + two flexible composite beams with PZT patches."""
    v: list[VarSpec] = []
    for i in range(n):
        v.append(VarSpec(f"V[{i + 1}]", "input", "continuous", unit="V", start=0.0,
                         description=f"voltage on PZT patch {i + 1} of both beams at the start "
                                     f"of each communication step (held, or ramped by "
                                     f"V_rate[{i + 1}]) [V]"))
    out = [("theta", "rad", "bus attitude"), ("theta_dot", "rad/s", "bus angular rate")]
    for name, unit, desc in out:
        v.append(VarSpec(name, "output", "continuous", unit=unit, description=f"{desc} [{unit}]"))
    for j in range(N):
        v.append(VarSpec(f"eta[{j + 1}]", "output", "continuous", unit="m",
                         description=f"Galerkin coordinate {j + 1} of the beam deflection [m]"))
    for j in range(N):
        v.append(VarSpec(f"eta_dot[{j + 1}]", "output", "continuous", unit="m/s",
                         description=f"rate of Galerkin coordinate {j + 1} [m/s]"))
    v.append(VarSpec("tip_deflection", "output", "continuous", unit="m",
                     description="beam tip deflection xi(l) [m]"))
    for k in range(M):
        v.append(VarSpec(f"marker_deflection[{k + 1}]", "output", "continuous", unit="m",
                         description=f"beam deflection at marker {k + 1} (marker_position[{k + 1}]) [m]"))
    v.append(VarSpec("root_strain", "output", "continuous", unit="1",
                     description="bending strain at the beam root surface [1]"))
    v.append(VarSpec("angular_momentum", "output", "continuous", unit="kg.m2/s",
                     description="total angular momentum z1 = m11 theta_dot + 2 C eta_dot (Eq. 30) "
                                 "[kg.m2/s]"))
    v += model_parameters(n, M)
    v += [
        _enum("discretisation", 0, DISCRETISATIONS,
              "beam discretisation: N comparison functions or fem_modes finite-element modes"),
        VarSpec("fem_modes", "parameter", "fixed", "Integer", None,
                "number K of clamped finite-element modes kept (discretisation = 1) [1]", 8,
                Range(1, None)),
        VarSpec("fem_elements", "parameter", "fixed", "Integer", None,
                "number of Hermite finite elements per beam (discretisation = 1) [1]", 60,
                Range(2, None)),
        _par("theta_0", 0.0, "rad", "initial bus attitude"),
        _par("theta_dot_0", 0.0, "rad/s", "initial bus rate"),
    ]
    for j in range(N):
        v.append(_par(f"eta_0[{j + 1}]", 0.0, "m",
                      f"initial Galerkin coordinate {j + 1} (projected for fem)"))
    for j in range(N):
        v.append(_par(f"eta_dot_0[{j + 1}]", 0.0, "m/s", f"initial rate of Galerkin coordinate {j + 1}"))
    v.append(VarSpec("clamped", "parameter", "fixed", "Boolean", None,
                     "bus held fixed (theta = theta_dot = 0): the cantilever test of Sec. V.A",
                     False, Range(choices=(False, True))))
    for i in range(n):
        v.append(VarSpec(rate_input_name(f"V[{i + 1}]"), "input", "continuous", unit="V/s", start=0.0,
                         description=f"rate of V[{i + 1}] over the communication step: the plant "
                                     f"applies V[{i + 1}] + V_rate[{i + 1}] (t - t_k) (first-order "
                                     "hold); 0 holds V constant (zero-order hold) [V/s]"))
    for i in range(n):
        v.append(VarSpec(f"V_applied[{i + 1}]", "output", "discrete", unit="V",
                         description=f"echo of the voltage V[{i + 1}] the plant held (at the start "
                                     "of its last communication step; before the first step: "
                                     f"V[{i + 1}] at initialisation), for SasaController's "
                                     "V_applied (sample_delay = 2) [V]"))
    v.append(_par("bearing_coulomb", 0.0, "N.m", "Coulomb (kinetic) friction torque of the bus "
                  "bearing while the bus turns, against its rate; 0: none (sasa.friction)",
                  NON_NEGATIVE))
    v.append(_par("bearing_breakaway", 0.0, "N.m", "breakaway (stiction) torque of the bus "
                  "bearing: a bus at rest stays stuck while the torque holding it is at most "
                  "this; 0: equal to bearing_coulomb, else at least bearing_coulomb "
                  "(sasa.friction)", NON_NEGATIVE))
    return v


def controller_variables(N: int = 4, n: int = 2, M: int = 6) -> list[VarSpec]:
    """SasaController.fmu: the SASA control law with voltage allocation and saturation."""
    g = ControlGains()
    inputs = [("theta", "rad", "measured bus attitude"), ("theta_dot", "rad/s", "measured bus rate")]
    inputs += [(f"eta[{j + 1}]", "m", f"measured design coordinate {j + 1} (Galerkin amplitude "
                f"for design_model = 0, clamped-mode amplitude for 1)") for j in range(N)]
    inputs += [(f"eta_dot[{j + 1}]", "m/s", f"measured rate of design coordinate {j + 1}")
               for j in range(N)]
    inputs += [("theta_d", "rad", "desired attitude"), ("theta_d_dot", "rad/s", "desired rate"),
               ("theta_d_ddot", "rad/s2", "desired acceleration")]
    v = [VarSpec(name, "input", "continuous", unit=u, start=0.0, description=f"{d} [{u}]")
         for name, u, d in inputs]
    all_in = tuple(name for name, _, _ in inputs)
    eta_in = tuple(name for name in all_in if name.startswith("eta"))
    for i in range(n):
        v.append(VarSpec(f"V[{i + 1}]", "output", "continuous", unit="V", depends_on=all_in,
                         description=f"voltage for PZT patch {i + 1} (least squares over the driven "
                                     "patches, clipped to +-V_max) [V]"))
    for j in range(N):
        v.append(VarSpec(f"tau[{j + 1}]", "output", "continuous", unit="N", depends_on=all_in,
                         description=f"desired generalised force on eta[{j + 1}] (Eq. 67) [N]"))
    v.append(VarSpec("theta_r_dot", "output", "continuous", unit="rad/s",
                     depends_on=("theta", "theta_d", "theta_d_dot"),
                     description="reference rate theta_d_dot - lambda_theta (theta - theta_d) [rad/s]"))
    v.append(VarSpec("s_theta", "output", "continuous", unit="rad/s",
                     depends_on=("theta", "theta_dot", "theta_d", "theta_d_dot"),
                     description="sliding variable theta_dot - theta_r_dot [rad/s]"))
    v.append(VarSpec("saturated", "output", "discrete", "Boolean", None,
                     "true when a voltage is clipped at +-V_max", depends_on=all_in))
    v.append(VarSpec("lyapunov", "output", "continuous", unit="J",
                     depends_on=("theta", "theta_dot") + eta_in + ("theta_d", "theta_d_dot"),
                     description="Lyapunov function V_L = 1/2 q_s^T M q_s [J]"))
    v += [
        _par("lambda_theta", g.lambda_theta, "1/s", "attitude error gain", POSITIVE),
        _par("K_theta", g.K_theta, "N.s/rad", "sliding gain on s_theta (scaled by l in Eq. 66)",
             POSITIVE),
        _par("K_xi", g.K_xi, "N.s/m2", "beam damping gain (Eq. 67)", POSITIVE),
        _par("delta", g.delta, "1", "fraction of the beam stiffness cancelled", Range(0.0, 1.0)),
    ]
    for i in range(n):
        v.append(VarSpec(f"drive[{i + 1}]", "parameter", "fixed", "Boolean", None,
                         f"patch {i + 1} is driven by the controller (default: patch 1 only, "
                         "paper configuration 1)", i == 0, Range(choices=(False, True))))
    # the controller's own copy of the model (V_max is shared with the control parameters)
    v += model_parameters(n, M)
    # the sampled-data realisation (sasa.sampled)
    v.append(_par("sample_period", SAMPLE_PERIOD_STEP, "s", "< 0 (the default): the sampled-data "
                  "realisation at the communication step of each doStep (the continuous law's "
                  "voltage before the first doStep); 0: the continuous law, its states advanced "
                  "with the inputs held (zero-order hold); > 0: the sampled-data realisation at "
                  "this period (the mean voltage of the law run on the controller's model over the "
                  "period, sasa.sampled), to be equal to the communication step", FINITE))
    v.append(_enum("sample_delay", ECHO_DELAY, SAMPLE_DELAYS,
                   "periods between the measurement and the application of V (sample_period != 0)"))
    # the design model and the metric (docs/model.md section 11)
    v += design_parameters(N)
    v.append(_enum("metric", 0, METRICS,
                   "metric W of the minimum-norm Eq. 66 and of the least-squares allocation "
                   "(Eqs. 63-65; docs/model.md section 11): the paper's W = I in the design "
                   "coordinates (euclidean), the coordinate-free W = A (mass), or the Galerkin-4 "
                   "Euclidean metric carried to the design basis (pullback)"))
    v.append(_enum("sample_hold", 0, SAMPLE_HOLDS,
                   "the sampled-data realisation's held voltage (sample_period != 0; sasa.sampled)"))
    for i in range(n):
        v.append(VarSpec(f"V_applied[{i + 1}]", "input", "continuous", unit="V", start=math.nan,
                         description=f"the voltage the plant held on patch {i + 1} over its last "
                                     f"step (SasaPlant's V_applied[{i + 1}]): sample_delay = 2 "
                                     "compares it with the last outputs V to tell whether the "
                                     "host applies V at once or one step late; NaN (the start "
                                     "value): unconnected [V]"))
    return v


def robust_controller_variables(N: int = 4, n: int = 2, M: int = 6) -> list[VarSpec]:
    """SasaRobustController.fmu: the robust law of :mod:`sasa.robust`, with SasaController's
    inputs and its outputs V[1..n] and saturated (the same names, units, causalities,
    variabilities and dependencies), SasaController's physical parameters (its design model) and
    the law's own tuning."""
    from dataclasses import replace
    from ..robust import RobustTuning
    # SasaController's inputs but its optional echo V_applied (sample_delay = 2), which this law
    # does without
    ctl = [x for x in controller_variables(N, n, M) if x.group != "V_applied"]
    v = [x for x in ctl if x.causality == "input"]
    for x in ctl:
        if x.group == "V":
            v.append(replace(x, description=f"voltage for PZT patch {x.index + 1}: s_i u over the "
                             "driven patches (s_i the sign of its static gain), clipped to "
                             "+-V_max [V]"))
    v += [x for x in ctl if x.name == "saturated"]
    all_in = tuple(x.name for x in ctl if x.causality == "input")
    v += [
        VarSpec("u", "output", "continuous", unit="V", depends_on=all_in,
                description="the law's signal u = u_ff + u_fb + u_d before clipping [V]"),
        VarSpec("theta_ref", "output", "continuous", unit="rad",
                description="the reference model's attitude r [rad]"),
    ]
    t = RobustTuning()
    v += [
        _par("bandwidth", t.bandwidth, "rad/s", "crossover of the integral loop on the design "
             "model: k_i = bandwidth / g_u", POSITIVE),
        _par("reference_bandwidth", t.reference_bandwidth, "rad/s",
             "critically damped reference model of the command", POSITIVE),
        _par("rolloff", t.rolloff, "rad/s", "second-order roll-off of the attitude error "
             "(0: none)", NON_NEGATIVE),
        _par("rolloff_damping", t.rolloff_damping, "1", "damping ratio of the roll-off",
             POSITIVE),
        _par("feedforward", t.feedforward, "1", "weight of the static-inverse feedforward "
             "(0: none, 1: the design model's)", FINITE),
        _par("lead_samples", t.lead_samples, "1", "lead of the feedforward in host steps",
             NON_NEGATIVE),
        _par("damping_gain", t.damping_gain, "V.s/rad", "collocated beam damping: u_d = "
             "-damping_gain times the driven patches' slope-difference rate, which the law "
             "differentiates from eta (0: none)",
             NON_NEGATIVE),
        _par("damping_frequency", t.damping_frequency, "rad/s", "centre w_b of the damping "
             "band-pass (0: the design model's first beam mode)", NON_NEGATIVE),
        _par("damping_width", t.damping_width, "1", "damping ratio of the damping band-pass",
             POSITIVE),
        _par("damping_phase", t.damping_phase, "rad", "phase lead of the damping band-pass at "
             "w_b (for the hold and the latency)", Range(-math.pi / 2, math.pi / 2)),
        _par("damping_rolloff", t.damping_rolloff, "1", "low-pass of the damping path at this "
             "multiple of w_b (0: none)", NON_NEGATIVE),
        _par("first_period", 0.01, "s", "sample period of the outputs before the first step; "
             "every doStep discretises the law at its own step h (the sample period follows "
             "the host's step)", POSITIVE),
    ]
    for i in range(n):
        v.append(VarSpec(f"drive[{i + 1}]", "parameter", "fixed", "Boolean", None,
                         f"patch {i + 1} is driven by the controller (default: every patch)",
                         True, Range(choices=(False, True))))
    v += model_parameters(n, M)
    v += [
        _enum("design_model", 1, DISCRETISATIONS,
              "model of the static gains g_i (the eta inputs are Galerkin coordinates either way)"),
        VarSpec("design_modes", "parameter", "fixed", "Integer", None,
                "number of clamped finite-element modes of the design model (design_model = 1) "
                "[1]", 8, Range(1, None)),
        VarSpec("design_elements", "parameter", "fixed", "Integer", None,
                "number of Hermite finite elements per beam of the design model (design_model "
                "= 1) [1]", 60, Range(2, None)),
        _par("feedback_delay", t.feedback_delay, "1", "delay of the reference that the "
             "feedback compares theta with, in host steps: e = r - feedback_delay h r' - theta "
             "(0.5 centres the error between a fresh and a one-step-old measurement)",
             NON_NEGATIVE),
    ]
    return v


CONTROLLER_INPUTS = ("theta", "theta_dot", "eta", "eta_dot", "theta_d", "theta_d_dot",
                     "theta_d_ddot")
"""The input groups every controller FMU of the SasaController interface has (names, units and
causality as :func:`controller_variables`; ``eta``, ``eta_dot`` the arrays of N)."""
CONTROLLER_OUTPUTS = ("V", "saturated")
"""The output groups every controller FMU of the SasaController interface has."""


def integral_controller_variables(N: int = 4, n: int = 2, M: int = 6) -> list[VarSpec]:
    """SasaIntegralController.fmu: the integral baseline (:mod:`sasa.baseline`) behind
    SasaController's inputs and outputs (same names, units, causality, variability), so a
    scenario swaps the two by changing ``fmu`` only. It reads theta and theta_d; the other inputs
    are accepted and not read."""
    ctl = {v.name: v for v in controller_variables(N, n, M)}
    reads = {"theta": "measured bus attitude (read)", "theta_d": "desired attitude (read: "
             "prefilter input and feedforward)"}
    v = []
    for name in [x.name for x in controller_variables(N, n, M) if x.causality == "input"]:
        spec = ctl[name]
        what = reads.get(name, spec.description.split(" [")[0] + " (not read by this law)")
        # the optional echo V_applied keeps its NaN start ("unconnected"), the rest start at 0
        start = spec.start if spec.group == "V_applied" else 0.0
        v.append(VarSpec(name, "input", spec.variability, unit=spec.unit, start=start,
                         description=f"{what} [{spec.unit}]"))
    for i in range(n):
        v.append(VarSpec(f"V[{i + 1}]", "output", "continuous", unit="V",
                         depends_on=("theta", "theta_d"),
                         description=f"voltage for PZT patch {i + 1}: the law's voltage if "
                                     f"drive[{i + 1}], else 0, clipped to +-V_max [V]"))
    v.append(VarSpec("saturated", "output", "discrete", "Boolean", None,
                     "true when the voltage is clipped at +-V_max", depends_on=("theta", "theta_d")))
    v += [
        _par("ki", 1e5, "V/(rad.s)", "integral gain on the prefiltered attitude error", POSITIVE),
        _par("prefilter", 40.0, "rad/s", "bandwidth a of the first-order command prefilter",
             POSITIVE),
        VarSpec("polarity", "parameter", "fixed", "Integer", None,
                "sign of the plant's static attitude per volt: -1 (Table 1 and testbed sets: a "
                "positive voltage turns the bus negative) or +1 [1]", -1, Range(choices=(-1, 1))),
        _par("ff_gain", 0.0, "V/rad", "static feedforward V_ff = ff_gain theta_d (0: none; the "
             "inverse static gain of the converged beam: -32608 for Table 1, patch 1)", FINITE),
        _par("V_max", table1().V_max, "V", "actuator saturation: voltages are clipped to +-V_max",
             POSITIVE),
        _par("sample_period", 0.01, "s", "sample period of the discrete-time law; every "
             "communication step must equal it", POSITIVE),
    ]
    for i in range(n):
        v.append(VarSpec(f"drive[{i + 1}]", "parameter", "fixed", "Boolean", None,
                         f"patch {i + 1} is driven (default: patch 1 only, as SasaController)",
                         i == 0, Range(choices=(False, True))))
    return v


def markers_variables(N: int = 4, n: int = 2, M: int = 6) -> list[VarSpec]:
    """SasaMarkers.fmu: the marker sensing chain of Sec. V.B (see :mod:`sasa.sensing`).

    Inputs are the plant's theta (as ``theta_true``) and marker deflections (body frame; the Eq. 70 rotation of
    inertial marker positions is :func:`sasa.sensing.body_frame_deflection`, for a source that
    provides positions). Outputs are sampled: held between sample instants, no direct dependency
    on the inputs during stepping.
    """
    p = table1()
    v = [VarSpec("theta_true", "input", "continuous", unit="rad", start=0.0,
                 description="bus attitude to be measured (the plant's theta) [rad]")]
    for k in range(M):
        v.append(VarSpec(f"marker_deflection[{k + 1}]", "input", "continuous", unit="m", start=0.0,
                         description=f"beam deflection at marker {k + 1}, body frame [m]"))
    outs = [("theta", "rad", "estimated bus attitude"), ("theta_dot", "rad/s",
            "estimated bus rate (difference of samples, low-passed)")]
    outs += [(f"eta[{j + 1}]", "m", f"estimated coordinate {j + 1} of the basis (Eq. 71 least "
              "squares; Galerkin amplitude for basis = 0, clamped-mode amplitude for 1)")
             for j in range(N)]
    outs += [(f"eta_dot[{j + 1}]", "m/s", f"estimated rate of coordinate {j + 1} (difference "
              "of samples, low-passed)") for j in range(N)]
    # output names equal the controller's input names (hence the input is theta_true)
    for name, unit, desc in outs:
        v.append(VarSpec(name, "output", "discrete", unit=unit, description=f"{desc} [{unit}]"))
    v += [
        _par("l", p.l, "m", "beam length (the comparison functions of Eq. 55)", POSITIVE),
    ]
    for k, pos in enumerate(default_marker_positions(M, p.l)):
        v.append(_par(f"marker_position[{k + 1}]", pos, "m",
                      f"position of marker {k + 1} from the beam root (0 < position <= l; at least "
                      "N distinct positions)", POSITIVE))
    v += [
        _par("sample_period", 0.01, "s", "sample period T_s (samples at start + n T_s)", POSITIVE),
        _par("noise_std", 0.0, "m", "standard deviation of the Gaussian noise on each marker "
             "deflection", NON_NEGATIVE),
        _par("theta_noise_std", 0.0, "rad", "standard deviation of the Gaussian noise on theta",
             NON_NEGATIVE),
        VarSpec("seed", "parameter", "fixed", "Integer", None,
                "seed of the noise generator (numpy PCG64) [1]", 0, Range(0, 2**31 - 1)),
        VarSpec("latency", "parameter", "fixed", "Integer", None,
                "delay of the published estimate in whole samples [1]", 0, Range(0, 1000)),
        _par("cutoff", 0.0, "rad/s", "cutoff of the first-order low-pass on the rates; 0: no filter "
             "(the authors: 40)", NON_NEGATIVE),
    ]
    # the basis of the Eq. 71 fit (the controller's design model) and, for the fem basis, the
    # beam it is computed from (the model parameters but l and the marker positions, above)
    v += design_parameters(N, "basis")
    v += [x for x in model_parameters(n, M) if x.name != "l" and x.group != "marker_position"]
    return v


def voltage_variables(N: int = 4, n: int = 2, M: int = 6) -> list[VarSpec]:
    """SasaVoltage.fmu: open-loop patch voltages (step or sine) in volts."""
    v = [VarSpec(f"V[{i + 1}]", "output", "continuous", unit="V",
                 description=f"voltage for PZT patch {i + 1} [V]") for i in range(n)]
    v.append(_enum("profile", 0, VOLTAGE_PROFILES, "voltage profile"))
    for i in range(n):
        v.append(_par(f"amplitude[{i + 1}]", 0.0, "V", f"step height or sine amplitude of patch {i + 1}"))
    v += [
        _par("frequency", 0.1, "Hz", "sine frequency", NON_NEGATIVE),
        _par("start_time", 0.0, "s", "time the profile starts (0 V before)"),
    ]
    return v


# --------------------------------------------------------------------------------------------
# FMI 3.0 layout: the indexed groups as arrays

@dataclass(frozen=True)
class Fmi3Variable:
    """One FMI 3.0 variable of an interface: a scalar VarSpec, or an array over the members of
    an indexed group (``eta`` over ``eta[1]``..``eta[N]``, a <Dimension start="N"/>)."""

    name: str
    positions: tuple[int, ...]   # interface positions (FMI 2.0 value references) of the elements
    is_array: bool
    spec: VarSpec                # the first element (type, causality, variability, unit, range)
    description: str


_FIRST_INDEX = re.compile(r"(?<![\w.\[])1(?![\w.\]])")


def fmi3_variables(iface: Interface) -> list[Fmi3Variable]:
    """The FMI 3.0 variable list of ``iface``, in interface order: each indexed group (members
    ``name[1]``..``name[n]``, contiguous and in index order) becomes one array ``name`` of
    dimension n, every other VarSpec a scalar of the same name. The FMI 3.0 value reference of
    an entry is its position in this list."""
    out: list[Fmi3Variable] = []
    k = 0
    specs = iface.variables
    while k < len(specs):
        spec = specs[k]
        if spec.index is None:
            out.append(Fmi3Variable(spec.name, (k,), False, spec, spec.description))
            k += 1
            continue
        j = k
        while j < len(specs) and specs[j].group == spec.group and specs[j].index is not None:
            j += 1
        members = specs[k:j]
        if [m.index for m in members] != list(range(len(members))) or any(
                (m.type, m.causality, m.variability, m.unit, m.range, m.depends_on)
                != (spec.type, spec.causality, spec.variability, spec.unit, spec.range,
                    spec.depends_on) for m in members):
            raise InvalidValue(f"{iface.model_name}: group {spec.group!r} is not a uniform array "
                               f"{spec.group}[1..n]")
        desc = _FIRST_INDEX.sub("i", spec.description.replace("[1]", "[i]"), count=1)
        out.append(Fmi3Variable(spec.group, tuple(range(k, j)), True, spec, desc))
        k = j
    groups = [v.name for v in out]
    if len(set(groups)) != len(groups):
        raise InvalidValue(f"{iface.model_name}: an indexed group is not contiguous (allowed: the "
                           "members of a group in consecutive value references)")
    return out
