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


@pytest.fixture
def saved(monkeypatch):
    """The figures saved while the test runs, kept open to be inspected."""
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure

    figures: list = []
    real_savefig, real_close = Figure.savefig, plt.close

    def savefig(self, *args, **kwargs):
        figures.append(self)
        return real_savefig(self, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", savefig)
    monkeypatch.setattr(plt, "close", lambda *args, **kwargs: None)
    yield figures
    for fig in figures:
        real_close(fig)
