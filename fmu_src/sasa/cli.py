"""The ``sasa`` command.

::

    sasa build [--out build] [-N 4] [-n 2] [-M 6]     build the seven FMUs (and native ones)
    sasa run SCENARIO... [--out results]              co-simulate; DIR/<stem>/results.csv, summary.json, plot.png
    sasa validate SCENARIO...                         check scenario files only
    sasa plot RESULT                                  (re)draw plot.png from a results.csv (or its directory)
    sasa report DIR                                   DIR/report.md: all summaries beside the paper's claims
    sasa export-ssp SCENARIO -o FILE.ssp              SSP 1.0 package: SystemStructure.ssd + the FMUs
    sasa crosscheck --out DIR [--scenario S]          FMI cross-check layout: FMUs, _in/_ref.csv, _ref.opt, ReadMe
    sasa stability [SCENARIO] [--period T] [--gains ...] [--out DIR]
                                                      sampled-loop stability table and plot (sasa.stability)
    sasa sweep CAMPAIGN [--workers N | --scheduler ADDRESS] [--out DIR]
                                                      campaign on Dask: DIR/runs.csv, summary, plots (sasa.campaign)
    sasa robustness [--rows ...] [--controller FMU ...] [--plants ...] [--subset worst] [--out DIR]
                                                      robustness matrix through the FMUs (sasa.study.matrix)

Exit status: 0 success, 2 invalid scenario or usage, 1 a failed run (or a failed build).
``run`` and ``validate`` build the standard FMUs first when a scenario names one that is missing
(``--no-build`` turns that off). Every scenario given to ``run`` is validated before any runs.
Without ``--build-dir``, ``run`` runs each standard FMU native (``<project>/build/native``,
built by ``sasa build`` where a C compiler is found) where it is built and can serve the
scenario, else the pythonfmu one, and says on stderr which ran (``--pythonfmu``: pythonfmu only).
A scenario may also be an SSP package written by ``export-ssp`` (``FILE.ssp``).
"""

from __future__ import annotations

import os

# A process that stepped pythonfmu FMUs was seen to abort at exit unless OpenBLAS ran
# single-threaded. Must be set before numpy loads.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from sasa.fmi.autobuild import auto_build as _auto_build  # noqa: E402
from sasa.fmi.autobuild import build_standard_fmus as _build  # noqa: E402
from sasa.errors import SasaError  # noqa: E402

__all__ = ["main"]


def _load(paths: list[str], args) -> list:
    from sasa.interop.loader import load_run_spec

    build = None if args.no_build else _auto_build
    bd = Path(args.build_dir) if args.build_dir else None
    return [load_run_spec(p, build_dir=bd, build_missing=build) for p in paths]


def cmd_build(args) -> int:
    from sasa.ccompiler import NO_COMPILER, find_compiler
    out = args.out if args.out is not None else ("build" if args.fmi == 2 else "build/fmi3")
    native = args.fmi == 2 and not args.no_native
    from sasa.fmi.stamp import fingerprint, up_to_date, write_stamp
    fp = fingerprint({"fmi": args.fmi, "N": args.N, "n": args.n, "M": args.M, "native": native,
                      "integer_codes": args.integer_codes})
    if args.if_stale:
        built = up_to_date(Path(out), fp)
        if built is not None:
            print(f"sasa build: the FMUs of {out}/ are up to date (built from these sources and "
                  "options); nothing to do", file=sys.stderr)
            for p in built:
                print(p)
            return 0
    have_cc = find_compiler() is not None
    if not have_cc:   # one line for everything a C compiler would have built
        print(f"sasa build: {NO_COMPILER}: building the pythonfmu FMUs without "
              + ("the status shim and " if args.fmi == 2 else "")
              + "the plant kernel (unless compiled before)"
              + (", and no native FMUs" if native else ""), file=sys.stderr)
    paths = _build(Path(out), quiet=args.quiet, N=args.N, n=args.n, M=args.M, fmi_version=args.fmi,
                   compiler_warning=False)
    if native and have_cc:   # native C FMUs: <out>/native, <out>/native/fmi3
        from sasa.fmi.cbuild import NativeBuildError, build_native_fmus
        try:
            paths += build_native_fmus(Path(out) / "native", N=args.N, n=args.n, M=args.M,
                                       quiet=args.quiet)
        except NativeBuildError as e:
            print(f"sasa build: the native FMUs were not built: {e}", file=sys.stderr)
    if args.integer_codes:   # for importers that ignore FMI 2.0 Enumerations (sasa.interop.compat)
        from sasa.interop.compat import integer_coded_fmu
        for p in paths:
            if args.fmi == 2 and "fmi3" not in Path(p).parent.parts:
                integer_coded_fmu(p, p)
    write_stamp(Path(out), fp, paths)
    for p in paths:
        print(p)
    return 0


