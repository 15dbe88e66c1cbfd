"""``sasa stability [SCENARIO] [--period T] [--gains ...] [--out DIR]``: the sampled-loop analysis of
:mod:`sasa.stability` for a scenario file's controller, plant parameters and coupling.

From a scenario (validated against its FMUs as ``sasa validate`` does; missing standard FMUs are
built unless ``--no-build``), read with the FMUs' parameter reader (:mod:`sasa.fmi.reader`): the
controller instance (an FMU with model identifier SasaController) gives lambda_theta, K_theta,
K_xi, delta, drive[i]; the plant instance (SasaPlant) its model parameters (patches, actuator
reading, bearing friction and marker masses included; a finite-element or clamped plant is
analysed as the free Galerkin model of its parameters, with a note);
``simulation.algorithm`` and ``order`` the coupling scheme (both Gauss-Seidel orderings give the
same loop; ``implicit`` with its ``theta`` option); the controller's period is its instance step
(or ``simulation.step``). A controller with ``sample_period > 0`` is analysed as the sampled-data
realisation (schemes ``sampled-data``, ``sampled-data-jacobi[-compensated]`` by algorithm and
``sample_delay``). Without a scenario: Table 1, the paper's simulation gains, patch 1.

Prints, per scheme: the spectral radius at the period (structural invariants removed), the
largest stable period T_max (stable on all of (0, T_max]), the stable windows beyond it up to 1 s,
and the largest stable lambda_theta, K_theta, K_xi (one at a time, the others fixed) and common
factor s on (K_theta, K_xi) at the period. Writes DIR/stability.png (spectral radius against
the period, stable region shaded) and DIR/stability.md (the same table).
"""
from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path

from ..errors import InvalidValue, SasaError
from ..fmi.interface import ECHO_DELAY

_GAINS = ("lambda_theta", "K_theta", "K_xi", "delta")


def setup_from_scenario(path: Path, build_dir: Path | None = None,
                        build_missing=None) -> dict:
    """params, gains, drive, period and scheme (+ theta) of a scenario file, and notes.

    The scenario is validated as ``sasa validate`` does (:func:`sasa.interop.loader.load_run_spec`,
    against the FMUs: ``build_dir``, ``build_missing`` as there), and its values are read with the
    FMUs' parameter reader (:mod:`sasa.fmi.reader`), so the analysis models what the FMUs compute.
    """
    from ..cosim.algorithms import ALGORITHMS
    from ..fmi import reader
    from ..interop.loader import load_run_spec
    from .reference import scenario_values

    sc = load_run_spec(path, build_dir=build_dir, build_missing=build_missing)
    by_kind = {}
    for name, inst in sc.instances.items():
        by_kind.setdefault(inst.model_identifier, name)
    ctrl, plant = by_kind.get("SasaController"), by_kind.get("SasaPlant")
    if ctrl is None or plant is None:
        raise InvalidValue(f"{path}: instances: needs a SasaController and a SasaPlant instance "
                           f"(has {', '.join(sorted(by_kind)) or 'none'})")
    notes: list[str] = []
    pv = scenario_values(sc, plant, "SasaPlant")
    cv = scenario_values(sc, ctrl, "SasaController")
    params, _ = reader.model_params(pv)
    o = reader.plant_options(pv)
    if o["discretisation"] != "galerkin" or o["clamped"]:
        notes.append(f"the plant ({o['discretisation']}, clamped {o['clamped']}) is analysed as "
                     "the free Galerkin model of its parameters")
    if o["friction"].active:
        notes.append(f"the plant's Coulomb bearing (bearing_coulomb {o['friction'].coulomb} N m, "
                     f"bearing_breakaway {o['friction'].breakaway} N m) is not modelled: the "
                     "linear analysis is frictionless")
    if reader.model_params(cv)[0] != params:
        notes.append("the controller's own model parameters differ from the plant's: the "
                     "analysis uses the plant's for both")
    if int(cv["design_model"]) != 0 or int(cv["metric"]) != 0:
        notes.append(f"the controller's design_model = {int(cv['design_model'])}, metric = "
                     f"{int(cv['metric'])} are not modelled: analysed as the paper's law "
                     "(Galerkin, Euclidean; studies/converged/study.py --linear has the others)")
    gains = reader.control_gains(cv)
    drive = tuple(reader.drive_mask(cv))
    period = sc.instances[ctrl].mult * sc.step
    if sc.instances[plant].mult != 1:
        notes.append("the plant steps slower than the macro step: analysed at the controller's period")
    alg = sc.algorithm
    options = ALGORITHMS[alg].option_values(sc.options) if alg in ALGORITHMS else {}
    theta = float(options.get("theta", 0.5))
    scheme = {"jacobi": "jacobi", "implicit": "implicit"}.get(alg, "gauss-seidel")
    if alg == "implicit" and not options.get("input_rates", True):
        scheme = "implicit-hold"        # the held mean instead of the voltage ramp
    if alg not in ("jacobi", "implicit", "gauss-seidel"):
        notes.append(f"algorithm {alg!r} not modelled: analysed as gauss-seidel")
    sample_period = float(cv["sample_period"])
    if sample_period < 0:       # the sampled-data realisation at the communication step
        sample_period = period
    if sample_period > 0:       # the sampled-data realisation
        delay = int(cv["sample_delay"])
        if delay == ECHO_DELAY:   # read from the plant's echo: one period under Jacobi, if connected
            echo = any(c.dst == ctrl and c.dst_var.startswith("V_applied") for c in sc.connections)
            delay = int(echo and alg == "jacobi")
        if alg == "jacobi":
            scheme = ("sampled-data-jacobi-compensated" if delay == 1
                      else "sampled-data-jacobi")
        else:
            scheme = "sampled-data"
            if alg == "implicit":
                notes.append("sample_period > 0 under the implicit master: analysed as Gauss-Seidel")
        if sample_period != period:
            notes.append(f"sample_period = {sample_period:g} s differs from the step {period:g} s: "
                         f"analysed at the sample period (the controller refuses other steps)")
            period = sample_period
    hold = reader.sample_hold(cv)
    return {"params": params, "gains": gains, "drive": drive, "period": period, "scheme": scheme,
            "theta": theta, "notes": notes, "hold": hold}


