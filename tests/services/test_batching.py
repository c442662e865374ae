"""shared.batching.Batcher: concurrent calls share batches, within max_size and key, dropping expired work."""

from __future__ import annotations

import threading

import pytest

from shared import deadlines
from shared.batching import Alone, Batcher


class Recorder:
    """A batch function that records its batches and answers item * 10 (or raises for 'boom')."""

    def __init__(self):
        self.batches: list[list] = []

    def __call__(self, items: list) -> list:
        self.batches.append(list(items))
        if "boom" in items:
            raise RuntimeError("backend failed")
        return [item * 10 for item in items]


def submit_all(batcher: Batcher, items: list, budget_ms: float | None = None) -> dict:
    """Submit every item from its own thread -> item -> its result or exception."""
    results: dict = {}

    def one(item):
        tokens = deadlines.start(budget_ms) if budget_ms is not None else None
        try:
            results[item] = batcher.submit(item)
        except BaseException as exc:  # noqa: BLE001 - the test looks at it
            results[item] = exc
        finally:
            if tokens:
                deadlines.reset(tokens)

    threads = [threading.Thread(target=one, args=(item,)) for item in items]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=30)
    assert not any(t.is_alive() for t in threads), "a submit never returned"
    return results


def test_concurrent_calls_share_one_batch():
    run = Recorder()
    batcher = Batcher(run, max_size=3, max_wait_ms=30_000)  # closes when full, long before the wait
    assert submit_all(batcher, [1, 2, 3]) == {1: 10, 2: 20, 3: 30}
    assert len(run.batches) == 1 and sorted(run.batches[0]) == [1, 2, 3]


def test_an_item_that_must_run_alone_does_not_wait_for_company():
    """A key of Alone (the world model's one-plan safety check, depth's one observation) can share its batch with
    nobody, so the worker runs it at once: were it held for max_wait_ms (10 minutes here), submit_all's 30 s join
    would fail."""
    run = Recorder()
    batcher = Batcher(run, max_size=8, max_wait_ms=600_000, key=lambda item: Alone(item) if item < 0 else "shared")
    assert submit_all(batcher, [-1]) == {-1: -10}
    assert submit_all(batcher, [-2, -3]) == {-2: -20, -3: -30}
    assert sorted(map(sorted, run.batches)) == [[-3], [-2], [-1]]


def test_a_lone_call_runs_after_the_wait():
    run = Recorder()
    assert Batcher(run, max_size=8, max_wait_ms=1).submit(4) == 40
    assert run.batches == [[4]]


def test_batches_respect_max_size_and_keys():
    run = Recorder()
    batcher = Batcher(run, max_size=4, max_wait_ms=50, size=lambda item: item % 10, key=lambda item: item // 10)
    items = [2, 3, 12, 2, 11, 5]  # sizes 2, 3, 2, 2, 1, 5; keys 0 and 1; 5 is larger than max_size
    assert submit_all(batcher, items) == {i: i * 10 for i in items}
    assert sorted(i for batch in run.batches for i in batch) == sorted(items)
    for batch in run.batches:
        assert len({i // 10 for i in batch}) == 1, f"keys mixed in {batch}"
        assert len(batch) == 1 or sum(i % 10 for i in batch) <= 4, f"{batch} is over max_size"
    assert [5] in run.batches, "an item larger than max_size runs alone"


def test_work_whose_deadline_passed_is_dropped_from_its_batch():
    run = Recorder()
    batcher = Batcher(run, max_size=8, max_wait_ms=1)
    result = submit_all(batcher, [7], budget_ms=0)[7]
    assert isinstance(result, deadlines.DeadlinePassed)
    assert run.batches == [], "expired work never reaches the backend"
    assert batcher.submit(8) == 80, "the batcher goes on serving"


def test_a_failing_batch_fails_every_caller_of_it():
    run = Recorder()
    batcher = Batcher(run, max_size=2, max_wait_ms=30_000)
    results = submit_all(batcher, [1, "boom"])
    assert all(isinstance(r, RuntimeError) for r in results.values()), results
    assert submit_all(batcher, [3, 4]) == {3: 30, 4: 40}, "the batcher goes on serving"


def test_bad_limits_are_refused():
    with pytest.raises(ValueError, match="max_size"):
        Batcher(Recorder(), max_size=0, max_wait_ms=1)
    with pytest.raises(ValueError, match="max_wait_ms"):
        Batcher(Recorder(), max_size=1, max_wait_ms=-1)


def test_the_wait_for_company_defaults_to_none_on_the_cpu_and_2_ms_on_a_card():
    from shared.batching import GPU_MAX_WAIT_MS, default_max_wait_ms
    from shared.settings import Settings
    from services.depth.serving import depth_batcher
    from services.world_model.serving import rollout_batcher

    assert default_max_wait_ms(None, "cpu") == 0.0
    assert default_max_wait_ms(None, "cuda:1") == GPU_MAX_WAIT_MS == 2.0
    assert default_max_wait_ms(5.0, "cpu") == 5.0 and default_max_wait_ms(0.0, "cuda") == 0.0
    assert rollout_batcher(Settings()).max_wait_s == 0.0 and depth_batcher(Settings()).max_wait_s == 0.0
    card = Settings(torch_device="cuda")
    assert rollout_batcher(card).max_wait_s == depth_batcher(card).max_wait_s == GPU_MAX_WAIT_MS / 1e3
    assert rollout_batcher(Settings(world_model_max_wait_ms=3)).max_wait_s == 0.003