def cmd_validate(args) -> int:
    scenarios = _load(args.scenarios, args)
    for sc in scenarios:
        print(f"ok: {sc.path}: {len(sc.instances)} instances, {len(sc.connections)} connections, "
              f"{sc.n_steps} steps of {sc.step:g} s ({sc.algorithm})")
    return 0


def cmd_run(args) -> int:
    from contextlib import nullcontext

    from sasa.cosim.plotworker import PlotWorker
    # the plot process imports matplotlib while the scenarios load and the FMUs step; a process
    # that has imported it already (a main-job task, sasa.study.mainjob) draws in-process
    worker = not args.no_plot and "matplotlib.pyplot" not in sys.modules
    with (PlotWorker() if worker else nullcontext()) as plotter:
        scenarios = _load(args.scenarios, args)
        stems = [sc.stem for sc in scenarios]
        if len(set(stems)) != len(stems):
            dup = sorted({s for s in stems if stems.count(s) > 1})
            print("error: scenarios with the same file name would share an output directory: "
                  f"{', '.join(dup)}", file=sys.stderr)
            return 2
        return _run_all(args, scenarios, Path(args.out), plotter)


def _run_all(args, scenarios, out: Path, plotter) -> int:
    from sasa.cosim.master import run_scenario
    from sasa.cosim.results import write_run
    failed = 0
    for sc in scenarios:
        if not args.build_dir and not args.pythonfmu and sc.path.suffix.lower() != ".ssp":
            # the native FMUs of <build>/native where they are built and can serve the scenario
            from sasa.cosim.scenario import default_build_dir
            from sasa.fmi.kinds import prefer_native
            sc, choice = prefer_native(sc, default_build_dir(sc.path))
            if choice.standard():
                for line in choice.lines():
                    print(f"{sc.stem}: {line}", file=sys.stderr)
        progress = False if args.no_progress else None
        result = run_scenario(sc, progress=progress)
        paths = write_run(result, out, plot=not args.no_plot, plotter=plotter)
        where = paths["csv"].parent
        if result.ok:
            rtf = (sc.stop - sc.start) / result.wall_time if result.wall_time > 0 else float("inf")
            print(f"{sc.stem}: completed, {result.steps} steps in {result.wall_time:.2f} s "
                  f"(real-time factor {rtf:.3g}) -> {where}")
        else:
            failed += 1
            print(f"{sc.stem}: FAILED: {result.error}", file=sys.stderr)
            print(f"{sc.stem}: partial result ({len(result.data)} rows) in {paths['csv']}", file=sys.stderr)
    return 1 if failed else 0


