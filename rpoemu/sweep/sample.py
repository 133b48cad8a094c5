"""One sample of a sweep: its rig and session files (the nominal ones with the sample's
values), a real lockstep session on the sim plant with its own log, and its row of the
results table. The controllers keep the nominal model: a varied ``base.*`` or ``platform.*``
key leaves ``[base_model]`` / ``[platform_model]`` at the nominal plant (written out when the
rig had none), so the plant differs from what the controllers believe: a robustness study."""

from __future__ import annotations

import copy
import re
import tomllib
from pathlib import Path

import tomli_w

_PART = re.compile(r"([A-Za-z_]\w*)(?:\[(\d+)\])?")


def get(tree: dict, path: str):
    node = tree
    for name, index in _PART.findall(path):
        node = node[name]
        if index:
            node = node[int(index)]
    return node


def put(tree: dict, path: str, value) -> None:
    parts = _PART.findall(path)
    node = tree
    for name, index in parts[:-1]:
        node = node[name] if not index else node[name][int(index)]
    name, index = parts[-1]
    if index:
        node[name][int(index)] = value
    elif isinstance(node[name], list):                  # a vector: one factor for all
        node[name] = [value * x / node[name][0] if node[name][0] else value
                      for x in node[name]]
    else:
        node[name] = value


def nominal_values(spec, rig_tree: dict, session_tree: dict) -> list[float]:
    """Each varied key's nominal value (a vector's first element). :raises KeyError: a key
    the file does not have"""
    out = []
    for v in spec.vary:
        x = get(rig_tree if v.file == "rig" else session_tree, v.path)
        out.append(float(x[0] if isinstance(x, list) else x))
    return out


def sample_files(spec, rig_tree: dict, session_tree: dict, values, where: Path
                 ) -> tuple[Path, Path]:
    """The sample's rig.toml and session.toml in ``where``; the controllers' models frozen at
    the nominal plant."""
    rig, session = copy.deepcopy(rig_tree), copy.deepcopy(session_tree)
    for part, model in (("base", "base_model"), ("platform", "platform_model")):
        if any(v.file == "rig" and v.path.split(".")[0] == part for v in spec.vary) \
                and model not in rig and part in rig:
            rig[model] = copy.deepcopy(rig_tree[part])
    for v, x in zip(spec.vary, values, strict=True):
        put(rig if v.file == "rig" else session, v.path, float(x))
    where.mkdir(parents=True, exist_ok=True)
    (where / "rig.toml").write_text(tomli_w.dumps(rig))
    (where / "session.toml").write_text(tomli_w.dumps(session))
    return where / "rig.toml", where / "session.toml"


def run_sample(job: dict) -> dict:
    """In a worker: one session and its metrics. A session that faults or a sample that
    raises is a row with its cause (the sweep goes on)."""
    import msgspec

    from rpoemu.log.metrics import analyze
    from rpoemu.log.requirements import check, load_requirements, lookup
    from rpoemu.runtime.request import RunRequest
    from rpoemu.runtime.run import build_setup
    from rpoemu.runtime.session import run_embedded
    from rpoemu.sweep.spec import SweepSpec

    spec = msgspec.convert(job["spec"], SweepSpec)
    base, where = Path(job["base"]), Path(job["where"])
    row: dict = {"sample": job["sample"], **dict(zip(job["names"], job["values"], strict=True))}
    try:
        rig_path, session_path = sample_files(spec, job["rig_tree"], job["session_tree"],
                                              job["values"], where)
        s = spec.sweep
        req = RunRequest(base / s.trajectory, rig=rig_path, session=session_path,
                         attitude=base / s.attitude if s.attitude else None,
                         target=base / s.target if s.target else None,
                         duration=s.duration_s, out=where / "session.mcap", scene=False)
        setup, report = build_setup(req)
        if not report.feasible:
            fv = report.first_violation
            return {**row, "state": "infeasible",
                    "error": f"{fv['constraint']} at t = {fv['t_s']:.3f} s"}
        r = run_embedded(setup, progress=False)
        row.update(state=r.state, error="" if r.state == "done" else r.reason)
        a = analyze(r.mcap)
        for m in spec.sweep.metrics:
            found = lookup(a, m)
            row[m] = float(found[0][1]) if found and isinstance(found[0][1], (int, float)) \
                else None
        if spec.sweep.requirements:
            for c in check(a, load_requirements(base / spec.sweep.requirements)):
                row[f"meets:{c['metric']}"] = bool(c["met"])
    except Exception as err:  # noqa: BLE001 - a row with its cause, not a lost sweep
        row.update(state="error", error=f"{type(err).__name__}: {err}")
    return row


def nominal_trees(spec, base: Path) -> tuple[dict, dict]:
    from rpoemu.rig import default_rig_path
    from rpoemu.session_config import default_session_path

    rig = base / spec.sweep.rig if spec.sweep.rig else default_rig_path()
    session = base / spec.sweep.session if spec.sweep.session else default_session_path()
    return (tomllib.loads(Path(rig).read_text()), tomllib.loads(Path(session).read_text()))
