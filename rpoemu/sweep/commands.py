"""``rpoemu sweep``: the CLI over :mod:`rpoemu.sweep.run`."""

from __future__ import annotations

import json
import re
from pathlib import Path

from rpoemu.errors import EXIT_CHECK_FAILED, EXIT_OK, InputError

_SCHEDULER = re.compile(r"^tcp://[^/:]+:\d{1,5}$")


def cmd_sweep(args) -> int:
    import logging

    from rpoemu.extras import need

    # the application's choice: a sample's failure is its row; distributed's own warnings
    # (tasks cancelled by a Ctrl-C) and tornado's error from its cancelled sync call add
    # nothing but tracebacks to "interrupted: N rows kept"
    logging.getLogger("distributed").setLevel(logging.ERROR)
    logging.getLogger("tornado.application").setLevel(logging.CRITICAL)

    if args.workers is not None and args.scheduler:
        raise InputError("--workers", "a lab's scheduler has its own workers: give one of "
                         "--workers and --scheduler")
    if args.scheduler and not _SCHEDULER.match(args.scheduler):
        raise InputError("--scheduler", f"{args.scheduler!r}: expected tcp://HOST:PORT")
    need("sweep", "rpoemu sweep")
    from rpoemu.sweep.run import run_sweep

    out = Path(args.out)
    rows = run_sweep(Path(args.spec), out, args.workers, args.scheduler, args.resume)
    s = json.loads((out / "report.json").read_text())
    if args.json:
        print(json.dumps(s, indent=2))
    else:
        print((out / "report.md").read_text())
        print(f"table: {out / 'results.parquet'} ({len(rows)} rows)")
    return EXIT_OK if s["completed"] == s["samples"] else EXIT_CHECK_FAILED


def add_command(sub) -> None:
    from rpoemu.cli_args import OUT_DIR, Number

    p = sub.add_parser("sweep")
    p.add_argument("spec", help="SPEC.toml (examples/sweep/demo.toml)")
    p.add_argument("--out", required=True, metavar="DIR", type=OUT_DIR)
    p.add_argument("--workers", type=Number(int, ge=1, le=256), default=None, metavar="N",
                   help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="an existing Dask "
                   "scheduler instead of a local cluster")
    p.add_argument("--resume", action="store_true", help="continue a sweep from the rows "
                   "already in DIR")
    p.add_argument("--json", action="store_true", help="print the report as one JSON object")
    p.set_defaults(func=cmd_sweep)