def cmd_plot(args) -> int:
    import json

    from sasa.cosim.plots import plot_run
    from sasa.cosim.results import read_csv

    p = Path(args.result)
    if p.is_dir():
        p = p / "results.csv" if (p / "results.csv").is_file() else p / "results.partial.csv"
    if not p.is_file():
        print(f"error: {args.result}: no results.csv or results.partial.csv", file=sys.stderr)
        return 2
    partial = p.name.endswith(".partial.csv")
    summary_p = p.with_name("summary.partial.json" if partial else "summary.json")
    summary = json.loads(summary_p.read_text()) if summary_p.is_file() else {"scenario": p.parent.name}
    columns, data = read_csv(p)
    out = Path(args.out) if args.out else p.with_name("plot.partial.png" if partial else "plot.png")
    plot_run(columns, data, summary, out)
    print(out)
    return 0


def cmd_report(args) -> int:
    from sasa.study.report import write_report

    d = Path(args.dir)
    if not d.is_dir():
        print(f"error: {d}: not a directory", file=sys.stderr)
        return 2
    path, text = write_report(d)
    print(text, end="")
    print(f"(written to {path})", file=sys.stderr)
    return 0


def cmd_export_ssp(args) -> int:
    from sasa.interop.ssp import export_ssp, starts_ignored

    sc = _load([args.scenario], args)[0]
    out = export_ssp(sc, Path(args.out), integer_codes=args.integer_codes)
    ignored = starts_ignored(sc)
    if ignored:
        print(f"warning: {', '.join(ignored)}: native FMUs run their built-in start values; a host "
              "that ignores the SSP parameter bindings runs them at their defaults (export the "
              "pythonfmu FMUs of build/ for such hosts)", file=sys.stderr)
    print(out)
    return 0


def cmd_crosscheck(args) -> int:
    from sasa.interop.crosscheck import DEFAULT_SCENARIO, write_crosscheck

    bd = Path(args.build_dir) if args.build_dir else None
    if not args.no_build:  # build the standard FMUs when missing, as run does
        _load([args.scenario or str(DEFAULT_SCENARIO)], args)
    for d in write_crosscheck(Path(args.out), args.scenario or DEFAULT_SCENARIO, bd):
        print(d)
    return 0


def cmd_sweep(args) -> int:
    """Exit 0 when every planned run is recorded (whatever passed), 1 without Dask or a cluster."""
    from sasa.campaign import load_campaign, run_campaign

    build = None if args.no_build else _auto_build
    bd = Path(args.build_dir) if args.build_dir else None
    campaign = load_campaign(args.campaign, build_dir=bd, build_missing=build)
    out = Path(args.out) if args.out else Path("results") / campaign.name
    try:
        outcome = run_campaign(campaign, out, workers=args.workers, scheduler=args.scheduler,
                               progress=False if args.no_progress else None, retry_failed=args.retry_failed,
                               fresh=args.fresh, plots=not args.no_plot, build_dir=bd)
    except KeyboardInterrupt:
        print(f"sasa sweep: interrupted; the runs finished so far are in {out / 'runs.csv'} "
              "(run the same command again to resume)", file=sys.stderr)
        return 1
    return 0 if outcome.complete else 1