def parse_gains(text: str, base):
    """'K_theta=0.01,K_xi=0.02' -> ControlGains with those fields changed."""
    changes = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        if "=" not in item:
            raise InvalidValue(f"--gains: expected name=value, got {item!r}")
        k, v = (s.strip() for s in item.split("=", 1))
        if k not in _GAINS:
            raise InvalidValue(f"--gains: unknown gain {k!r} (allowed: {', '.join(_GAINS)})")
        changes[k] = float(v)
    return replace(base, **changes)


def _fmt(x: float) -> str:
    if x != x:
        return "-"
    if x == 0:
        return "none"
    return "inf" if math.isinf(x) else f"{x:.4g}"


def analyse(setup: dict, period: float, schemes: list[str], gain_search: bool = True) -> list[dict]:
    from ..stability import GAIN_NAMES, SasaStability, stable_intervals

    st = SasaStability(params=setup["params"], gains=setup["gains"], drive=setup["drive"],
                       sample_hold=setup.get("hold", "theta"))
    th = setup.get("theta", 0.5)
    rows = []
    for s in schemes:
        iv = stable_intervals(lambda T: st.spectral_radius(T, s, theta=th), 1e-6, 1.0)
        tmax = iv[0][1] if iv and iv[0][0] == 1e-6 else 0.0
        row = {"scheme": s + (f" (theta={th:g})" if s.startswith("implicit") else ""),
               "rho": st.spectral_radius(period, s, theta=th), "T_max": tmax,
               "windows": [w for w in iv if w[0] > 1e-6][:4]}
        if gain_search:
            for g in GAIN_NAMES:
                row[f"max_{g}"] = st.largest_stable_gain(g, period, s, theta=th)
            row["max_K_scale"] = st.largest_stable_gain(("K_theta", "K_xi"), period, s, theta=th)
        rows.append(row)
    return rows


