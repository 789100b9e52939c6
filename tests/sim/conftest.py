"""Fixtures of the simulator tests (helpers live in sim_helpers.py: conftest names clash across packages)."""

from sim_helpers import kitchen_task  # noqa: F401 - re-exported as a fixture
