"""Threads inside a cell (cells/parallel.py): the order of the items is kept."""

import threading

from cells.parallel import thread_count, thread_map


def test_thread_count_takes_the_request_then_the_omp_budget(monkeypatch):
    assert thread_count(3) == 3
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert thread_count(0) == 1
    monkeypatch.setenv("OMP_NUM_THREADS", "junk")
    assert thread_count(0) >= 1
    monkeypatch.delenv("OMP_NUM_THREADS")
    assert thread_count(0) >= 1


def test_thread_map_keeps_the_order_and_uses_threads():
    seen = set()

    def square(x):
        seen.add(threading.get_ident())
        return x * x
    assert thread_map(square, list(range(50)), 4) == [x * x for x in range(50)]
    assert thread_map(square, [], 4) == []
    seen.clear()
    assert thread_map(square, [1, 2, 3], 1) == [1, 4, 9]
    assert seen == {threading.get_ident()}  # one thread: this one