def table_text(setup: dict, period: float, rows: list[dict]) -> str:
    g = setup["gains"]
    lines = [f"SASA sampled-loop stability at period T = {period:g} s: lambda_theta = {g.lambda_theta:g}, "
             f"K_theta = {g.K_theta:g}, K_xi = {g.K_xi:g}, delta = {g.delta:g}, "
             f"drive = {[i + 1 for i, d in enumerate(setup['drive']) if d]}",
             "(spectral radius with the structural invariants removed: angular momentum, its integral and "
             "the fixed directions of eta_r_dot; < 1 stable)", "",
             "| scheme | rho(T) | stable? | T_max [s] | further stable windows [s] | max lambda_theta | "
             "max K_theta | max K_xi | max factor on (K_theta, K_xi) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        win = ", ".join(f"[{a:.3g}, {_fmt(b)}]" for a, b in r["windows"]) or "-"
        lines.append(f"| {r['scheme']} | {r['rho']:.6f} | {'yes' if r['rho'] < 1 else 'NO'} | {_fmt(r['T_max'])} | "
                     f"{win} | {_fmt(r.get('max_lambda_theta', math.nan))} | {_fmt(r.get('max_K_theta', math.nan))} | "
                     f"{_fmt(r.get('max_K_xi', math.nan))} | {_fmt(r.get('max_K_scale', math.nan))} |")
    for n in setup.get("notes", []):
        lines.append(f"\nnote: {n}")
    return "\n".join(lines) + "\n"


def cmd_stability(args) -> int:
    from ..params import ControlGains, SasaParams
    from ..stability import SasaStability, plot_spectral_radius
    from ..fmi.autobuild import auto_build

    try:
        if args.scenario:
            build = None if args.no_build else auto_build
            setup = setup_from_scenario(Path(args.scenario),
                                        build_dir=Path(args.build_dir) if args.build_dir else None,
                                        build_missing=build)
        else:
            setup = {"params": SasaParams(), "gains": ControlGains(), "drive": (True, False),
                     "period": 5e-5, "scheme": "gauss-seidel", "theta": 0.5, "notes": []}
        if args.gains:
            setup["gains"] = parse_gains(args.gains, setup["gains"])
    except SasaError:
        raise   # the sasa command reports it (an invalid scenario: exit 2)
    except (ValueError, KeyError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    period = args.period or setup["period"]
    schemes = [args.scheme] if args.scheme else list(dict.fromkeys([setup["scheme"], "gauss-seidel", "jacobi"]))
    rows = analyse(setup, period, schemes, gain_search=not args.no_gain_search)
    text = table_text(setup, period, rows)
    print(text, end="")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "stability.md").write_text(text)
    st = SasaStability(params=setup["params"], gains=setup["gains"], drive=setup["drive"],
                       sample_hold=setup.get("hold", "theta"))
    plot_spectral_radius(st, out / "stability.png", schemes=schemes, mark=period,
                         theta=setup.get("theta", 0.5))
    print(f"(written {out / 'stability.md'} and {out / 'stability.png'})", file=sys.stderr)
    return 0


def add_parser(sub) -> None:
    from ..schemes import SCHEMES

    s = sub.add_parser("stability", help="sampled-loop stability: spectral radius, largest stable period and gains")
    s.add_argument("scenario", nargs="?", metavar="SCENARIO", help="scenario file (default: Table 1, paper gains)")
    s.add_argument("--period", type=float, help="period T [s] (default: the controller's step in the scenario)")
    s.add_argument("--gains", help="override gains, e.g. K_theta=0.01,K_xi=0.02,lambda_theta=1.5,delta=1")
    s.add_argument("--scheme", choices=SCHEMES, help="one coupling scheme (default: the scenario's, gauss-seidel, jacobi)")
    s.add_argument("--no-gain-search", action="store_true", help="skip the largest-stable-gain searches (faster)")
    s.add_argument("--out", default="results/stability", help="output directory (default: results/stability)")
    s.add_argument("--build-dir", help="where bare FMU names are looked up (default: <project>/build)")
    s.add_argument("--no-build", action="store_true", help="do not build missing standard FMUs")
    s.set_defaults(func=cmd_stability)
