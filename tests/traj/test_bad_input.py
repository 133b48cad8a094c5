"""Every malformed-input case: exit 2, ``file:line: reason``, nothing planned."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

FIX = Path(__file__).parent / "fixtures"

CASES = [  # file, line, words of the reason
    ("malformed_number.oem", 19, "malformed number"),
    ("nan.csv", 5, "not a finite number"),
    ("inf.oem", 20, "not a finite number"),
    ("time_not_increasing.csv", 6, "time not strictly increasing"),
    ("duplicate_epoch.oem", 20, "duplicate epoch"),
    ("missing_keyword.oem", 5, "missing mandatory keyword REF_FRAME"),
    ("unknown_frame.oem", 9, "unknown frame 'ITRF'"),
    ("unknown_time_system.oem", 10, "unknown time system"),
    ("quaternion_not_unit.aem", 20, "quaternion far from unit norm"),
    ("gap.oem", 35, "cannot bridge"),
    ("keyword_in_data.oem", 20, "inside the data block"),
    ("inconsistent_time_systems.oem", 29, "inconsistent time systems"),
    ("aem2_quaternion_type.aem", 13, "not allowed in AEM 2.0"),
    ("too_few_samples.oem", 5, "needs 4"),
    ("unknown_column.csv", 1, "unknown column"),
    ("bad_epoch.oem", 18, "month must be in 1..12"),
    ("epoch_past_2262.oem", 21, "`epoch` 2263-04-11T00:00:05 is past the epochs that int64 "
                                "nanoseconds since 1970 hold (1677-09-21T00:12:43 to "
                                "2262-04-11T23:47:16)"),
    ("stop_past_2262.oem", 12, "`STOP_TIME` 2300-01-01T00:00:00 is past the epochs"),
    ("start_before_1677.aem", 10, "`START_TIME` 1600-001T00:00:00 is before the epochs"),
    ("epochs_292_years_apart.oem", 16, "`epoch` more than 292 years after the first epoch"),
]


def _check(*args):
    return subprocess.run([sys.executable, "-m", "rpoemu.cli", "check", *map(str, args)],
                          capture_output=True, text=True)


@pytest.mark.parametrize(("name", "line", "words"), CASES, ids=[c[0] for c in CASES])
def test_bad_input_exits_2_with_file_line_reason(name, line, words):
    path = FIX / name
    if path.suffix == ".aem":
        r = _check(FIX / "good.oem", "--attitude", path)
    else:
        r = _check(path)
    assert r.returncode == 2, r.stdout + r.stderr
    assert f"{path}:{line}:" in r.stderr
    assert words in r.stderr
    assert r.stdout == ""                       # nothing planned, nothing reported as checked


def test_the_good_fixtures_pass():
    for args in ((FIX / "good.oem",), (FIX / "good.oem", "--attitude", FIX / "good.aem"),
                 (FIX / "good.csv",)):
        r = _check(*args)
        assert r.returncode == 0, r.stderr
        assert "feasible" in r.stdout


def test_fixtures_are_current():
    from tests.traj.make_fixtures import FIXTURES

    for name, text in FIXTURES.items():
        assert (FIX / name).read_text() == text, name