def cmd_robustness(args) -> int:
    """Exit 0 when every cell ran (whatever passed), 1 when a cell could not run (its
    error_message says why), 2 for a bad axis value or controller FMU."""
    import itertools

    from sasa.study import matrix as mx

    controllers = {}
    for name in args.rows:
        if name not in mx.ROWS:
            raise mx.MatrixError(f"row = {name!r}: allowed one of {', '.join(mx.ROWS)}")
        controllers[name] = mx.ROWS[name]
    for path in args.controller:
        entry = mx.check_controller_fmu(Path(path))
        controllers[Path(path).stem] = entry
    rates = []
    for r in args.rates:
        try:
            rates.append(float(r))
        except ValueError:
            raise mx.MatrixError(f"rate = {r!r}: allowed one of "
                                 f"{', '.join(f'{x:g}' for x in mx.RATES)}") from None
    lat = []
    for v in args.latency:
        try:
            lat.append(int(v))
        except ValueError:
            raise mx.MatrixError(f"latency = {v!r}: allowed one of 0, 1") from None
    if args.subset == "worst":     # the cells where the rows are weakest (docs/robustness.md)
        combos = [(p, e, s, l, r, t) for p in ("FE-8",) for e in ("d31-20", "worst")
                  for s in ("state", "markers-noise") for l in (0, 1) for r in (100.0,)
                  for t in ("slew", "tracking", "ringdown")]
    elif args.subset == "report":  # the main job's cells (docs/robustness.md section 5)
        if args.rows == list(mx.ROWS) and not args.controller:
            controllers = {k: mx.ROWS[k] for k in mx.REPORT_ROWS}
        combos = list(mx.REPORT_CELLS)
    else:
        combos = list(itertools.product(args.plants, args.errors, args.sensing, lat, rates,
                                        args.tasks))
    for c in combos:
        mx.Cell("-", *c)           # names a bad axis value
    cells = [mx.Cell(row, *c) for row in controllers for c in combos
             if c[4] in mx.rates_of(controllers[row])]
    if not cells and combos and controllers:
        raise mx.MatrixError(f"rate = {', '.join(f'{r:g}' for r in rates)}: allowed 100, 50 for "
                             f"the rows {', '.join(controllers)}; 200 and 1000 Hz only for rows "
                             f"that damp the beam ({', '.join(mx.DAMPING_FMUS)})")
    corner = None
    if args.subset == "report" and not args.issue_corner:
        corner = dict(mx.SEARCHED_CORNER)
    elif any(c.error == "worst" for c in cells) and not args.issue_corner:
        from sasa.robustness import worst_corner
        corner = worst_corner(min(rates) if rates else 100.0)
        print(f"sasa robustness: worst corner of the box (baseline's linear loop): {corner}",
              file=sys.stderr)
    bd = Path(args.build_dir).resolve() if args.build_dir else None
    if not args.no_build:
        _auto_build(bd or Path(__file__).resolve().parents[2] / "build")
    if bd is None and not args.pythonfmu:
        print("sasa robustness: each instance runs its native FMU of build/native where one is "
              "built and serves the cell (sasa.fmi.kinds; --pythonfmu: the pythonfmu FMUs only)",
              file=sys.stderr)
    rows = mx.run_matrix(cells, controllers, Path(args.out), jobs=args.jobs, build_dir=bd,
                         corner=corner, progress=not args.no_progress, native=not args.pythonfmu)
    if args.linear:
        from sasa.study.matrix_linear import linear_table, write_linear
        write_linear(linear_table(controllers), Path(args.out) / "linear.csv")
    print((Path(args.out) / "matrix.md").read_text(), end="")
    print(f"{sum(bool(r['pass']) for r in rows)}/{len(rows)} cells pass; "
          f"{Path(args.out) / 'robustness.csv'}")
    broken = [r for r in rows if r.get("outcome") == "error"]
    if broken:
        print(f"sasa robustness: {len(broken)} cells did not run, e.g. "
              f"{broken[0]['error_message'][:300]}", file=sys.stderr)
        return 1
    return 0


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sasa", description="FMI co-simulation of SASA spacecraft attitude control")
    sub = p.add_subparsers(dest="command", required=True)

    b = sub.add_parser("build", help="build every FMU (pythonfmu; native too where a C compiler is found)")
    b.add_argument("--out", default=None,
                   help="output directory (default: build, or build/fmi3 with --fmi 3)")
    b.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                   help="FMI version: 2 (pythonfmu, default) or 3 (FMI 3.0 co-simulation, "
                        "pythonfmu3: the fmi3 extra)")
    b.add_argument("-N", type=int, default=4,
                   help="beam coordinates: Galerkin functions, or the clamped modes of "
                        "SasaController's design_model = 1 (default 4)")
    b.add_argument("-n", type=int, default=2, help="patches (default 2)")
    b.add_argument("-M", type=int, default=6, help="markers (default 6)")
    b.add_argument("--no-native", action="store_true",
                   help="do not build the native (C) FMUs into <out>/native (FMI 2.0) and "
                        "<out>/native/fmi3 (FMI 3.0)")
    b.add_argument("--integer-codes", action="store_true",
                   help="declare the integer codes (discretisation, profile, ...) of the FMI 2.0 "
                        "FMUs as Integer, not Enumeration, for importers that ignore FMI 2.0 "
                        "Enumerations (libcosim 0.0.6, Ecos 0.7); the binaries are the same")
    b.add_argument("--if-stale", action="store_true",
                   help="build only if the FMUs of --out were not built from these sources and "
                        "options (sasa.fmi.stamp; what make all runs)")
    b.add_argument("--quiet", action="store_true")
    b.set_defaults(func=cmd_build)

    def scenario_opts(q):
        q.add_argument("--build-dir", help="where bare FMU names are looked up (default: <project>/build)")
        q.add_argument("--no-build", action="store_true", help="do not build missing standard FMUs")

    r = sub.add_parser("run", help="co-simulate scenarios")
    r.add_argument("scenarios", nargs="+", metavar="SCENARIO")
    r.add_argument("--out", default="results", help="output directory (default: results)")
    r.add_argument("--no-plot", action="store_true", help="do not write plot.png")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.add_argument("--pythonfmu", action="store_true",
                   help="run the pythonfmu FMUs of <project>/build even where native ones are "
                        "built in <project>/build/native (without --build-dir, each standard FMU "
                        "runs native where it is built and can serve the scenario)")
    scenario_opts(r)
    r.set_defaults(func=cmd_run)

    v = sub.add_parser("validate", help="check scenario files without running them")
    v.add_argument("scenarios", nargs="+", metavar="SCENARIO")
    scenario_opts(v)
    v.set_defaults(func=cmd_validate)

    pl = sub.add_parser("plot", help="draw plot.png from a results.csv")
    pl.add_argument("result", metavar="RESULT", help="a results.csv (or results.partial.csv) or its directory")
    pl.add_argument("--out", help="output PNG (default: plot.png beside the CSV)")
    pl.set_defaults(func=cmd_plot)

    ex = sub.add_parser("export-ssp", help="write a scenario as an SSP 1.0 package (.ssp)")
    ex.add_argument("scenario", metavar="SCENARIO")
    ex.add_argument("-o", "--out", required=True, help="the .ssp file to write")
    ex.add_argument("--integer-codes", action="store_true",
                    help="integer-coded FMUs and ssv:Integer values for the Enumeration "
                         "parameters, for hosts without FMI 2.0 Enumerations (Ecos 0.7)")
    scenario_opts(ex)
    ex.set_defaults(func=cmd_export_ssp)

    cc = sub.add_parser("crosscheck", help="FMI cross-check package: each FMU with inputs and a reference result")
    cc.add_argument("--out", required=True, help="output directory (fmus/2.0/cs/linux64/sasa/<version>/<Model>/)")
    cc.add_argument("--scenario", help="closed-loop Jacobi scenario giving the inputs "
                    "(default: scenarios/interop/slew_100hz_jacobi.toml)")
    scenario_opts(cc)
    cc.set_defaults(func=cmd_crosscheck)

    sw = sub.add_parser("sweep", help="run a campaign (Monte Carlo, gain sweep) on Dask distributed")
    sw.add_argument("campaign", metavar="CAMPAIGN", help="campaign TOML file (sasa.campaign.spec)")
    where = sw.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, help="LocalCluster worker processes (default: CPU count)")
    where.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://host:8786")
    sw.add_argument("--out", help="output directory (default: results/<campaign name>)")
    sw.add_argument("--retry-failed", action="store_true", help="run failed and crashed runs again")
    sw.add_argument("--fresh", action="store_true", help="discard the runs already recorded in --out")
    sw.add_argument("--no-plot", action="store_true", help="do not draw plots/")
    sw.add_argument("--no-progress", action="store_true", help="no progress bar")
    scenario_opts(sw)
    sw.set_defaults(func=cmd_sweep)

    from sasa.study import matrix_axes as ax
    rb = sub.add_parser("robustness", help="the robustness matrix: every controller row against "
                        "the plants, model errors, sensing, latency, rates and tasks")
    rb.add_argument("--rows", nargs="*", default=list(ax.ROWS), metavar="ROW",
                    help=f"built-in rows (default all): {', '.join(ax.ROWS)}")
    rb.add_argument("--controller", nargs="*", default=[], metavar="FMU",
                    help="one more row per controller FMU with SasaController's interface")
    rb.add_argument("--plants", nargs="*", default=list(ax.PLANTS), metavar="PLANT",
                    help=f"default all: {', '.join(ax.PLANTS)}")
    rb.add_argument("--errors", nargs="*", default=list(ax.ERRORS), metavar="ERROR",
                    help=f"default all: {', '.join(ax.ERRORS)}")
    rb.add_argument("--sensing", nargs="*", default=list(ax.SENSING), metavar="SENSING",
                    help=f"default all: {', '.join(ax.SENSING)}")
    rb.add_argument("--latency", nargs="*", default=["0", "1"], metavar="N",
                    help="samples of latency the controller is not told: 0 (Gauss-Seidel, "
                         "plant first) and/or 1 (Jacobi, or the controller stepped before the "
                         "markers); default both")
    rb.add_argument("--rates", nargs="*", default=[f"{r:g}" for r in ax.RATES], metavar="HZ",
                    help="default all: 100 and 50 Hz for every row, 200 and 1000 Hz for the rows "
                         "that damp the beam")
    rb.add_argument("--tasks", nargs="*", default=list(ax.TASKS), metavar="TASK",
                    help=f"default all: {', '.join(ax.TASKS)}")
    rb.add_argument("--subset", choices=("worst", "report"),
                    help="worst: only the cells where the rows are weakest (FE-8, d31 -20 %% and "
                         "the worst corner, state and noisy markers, both latencies, 100 Hz); "
                         "report: the main job's cells (each row's worst cell of the recorded "
                         "runs; the paper's zoh, sh0 and sh1 laws at delta 0.5, the baseline and "
                         "robust unless --rows/--controller are given; the worst corner "
                         "searched before, not searched again)")
    rb.add_argument("--issue-corner", action="store_true",
                    help="model error 'worst' = E_b x1.15, d31 x0.8, rho_b x1.1 (no search)")
    rb.add_argument("--jobs", type=int, default=2, help="processes at once (default 2)")
    rb.add_argument("--out", default="results/robustness", help="default results/robustness")
    rb.add_argument("--no-progress", action="store_true")
    rb.add_argument("--pythonfmu", action="store_true",
                    help="run the pythonfmu FMUs of <project>/build even where native ones are "
                         "built (without --build-dir, each instance runs its native FMU of "
                         "build/native where one serves the cell)")
    rb.add_argument("--linear", action="store_true",
                    help="also write linear.csv: each row's loop on G4, FE-8, FE-16 and the "
                         "testbed (nominal) at 100 and 50 Hz, and 200 and 1000 Hz for the rows "
                         "that damp the beam: gain, phase and disk margins, spectral radius, "
                         "first-mode damping (sasa.study.matrix_linear)")
    scenario_opts(rb)
    rb.set_defaults(func=cmd_robustness)

    rp = sub.add_parser("report", help="markdown table of all summaries in DIR with the paper's claims")
    rp.add_argument("dir", metavar="DIR")
    rp.set_defaults(func=cmd_report)

    from sasa.study.stability_cli import add_parser as add_stability_parser
    add_stability_parser(sub)
    from sasa.robust_cli import add_parser as add_design_parser
    add_design_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return args.func(args)
    except SasaError as e:   # invalid input: 2; a failed build, run or missing tool: 1
        print(f"error: {e}", file=sys.stderr)
        return e.exit_status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
