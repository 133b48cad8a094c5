"""``rpoemu sweep SPEC.toml --out DIR``: every sample a real lockstep session (its own log in
``DIR/samples/NNNN/``), run on Dask: a ``distributed.LocalCluster`` on this machine (as many
worker processes as cores, one thread each, loopback only, no dashboard) or a lab's scheduler
(``--scheduler tcp://HOST:PORT``). Each finished sample writes its row (``row.json``) at once,
so ``--resume`` continues from them and a worker that dies costs its sample only (a row with
the cause). The table (``results.parquet``) is sorted by sample: the same spec and seed give
the same table. The numba kernels are compiled (or loaded) once here before any worker
starts, so the workers only load the shared cache."""

from __future__ import annotations

import json
import signal
from pathlib import Path

import msgspec

from rpoemu.errors import ConfigError, InputError, Interrupted
from rpoemu.sweep.sample import nominal_trees, nominal_values, run_sample
from rpoemu.sweep.spec import draw, load_spec

ROW = "row.json"


def _warm_kernels(job: dict) -> None:
    """Compile (or load) the plant's and the controllers' kernels into the shared numba cache
    here, once: a tenth of a second of the first sample's session, outside the sweep."""
    import tempfile

    from rpoemu.runtime.request import RunRequest
    from rpoemu.runtime.run import build_setup
    from rpoemu.runtime.session import run_embedded

    s, base = job["spec"]["sweep"], Path(job["base"])
    with tempfile.TemporaryDirectory() as d:
        setup, _ = build_setup(RunRequest(
            base / s["trajectory"], attitude=base / s["attitude"] if s["attitude"] else None,
            target=base / s["target"] if s["target"] else None,
            rig=base / s["rig"] if s["rig"] else None,
            session=base / s["session"] if s["session"] else None,
            duration=0.1, out=Path(d) / "warm.mcap", scene=False))
        run_embedded(setup, progress=False)


def jobs(spec_path: Path, out: Path, resume: bool) -> tuple[list[dict], list[dict], list[str]]:
    """The samples still to run, the rows already written (``--resume``), the parameter
    names. :raises InputError: an output directory with rows, without --resume"""
    spec, base = load_spec(spec_path)
    rig_tree, session_tree = nominal_trees(spec, base)
    try:
        nominal = nominal_values(spec, rig_tree, session_tree)
    except (KeyError, IndexError, TypeError) as err:
        raise ConfigError(str(spec_path), f"a varied key is not in its file: {err}") from err
    values = draw(spec, nominal)
    names = [f"{v.file}:{v.path}" for v in spec.vary]
    samples = out / "samples"
    done = sorted(samples.glob(f"*/{ROW}")) if samples.is_dir() else []
    if done and not resume:
        raise InputError("--out", f"{out} holds {len(done)} rows of a sweep: give --resume to "
                         "continue it, or another directory")
    rows = [json.loads(p.read_text()) for p in done]
    have = {r["sample"] for r in rows}
    spec_dict = msgspec.to_builtins(spec)
    todo = [{"spec": spec_dict, "base": str(base), "sample": i, "names": names,
             "values": [float(x) for x in values[i]], "rig_tree": rig_tree,
             "session_tree": session_tree, "where": str(samples / f"{i:04d}")}
            for i in range(spec.sweep.samples) if i not in have]
    return todo, rows, names


def _write_row(job: dict, row: dict) -> dict:
    where = Path(job["where"])
    where.mkdir(parents=True, exist_ok=True)
    (where / ROW).write_text(json.dumps(row, sort_keys=True))
    return row


def run_sweep(spec_path: Path, out: Path, workers: int | None = None,
              scheduler: str | None = None, resume: bool = False, say=print) -> list[dict]:
    """Every sample's row, sorted; the table and the report written into ``out``."""
    from distributed import Client

    todo, rows, names = jobs(spec_path, out, resume)
    out.mkdir(parents=True, exist_ok=True)
    if rows:
        say(f"sweep: {len(rows)} rows already in {out}, {len(todo)} samples to run")
    if todo:
        _warm_kernels(todo[0])
        cluster = None if scheduler else _local_cluster(workers)
        try:
            _run_all(Client(scheduler or cluster), todo, rows, names, scheduler, say)
        except KeyboardInterrupt:
            raise Interrupted(signal.SIGINT, f"sweep interrupted: {len(rows)} rows kept in "
                              f"{out}; --resume continues it") from None
        finally:
            if cluster is not None:
                cluster.close()
    rows.sort(key=lambda r: r["sample"])
    from rpoemu.sweep.report import write_report, write_table

    write_table(rows, out / "results.parquet")
    write_report(rows, names, out)
    return rows


def _local_cluster(workers: int | None):
    """Workers on 127.0.0.1, one thread each, no dashboard; started with SIGINT ignored, which
    they inherit: Ctrl-C reaches this process alone, which closes them (else every worker
    printed its own KeyboardInterrupt traceback)."""
    import os

    from distributed import LocalCluster

    os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "error")   # the workers' own logs
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            host="127.0.0.1", dashboard_address=None)
    finally:
        signal.signal(signal.SIGINT, previous)


def _run_all(client, todo: list[dict], rows: list[dict], names: list[str],
             scheduler: str | None, say) -> None:
    """Every job on the cluster; each row written (and appended) as its sample finishes."""
    from distributed import as_completed

    with client:
        say(f"sweep: {len(todo)} samples on {len(client.scheduler_info()['workers'])} "
            f"Dask workers ({scheduler or 'a local cluster'})")
        futures = {client.submit(run_sample, job, pure=False, key=f"sample-{job['sample']}"):
                   job for job in todo}
        for n, fut in enumerate(as_completed(futures), 1):
            job = futures[fut]
            try:
                row = fut.result()
            except Exception as err:  # noqa: BLE001 - a dead worker: the row says so
                row = {"sample": job["sample"],
                       **dict(zip(names, job["values"], strict=True)),
                       "state": "error", "error": f"{type(err).__name__}: {err}"}
            rows.append(_write_row(job, row))
            say(f"sweep: {n}/{len(todo)} sample {row['sample']}: {row['state']}")
