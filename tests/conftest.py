"""Test-session hooks: the SocketCAN VM boots in the background while the other tests run."""

from __future__ import annotations

import pytest


def pytest_collection_modifyitems(session: pytest.Session, config: pytest.Config, items: list) -> None:
    if any(item.nodeid.startswith("tests/test_hil_socketcan.py") for item in items):
        import test_hil_socketcan

        config._rssbench_vm = test_hil_socketcan.start_background()


def pytest_unconfigure(config: pytest.Config) -> None:
    run = getattr(config, "_rssbench_vm", None)
    if run is not None:
        run.kill()
