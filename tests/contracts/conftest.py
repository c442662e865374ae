import pytest

from tests.contracts.hops import RECORDINGS


def pytest_collection_modifyitems(config, items):
    if not (RECORDINGS / "manifest.json").exists():
        skip = pytest.mark.skip(reason="no recordings yet: python -m tests.contracts.record")
        for item in items:
            if "tests/contracts" in str(item.fspath):
                item.add_marker(skip)
