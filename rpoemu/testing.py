"""pytest plugin for a lab's own rig (registered as ``rpoemu`` by a ``pytest11`` entry point:
installing rpoemu is enough, ``pytest`` in the lab's repository finds these fixtures).

Which rig: ``--rpoemu-rig FILE`` on the command line, else ``rpoemu_rig = FILE`` in the
project's pytest ini (relative to its rootdir), else rpoemu's packaged example rig; likewise
``--rpoemu-session`` / ``rpoemu_session``. Fixtures:

- ``rpoemu_rig_path``, ``rpoemu_rig``: the rig file and its checked :class:`RigConfig`;
- ``rpoemu_run``: runs a real session (lockstep, the sim plant or virtual CAN) and returns a
  :class:`SessionRun` (outcome, log, its analysis, the CAN frames);
- ``rpoemu_virtual_can``: the rig's CAN backend on python-can's virtual buses, its simulated
  CiA 402 drives booted and configured, the masters up (nothing enabled yet).

Assertions: :func:`assert_completed`, :func:`assert_faulted`, :func:`assert_metrics` (limits
on any number of ``rpoemu analyze``), :func:`assert_requirements` (a requirements TOML),
:func:`can_frames`. Nothing here arms real hardware: a rig on real interfaces is refused
(:class:`~rpoemu.errors.NotArmedError`) unless its test names ``can_interface="virtual"``.
See docs/testing.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import pytest


def pytest_addoption(parser) -> None:
    group = parser.getgroup("rpoemu", "rpoemu rig")
    group.addoption("--rpoemu-rig", metavar="FILE", help="the rig TOML of rpoemu's fixtures")
    group.addoption("--rpoemu-session", metavar="FILE", help="the session TOML of rpoemu_run")
    parser.addini("rpoemu_rig", "the rig TOML of rpoemu's fixtures (relative to the rootdir)")
    parser.addini("rpoemu_session", "the session TOML of rpoemu_run (relative to the rootdir)")


def _configured(config, name: str) -> Path | None:
    given = config.getoption(f"--rpoemu-{name}")
    if given:
        return Path(given).resolve()
    ini = config.getini(f"rpoemu_{name}")
    return (Path(config.rootpath) / ini).resolve() if ini else None


@pytest.fixture(scope="session")
def rpoemu_rig_path(pytestconfig) -> Path:
    from rpoemu.rig import default_rig_path

    return _configured(pytestconfig, "rig") or Path(default_rig_path())


@pytest.fixture(scope="session")
def rpoemu_session_path(pytestconfig) -> Path | None:
    """None: the packaged session, at the rig's rate for the backend."""
    return _configured(pytestconfig, "session")


@pytest.fixture(scope="session")
def rpoemu_rig(rpoemu_rig_path):
    from rpoemu.rig import load_rig

    return load_rig(rpoemu_rig_path)


@dataclass
class SessionRun:
    """One session's outcome and its log."""

    state: str
    reason: str
    exit_code: int
    log: Path
    events: list[dict] = field(default_factory=list)
    ended_s: float | None = None
    root: Path | None = None
    """The pytest rootdir, whence relative paths (a requirements file) are taken."""

    @cached_property
    def analysis(self) -> dict:
        """What ``rpoemu analyze --json`` prints for the log."""
        from rpoemu.log import analyze

        return analyze(self.log)


class SessionRunner:
    """``rpoemu_run(trajectory, backend="sim", duration=None, **options)``: one real session
    (lockstep unless ``realtime=True``) into the test's temporary directory. Keywords are
    :class:`~rpoemu.runtime.request.RunRequest`'s fields; any other keyword is an option of
    the backend (``can_interface="virtual"``, ``can_fault=["emcy:wheel1@0.5"]``).
    :raises AssertionError: the plan is infeasible or the backend's preflight refuses"""

    PATHS = ("rig", "session", "attitude", "target")
    """The keywords that are files: a relative one is taken from the rootdir, as the ini's."""

    def __init__(self, rig: Path, session: Path | None, where: Path,
                 root: Path | None = None) -> None:
        self.rig, self.session, self.where = rig, session, where
        self.root = root
        self.count = 0

    def rooted(self, path):
        """A relative path from the rootdir, so that a test reads the same files whatever
        directory pytest was started from."""
        if path is None or self.root is None or Path(path).is_absolute():
            return path
        return self.root / path

    def __call__(self, trajectory, **kw) -> SessionRun:
        from rpoemu.backend import backend_options
        from rpoemu.runtime.request import RunRequest
        from rpoemu.runtime.run import build_setup, preflight_verdict
        from rpoemu.runtime.session import run_embedded

        self.count += 1
        trajectory = self.rooted(trajectory)
        kw.update({k: self.rooted(kw[k]) for k in self.PATHS if k in kw})
        kw.setdefault("out", self.where / f"session{self.count}.mcap")
        kw.setdefault("rig", self.rig)
        kw.setdefault("session", self.session)
        request = RunRequest.of(trajectory, **kw)
        setup, report = build_setup(request)
        said: list[str] = []
        if not preflight_verdict(setup, report, said.append):
            raise AssertionError("preflight refused the session:\n" + "\n".join(said))
        setup.backend_options["armed"] = backend_options(request.backend).arm(
            request, setup.rig, ask=_never)
        r = run_embedded(setup, progress=False)
        return SessionRun(r.state, r.reason, r.exit_code, r.mcap, r.events, r.ended_s,
                          self.root)


