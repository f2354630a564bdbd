"""The study subcommands of the ``drawbar`` CLI: ``compare``, ``modes``, ``fit`` (docs/study.md).

``service/cli.py`` calls :func:`add_subcommands` with its subparsers; parsing and dispatch live here.
"""
from __future__ import annotations

import sys


def _fail(msg: str, code: int = 2) -> int:
    print(f"drawbar: {msg}", file=sys.stderr)
    return code


def cmd_compare(args) -> int:
    from drawbar.logs.compare import CompareError, compare, write_compare

    labels = args.labels.split(",") if args.labels else None
    try:
        cmp = compare(args.runs, align=args.align, labels=labels)
    except CompareError as exc:
        return _fail(str(exc))
    files = write_compare(cmp, args.out)
    for n in cmp.notes:
        print(f"  note: {n}", file=sys.stderr)
    print(f"compared {len(cmp.runs)} runs ({', '.join(cmp.labels)}), {len(cmp.matched)} connections; largest "
          f"difference {cmp.max_abs_difference():.6g}; most changed coupling: {cmp.most_changed} -> "
          f"{files['compare.csv']}, {files['compare.html']}")
    return 0


def cmd_modes(args) -> int:
    from drawbar.consists.modal import scenario_modes
    from drawbar.service.cli_input import build_check_or_exit, load_or_exit

    sc, _ = load_or_exit(args.scenario)
    build_check_or_exit(sc, args.scenario)
    try:
        r = scenario_modes(sc, args.stiffness, args.side, args.stroke_m)
    except (ValueError, NotImplementedError) as exc:
        return _fail(f"{args.scenario}: {exc}")
    print(f"{sc.scenario.name}: {len(r.frequencies_Hz)} modes ({r.stiffness} stiffness, {args.side} side), "
          f"{r.n_rigid_body} rigid-body")
    print(f"  {'mode':>4}  {'f, Hz':>12}  {'period, s':>10}")
    for _, row in r.table().head(args.show).iterrows():
        per = "rigid" if row["rigid_body"] else f"{row['period_s']:.4g}"
        print(f"  {int(row['mode']):>4}  {row['frequency_Hz']:>12.6g}  {per:>10}")
    for n in r.notes:
        print(f"  note: {n}")
    if args.out:
        from drawbar.logs.study_report import write_modes

        files = write_modes(r, args.out, args.shapes)
        print(f"-> {', '.join(str(p) for p in files.values())}")
    return 0


def _fixed(items) -> dict:
    out = {}
    for it in items or []:
        key, sep, val = it.partition("=")
        if not sep:
            raise ValueError(f"--fix {it!r}: expected NAME=VALUE")
        try:
            out[key.strip()] = float(val)
        except ValueError:
            out[key.strip()] = val.strip()
    return out


def cmd_fit(args) -> int:
    from drawbar.buffers.fit import DEFAULT_QUASI_STATIC_RATE_MPS, FitError, MeasuredLoop, fit
    from drawbar.logs.study_report import write_fit

    try:
        loop = MeasuredLoop.read_csv(args.measured, args.rate_mps or DEFAULT_QUASI_STATIC_RATE_MPS)
        result = fit(loop, args.model, _fixed(args.fix), args.knots)
    except FitError as exc:
        print(f"drawbar: cannot fit {args.measured}:", file=sys.stderr)
        for p, m in exc.problems:
            print(f"  {p}: {m}" if p else f"  {m}", file=sys.stderr)
        return 2
    except ValueError as exc:
        return _fail(f"cannot fit {args.measured}: {exc}")
    files = write_fit(result, args.out, args.name)
    print(result.toml_block(args.name), end="")
    print(f"# RMS force error {result.rms_force_N:.4g} N ({100 * result.rms_force_N / max(abs(loop.force_N).max(), 1e-300):.3g} % "
          f"of the peak), max {result.max_abs_force_N:.4g} N; loop energy measured {result.loop_energy_measured_J:.5g} J, "
          f"fitted {result.loop_energy_fitted_J:.5g} J ({100 * result.loop_energy_error:+.3g} %)")
    for n in result.notes:
        print(f"# note: {n}")
    print(f"-> {', '.join(str(p) for p in files.values())}")
    return 0


def add_subcommands(sub) -> None:
    """Add ``compare``, ``modes`` and ``fit`` to the ``drawbar`` subparsers."""
    # nothing imported here: `drawbar --help` and the other commands stay fast
    p = sub.add_parser("compare", help="compare run folders: per-connection differences, overlaid envelopes")
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="run folders; the first is the reference")
    p.add_argument("--out", required=True, help="output folder (compare.csv, compare.html)")
    p.add_argument("--align", choices=["index", "name"],
                   help="match connections of different trains by index from the head or by name")
    p.add_argument("--labels", help="comma-separated run labels (default: folder names)")
    p.set_defaults(func=cmd_compare)
    p = sub.add_parser("modes", help="natural frequencies and mode shapes of a scenario's consist")
    p.add_argument("scenario", help="scenario file, TOML or JSON (docs/scenarios.md)")
    p.add_argument("--stiffness", choices=["loading", "locked"], default="loading",
                   help="gear loading tangent, or the locked stiffness of friction gears")
    p.add_argument("--side", choices=["buff", "draft"], default="buff", help="which side's element")
    p.add_argument("--stroke-m", type=float, default=0.0, help="linearise about this element stroke (m)")
    p.add_argument("--show", type=int, default=20, help="modes printed")
    p.add_argument("--shapes", type=int, default=4, help="elastic mode shapes plotted")
    p.add_argument("--out", help="output folder (modes.csv, modes.json, modes.png)")
    p.set_defaults(func=cmd_modes)
    p = sub.add_parser("fit", help="fit a draft-gear model to a measured force-stroke loop")
    p.add_argument("measured", help="CSV: stroke_m (or stroke_mm), force_N (or force_kN), optional t_s or stroke_rate_mps")
    p.add_argument("--model", required=True, help="friction_real, rubber, hydraulic or spring")
    p.add_argument("--out", required=True, help="output folder (fit.toml, fit.json, fit.png)")
    p.add_argument("--name", default="fitted", help="gear name of the [gears.NAME] block")
    p.add_argument("--knots", type=int, default=4, help="friction_real: table points fitted per curve")
    p.add_argument("--fix", action="append", metavar="NAME=VALUE", help="hold a parameter (repeatable)")
    p.add_argument("--rate-mps", type=float, default=None,
                   help="stroke rate assumed for a record without time or rate column (default 0.05)")
    p.set_defaults(func=cmd_fit)


if __name__ == "__main__":  # pragma: no cover
    print("use: drawbar compare|modes|fit ...", file=sys.stderr)
    raise SystemExit(2)
