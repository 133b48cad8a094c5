"""The session fixtures of tests/runtime, for the secure session tests."""

from tests.runtime.conftest import make_setup  # noqa: F401 (a fixture)
