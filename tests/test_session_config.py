"""The session file's numbers: each has a plausible range, and a typo of several orders of
magnitude is refused with the file, the key and its own line (as the rig's)."""

from __future__ import annotations

import pytest

from rpoemu.session_config import SessionConfig, parse_session
from tests import config_walk
from tests.conftest import REPO

NOT_HERE: set[str] = set()
"""Tables whose ranges are checked with them elsewhere."""

DOCKING = """
[docking]
contact_distance_m = 0.15
target_port_m = [0.0, 0.5, 0.0]
target_port_axis = [0.0, -1.0, 0.0]
target_port_up = [0.0, 0.0, 1.0]
chaser_port_m = [0.0, 0.3, 0.0]
chaser_port_axis = [0.0, 1.0, 0.0]
chaser_port_up = [0.0, 0.0, 1.0]
"""
"""Every [docking] value given (nonzero), so that the walk finds each."""
FULL = config_walk.with_defaults(
    SessionConfig, (REPO / "examples" / "session.toml").read_text() + DOCKING,
    {"split.control_rate_Hz": 1000.0})
LEAVES = [leaf for leaf in config_walk.leaves(SessionConfig, FULL) if leaf[0][0] not in NOT_HERE]
IDS = [config_walk.dotted(t, k, c) for t, k, c, _, _ in LEAVES]


def test_the_walk_covers_every_table():
    assert {t[0] for t, _, _, _, _ in LEAVES} == {"lab", "split", "sim", "docking"}
    assert {"split.control_rate_Hz", "split.singularity_check_every", "lab.floor_y_m[0]",
            "lab.origin_m[0]", "sim.plant_rate_Hz"} <= set(IDS)
    parse_session(FULL)


@pytest.mark.parametrize(("table", "key", "cell", "kind", "field"), LEAVES, ids=IDS)
def test_every_number_of_the_session_has_a_range_and_a_typo_is_refused_on_its_line(
        table, key, cell, kind, field):
    config_walk.typos_refused(parse_session, FULL, table, key, cell, kind)
