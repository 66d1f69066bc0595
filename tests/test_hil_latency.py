"""The HIL latency benchmark's code and the runner's garbage-collector handling (issue 18), never
timings: percentiles on known arrays, the counter unwrapping of the latencies, the frozen heap
handed back after a run, and the young collections run after a sample."""

from __future__ import annotations

import gc
import math
import sys
from pathlib import Path

import can
import numpy as np
import pytest
from hilkit import RunnerThread, sample_frames, wait_for

from rssbench.hil import runner as runner_mod
from rssbench.hil.runner import collect_young, frozen_heap

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import bench_hil


def test_latency_stats_are_numpys_linear_percentiles_and_the_max():
    lat = np.arange(1.0, 1001.0)  # 1 .. 1000: rank q (n - 1), linear between the order statistics
    s = bench_hil.latency_stats(np.random.default_rng(1).permutation(lat))
    assert s["p50"] == pytest.approx(500.5)
    assert s["p99"] == pytest.approx(990.01)  # rank 989.01: 990 + 0.01 (991 - 990)
    assert s["p999"] == pytest.approx(999.001)  # rank 998.001
    assert s["max"] == 1000.0
    one = bench_hil.latency_stats([0.25])
    assert one == {"p50": 0.25, "p99": 0.25, "p999": 0.25, "max": 0.25}
    assert all(math.isnan(v) for v in bench_hil.latency_stats([]).values())


def test_latencies_unwrap_the_8_bit_counter_and_count_samples_1_to_n():
    n = 600  # more than two counter cycles
    tool = bench_hil._Remote({k: 10.0 + k for k in range(n)}, [(k % 256, 10.5 + k) for k in range(n + 5)])
    lat = bench_hil.latencies(tool, n)
    assert lat.shape == (n - 1,)  # not sample 0 (it waits for the next by design), nor those past n
    np.testing.assert_allclose(lat, 0.5)


def test_bare_loop_reports_one_lateness_per_period():
    late = bench_hil.bare_loop(1000.0, 0.01)
    assert late.shape == (10,) and (late >= 0.0).all()


@pytest.fixture
def no_freeze():
    """These tests start from an unfrozen heap (no run of another test still holding one)."""
    if gc.get_freeze_count() != 0:
        pytest.skip("a frozen heap is held in this process")


def test_frozen_heap_is_handed_back_by_the_last_of_nested_blocks(no_freeze):
    with frozen_heap():
        n = gc.get_freeze_count()
        assert n > 0
        with frozen_heap():  # a second runner in the same process: nothing more frozen
            assert gc.get_freeze_count() == n
        assert gc.get_freeze_count() == n
    assert gc.get_freeze_count() == 0


def test_frozen_heap_leaves_a_freeze_made_by_someone_else(no_freeze):
    gc.freeze()
    try:
        with frozen_heap():
            pass
        assert gc.get_freeze_count() > 0
    finally:
        gc.unfreeze()


def _collections(action) -> list[int]:
    """The generations collected while ``action`` runs."""
    seen: list[int] = []

    def cb(phase, info):
        if phase == "start":
            seen.append(info["generation"])

    gc.callbacks.append(cb)
    try:
        action()
    finally:
        gc.callbacks.remove(cb)
    return seen


def test_collect_young_runs_the_collection_due_soon_and_only_then():
    t0 = gc.get_threshold()[0]
    gc.collect()
    assert _collections(collect_young) == []  # count far below the threshold
    keep = [[] for _ in range(int(runner_mod.GC_EARLY_SHARE * t0) + 10)]  # below t0: no automatic one
    assert _collections(collect_young) == [0]
    assert gc.get_count()[0] < 10
    gc.disable()
    try:
        keep += [[] for _ in range(int(runner_mod.GC_EARLY_SHARE * t0) + 10)]
        assert _collections(collect_young) == []  # a disabled collector is left alone
    finally:
        gc.enable()
    del keep


def _frozen(obj) -> bool:
    """Whether ``obj`` is in the permanent generation (:func:`gc.get_objects` lists the others)."""
    return not any(o is obj for o in gc.get_objects())


def _young_rounds(rounds: int, share: int, keep: list) -> list[tuple[list[int], bool]]:
    """``rounds`` of: keep ``share`` new lists, :func:`collect_young`; per round the generations
    collected and whether the round's last new list was frozen by it.

    Asked of the list itself, not read from :func:`gc.get_freeze_count`: a frozen object that
    another thread of the process frees meanwhile lowers the count (seen in CI under load)."""
    out = []
    for _ in range(rounds):
        keep += [[] for _ in range(share)]
        gens = _collections(collect_young)
        out.append((gens, _frozen(keep[-1])))
    return out


def test_collect_young_takes_generation_1_where_the_collector_would():
    t0, t1, _ = gc.get_threshold()
    gc.collect()
    keep: list = []
    rounds = _young_rounds(3 * t1 + 3, int(runner_mod.GC_EARLY_SHARE * t0) + 10, keep)
    gens = [g for r, _ in rounds for g in r]
    assert set(gens) == {0, 1} and gens.count(1) >= 2
    assert gens[: t1 + 1] == [0] * t1 + [1]  # one in threshold1: after t1 of generation 0
    assert gens[t1 + 1 : 2 * t1 + 2] == [0] * t1 + [1]
    del keep


def test_inside_a_frozen_heap_the_survivors_of_a_generation_1_collection_are_frozen_too(no_freeze):
    t0, t1, _ = gc.get_threshold()
    share = int(runner_mod.GC_EARLY_SHARE * t0) + 10
    keep: list = []
    with frozen_heap():
        rounds = _young_rounds(3 * t1, share, keep)
    assert any(g == [1] for g, _ in rounds)
    for gens, frozen in rounds:
        assert frozen == (gens == [1]), (gens, frozen)  # generation 1's survivors only
    assert gc.get_freeze_count() == 0 and not _frozen(keep[-1])
    rounds = _young_rounds(3 * t1, share, keep)  # outside a frozen heap: nothing frozen
    assert any(g == [1] for g, _ in rounds) and not any(frozen for _, frozen in rounds)
    del keep


def test_a_run_freezes_the_heap_while_it_runs_and_hands_it_back(no_freeze):
    frozen_during: list[int] = []
    rt = RunnerThread("rssbench-test-latency", None)
    rt.runner.observers.append(lambda f, e, s: frozen_during.append(gc.get_freeze_count()))
    tool = can.Bus(interface="virtual", channel="rssbench-test-latency")
    try:
        for k in range(3):
            for m in sample_frames(rt.codec, k, 0.01):
                tool.send(m)
        assert wait_for(lambda: rt.runner.status.samples >= 2)
    finally:
        rt.stop()
        tool.shutdown()
    assert frozen_during and min(frozen_during) > 0
    assert gc.get_freeze_count() == 0
