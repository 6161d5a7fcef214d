"""The test-only model kinds' fixture, for every test here."""

from tests.models.toy_kinds import toy_kinds  # noqa: F401 (a fixture, found by name)
