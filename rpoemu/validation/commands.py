"""``rpoemu validate base|stewart``: the paper's validation scenarios, their summary (JSON)
and figures."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rpoemu.cli_args import OUT_DIR, OUT_FILE, Number
from rpoemu.errors import EXIT_CHECK_FAILED, EXIT_OK, InputError
from rpoemu.rig import default_rig_path, load_rig


def cmd_validate_base(args: argparse.Namespace) -> int:
    from rpoemu.validation.base_report import format_table, run_base_validation, write_plots

    rig = load_rig(args.rig)
    _plots_need(args)
    summary, free, runs = run_base_validation(rig, duration_s=args.duration)
    if args.plots:
        summary["plots"] = [str(p) for p in write_plots(Path(args.plots), free, runs)]
    _emit(args, summary)
    if not args.json:
        print(f"rpoemu validate base: rig {rig.rig.name!r}, {args.duration:g} s per scenario")
        print(format_table(summary))
        for p in summary.get("plots", []):
            print(f"wrote {p}")
        if args.json_out:
            print(f"wrote {args.json_out}")
    return EXIT_CHECK_FAILED if summary["failed"] else EXIT_OK


def cmd_validate_stewart(args: argparse.Namespace) -> int:
    from rpoemu.validation.stewart_report import format_sweep, run_stewart_validation, write_plots

    rig = load_rig(args.rig)
    if rig.platform is None:
        raise InputError(args.rig, "has no [platform] section", key="platform")
    _plots_need(args)
    summary, main, energy, rows = run_stewart_validation(rig, args.duration,
                                                         do_sweep=not args.no_sweep)
    if args.plots:
        summary["plots"] = [str(p) for p in write_plots(Path(args.plots), main, energy, rows)]
    _emit(args, summary)
    if not args.json:
        print(f"rpoemu validate stewart: rig {rig.rig.name!r}")
        for key in ("stewart_pos_err_rms_m", "stewart_pos_err_max_m", "stewart_vel_err_rms_mps",
                    "interaction_force_max_N", "leg_force_max_N", "leg_speed_max_m_s",
                    "coupled_energy_rel_drift_max", "formulation_agreement_rel",
                    "coupled_form_agreement_rel"):
            print(f"  {key:32s} {summary[key]:.4g}")
        if rows:
            print(format_sweep(rows))
        print("failed: " + (", ".join(summary["failed"]) or "none"))
        for p in summary.get("plots", []):
            print(f"wrote {p}")
    return EXIT_CHECK_FAILED if summary["failed"] else EXIT_OK


def _plots_need(args: argparse.Namespace) -> None:
    if args.plots:                                  # before the scenarios run, not after
        from rpoemu.extras import need

        need("analysis", "--plots", "matplotlib")


def _emit(args: argparse.Namespace, summary: dict) -> None:
    """Write --json-out and print --json; the same object either way."""
    text = json.dumps(summary, indent=2)
    if args.json_out:
        Path(args.json_out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json_out).write_text(text + "\n")
    if args.json:
        print(text)


def _add_report_arguments(p: argparse.ArgumentParser, duration: float, duration_help: str,
                          plots_help: str, min_s: float) -> None:
    """What the validation commands share."""
    p.add_argument("--rig", default=str(default_rig_path()), help="rig TOML file")
    p.add_argument("--duration", type=Number(float, gt=min_s, unit="s"), default=duration,
                   help=f"{duration_help} (default {duration:g})")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--json-out", metavar="FILE", type=OUT_FILE, help="also write the JSON "
                   "summary here")
    p.add_argument("--plots", metavar="DIR", type=OUT_DIR, help=f"write {plots_help} into DIR")


def add_commands(sub) -> None:
    val = sub.add_parser("validate")
    val_sub = val.add_subparsers(dest="what", required=True)
    base = val_sub.add_parser(
        "base", help="paper §2.4: free-motion energy/constraints and dynamic vs kinematic "
                     "tracking (exit 1 if a target is missed)")
    _add_report_arguments(base, 10.0, "seconds per scenario", "Figs 4-9 as PNG files", 1.0)
    base.set_defaults(func=cmd_validate_base)
    stew = val_sub.add_parser(
        "stewart", help="paper §3.2: coupled base + platform tracking (Eqs. 39-40), energy, "
                        "formulation agreement, frequency/rate sweep "
                        "(exit 1 if a target is missed)")
    _add_report_arguments(stew, 3.0, "seconds of the Eq. 39-40 run", "Figs 10-12 and the sweep",
                          0.2)
    stew.add_argument("--no-sweep", action="store_true", help="skip the frequency/rate sweep")
    stew.set_defaults(func=cmd_validate_stewart)