def _never(prompt: str) -> str:
    """A test never types the rig's name: real hardware stays unarmed."""
    return ""


@pytest.fixture
def rpoemu_run(rpoemu_rig_path, rpoemu_session_path, tmp_path, pytestconfig) -> SessionRunner:
    return SessionRunner(rpoemu_rig_path, rpoemu_session_path, tmp_path,
                         Path(pytestconfig.rootpath))


@pytest.fixture
def rpoemu_virtual_can(rpoemu_rig, tmp_path):
    """The rig's CAN backend on virtual buses, prepared: drives booted, PDOs configured,
    masters up, frames logged to ``tmp_path/virtual.can-<bus>.log``. Call ``start(*state)``
    (e.g. :func:`home_state`) and ``step`` as a session would; closed after the test."""
    from rpoemu.drivers.can_backend import CanBackend
    from rpoemu.rig import at_control_rate

    if rpoemu_rig.can is None:
        pytest.fail("rpoemu_virtual_can: the rig has no [can] section")
    rig = at_control_rate(rpoemu_rig, rpoemu_rig.can.rate_Hz)
    be = CanBackend(rig, None, interface="virtual", raw_log_prefix=str(tmp_path / "virtual"))
    try:
        be.prepare()
        yield be
    finally:
        be.close()


def home_state(rig):
    """(q_b, v_b, q_m, qd_m): the base at rest at the origin, the plate at its home pose."""
    import numpy as np

    q_m = np.array([0.0, 0.0, rig.platform.geometry.mount_height_m, 0.0, 0.0, 0.0])
    return np.zeros(12), np.zeros(3), q_m, np.zeros(6)


def assert_completed(run: SessionRun) -> None:
    """Done, exit 0: the trajectory ran to its end and every drive confirmed the stop."""
    if run.state != "done" or run.exit_code != 0:
        events = "\n".join(f"  {e['node']}: {e['kind']}: {e['text'].splitlines()[0]}"
                           for e in run.events if e["text"])
        raise AssertionError(f"session {run.state} (exit {run.exit_code}): {run.reason}\n"
                             + events)


def assert_faulted(run: SessionRun, match: str | None = None) -> None:
    """Faulted (exit 1), and ``match`` in its reason or one of its events' texts."""
    if run.state != "faulted" or run.exit_code != 1:
        raise AssertionError(f"expected a faulted session, got {run.state} (exit "
                             f"{run.exit_code}): {run.reason}")
    texts = [run.reason] + [e["text"] for e in run.events]
    if match is not None and not any(match in t for t in texts):
        raise AssertionError(f"no {match!r} in the reason or the events: {texts}")


def assert_metrics(run: SessionRun, limits: dict[str, float | tuple]) -> None:
    """``{"fidelity.orbit.position_m.rms": 5e-3, "docking.closing_rate_m_s": (0.05, 0.1)}``:
    a number is a maximum, a pair (min, max; None for no bound). Every miss is named."""
    from rpoemu.log.requirements import Requirement, Requirements

    rows = []
    for metric, lim in limits.items():
        lo, hi = lim if isinstance(lim, tuple) else (None, lim)
        rows.append(Requirement(metric, min=lo, max=hi))
    _assert_met(run, Requirements(require=rows))


def assert_requirements(run: SessionRun, path: str | Path) -> None:
    """A requirements TOML of ``rpoemu analyze --require``: a relative path from the
    rootdir, or the name of one rpoemu ships (``idss``)."""
    from rpoemu.log.requirements import load_requirements

    if run.root is not None and (run.root / path).is_file():
        path = run.root / path                  # else a name rpoemu ships ("idss") or an error
    _assert_met(run, load_requirements(path))


def _assert_met(run: SessionRun, reqs) -> None:
    from rpoemu.log.requirements import check

    rows = check(run.analysis, reqs)
    names = [r for r in rows if r.get("unknown")]
    missed = [r for r in rows if not r["met"] and not r.get("unknown")]
    parts = [*(["unknown metrics (a typo?):", *(f"  {r['problem']}" for r in names)]
               if names else []),
             *(["requirements not met:", *(f"  {r['metric']}: {r['problem']}"
                                           for r in missed)] if missed else [])]
    if parts:
        raise AssertionError("\n".join(parts))


def can_frames(source, bus: str) -> list:
    """The frames of CAN bus ``bus`` so far (python-can Messages, as logged), of a
    :class:`SessionRun`, or of the open ``rpoemu_virtual_can`` backend."""
    import can

    from rpoemu.drivers.raw_log import raw_log_path

    if isinstance(source, SessionRun):
        prefix = Path(source.log).with_suffix("")
    else:
        if source.raw is None:
            raise AssertionError("this backend logs no frames (no raw_log_prefix)")
        source.raw.flush()
        prefix = Path(source.raw_log_prefix)
    path = raw_log_path(prefix, bus)
    if not path.exists():
        raise AssertionError(f"no CAN log {path} (a sim run has none)")
    return list(can.LogReader(str(path)))
