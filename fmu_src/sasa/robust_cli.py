"""``sasa design``: the tuning of SasaRobustController for a sample rate from its physical
parameters (:func:`sasa.robust_design.design`), written as the parameters a scenario needs.

    sasa design --rate 100 [--set NAME=VALUE ...] [--instance controller] [--out FILE]

``--set`` takes SasaRobustController's parameter names (E_b, d31, rho_b, patch_start[1],
drive[2], design_model, ...; Table 1 and the FMU's defaults otherwise). The output is a TOML
table ``[instances.<instance>.parameters]`` with the tuning and every parameter that was set,
and comment lines with the design's figures (static gains, holding voltage of 1 mrad, first
beam mode, worst disk margin and first-mode damping ratio over its uncertainty set). Invalid or
undesignable parameters (a zero actuator constant, no driven patch) exit with status 2 and a
message naming them.
"""
from __future__ import annotations

import sys
from pathlib import Path

from .errors import SasaError

COMPONENT = "SasaRobustController"


class DesignInputError(SasaError, ValueError):
    """A ``--set`` that is not a parameter of SasaRobustController, or not a number."""

    exit_status = 2


def _value(text: str):
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text.strip().strip('"')


def parse_sets(items: list[str]) -> dict:
    out = {}
    for item in items:
        name, sep, val = item.partition("=")
        if not sep or not name.strip():
            raise DesignInputError(f"--set {item!r}: allowed NAME=VALUE")
        out[name.strip()] = _value(val)
    return out


def design_values(sets: dict, N: int = 4, n: int = 2, M: int = 6) -> dict:
    """Every parameter of SasaRobustController by name with ``sets`` applied."""
    from .fmi.registry import component_values
    try:
        return component_values(COMPONENT, sets, N, n, M)
    except KeyError as e:
        raise DesignInputError(str(e.args[0])) from None


def run(rate: float, sets: dict, N: int = 4, n: int = 2, M: int = 6):
    """The :class:`sasa.robust_design.Design` of these parameter values."""
    from .fmi import reader
    from .fmi.shell_logic import _fmi_name
    from .params import ParameterError
    from .robust_design import DesignError, design
    values = design_values(sets, N, n, M)
    try:
        params, _ = reader.model_params(values)
        kind = reader.item(values, "design_model", reader.DISCRETISATIONS, default=1)
        return design(params, rate, reader.drive_mask(values), kind,
                      int(values["design_modes"]), int(values["design_elements"]), N), values
    except ParameterError as e:
        raise DesignError(f"invalid parameter {_fmi_name(e.field)} = {e.value!r}: allowed "
                          f"{e.allowed}") from None


def to_toml(d, sets: dict, instance: str = "controller") -> str:
    """The scenario fragment of a design (module docstring)."""
    lines = [f"# sasa design --rate {d.rate:g}: SasaRobustController tuning for a host step of "
             f"{1.0 / d.rate:g} s",
             f"# static gains {', '.join(f'{g:.6g}' for g in d.gains)} rad/V; 1 mrad holds at "
             f"{d.holding_voltage:.2f} V; first beam mode {d.first_mode:.1f} rad/s",
             f"# on its uncertainty set (E_b, d31, rho_b +-20 %, latency 0 or 1 sample): worst disk "
             f"margin {d.disk_margin:.3f}, worst first-mode damping {d.damping_ratio:.2f} x passive",
             f"[instances.{instance}]", f'fmu = "{COMPONENT}"',
             f"[instances.{instance}.parameters]"]
    for k, v in d.tuning.as_dict().items():
        lines.append(f"{k} = {v!r}")
    lines.append(f"first_period = {1.0 / d.rate!r}")
    for k, v in sets.items():
        key = f'"{k}"' if "[" in k else k
        lines.append(f"{key} = {str(v).lower() if isinstance(v, bool) else repr(v)}")
    return "\n".join(lines) + "\n"


def add_parser(sub) -> None:
    s = sub.add_parser("design", help="SasaRobustController's tuning for a sample rate from its "
                       "physical parameters")
    s.add_argument("--rate", type=float, default=100.0, help="sample rate [Hz] (1 / host step)")
    s.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a parameter of SasaRobustController (repeatable)")
    s.add_argument("--instance", default="controller", help="scenario instance name")
    s.add_argument("-N", type=int, default=4, help="beam coordinates of the build (default 4)")
    s.add_argument("-n", type=int, default=2, help="patches of the build (default 2)")
    s.add_argument("--out", help="write the TOML fragment here (default: stdout)")
    s.set_defaults(func=cmd_design)


def cmd_design(args) -> int:
    sets = parse_sets(args.set)
    d, _ = run(args.rate, sets, args.N, args.n)
    text = to_toml(d, sets, args.instance)
    if args.out:
        Path(args.out).write_text(text)
        print(f"wrote {args.out}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0
