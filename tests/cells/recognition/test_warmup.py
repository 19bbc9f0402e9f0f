"""The kernel warm-up compiles what a run calls: after a module's ``warm_up()``, a run of
the PPF stages adds no second signature to any of its kernels (it would compile anew)."""

import numpy as np

from cells.recognition import batch, grid_icp, ppf, verify
from cells.recognition.warmup import KernelWarmup, cached


def test_a_run_calls_the_kernels_with_the_signatures_warm_up_compiles(tmp_path):
    from graphkit import RunContext, load_graph
    from graphkit.schedulers import SequentialScheduler
    from tests.conftest import REPO
    kernels = batch.KERNELS + grid_icp.KERNELS + verify.KERNELS + ppf.KERNELS
    ppf.warm_up()
    batch.warm_up()
    grid_icp.warm_up()
    verify.warm_up()
    before = {k.py_func.__name__: list(k.signatures) for k in kernels}
    assert all(before.values())  # each warm-up compiled its kernels (other tests may add
    # signatures of their own to this process's kernels)
    graph = load_graph(REPO / "graphs" / "bin_picking_ppf.yaml",
                       overrides=["kinect.scenes=1", "poses/accept.method=score"])
    SequentialScheduler().run(graph, context=RunContext(tmp_path, graph.name))
    after = {k.py_func.__name__: list(k.signatures) for k in kernels}
    assert after == before


def test_cached_kernels_start_no_helper():
    grid_icp.warm_up()  # compiled here, so in the cache
    assert cached(grid_icp.KERNELS)
    warmup = KernelWarmup(("cells.recognition.grid_icp",))
    assert not warmup.running
    warmup.wait()  # nothing to wait for
    assert np.isfinite(grid_icp.icp_stages(np.eye(3), np.eye(3), np.eye(3), np.eye(4),
                                           (0.01,), 1)).all()


def test_the_helper_takes_the_module_needed_last_and_a_waiting_cell_compiles_the_first(
        tmp_path, monkeypatch):
    import os
    import time

    from cells.recognition import warmup
    slow, other = tmp_path / "slow", tmp_path / "other"
    monkeypatch.setenv("WARMUP_PROBE", str(slow))
    monkeypatch.setenv("WARMUP_PROBE_DELAY", "1.0")
    monkeypatch.setenv("WARMUP_PROBE_OTHER", str(other))
    first = KernelWarmup(("tests.cells.recognition.warmup_probe_other",))  # needed first
    second = KernelWarmup(("tests.cells.recognition.warmup_probe",))  # needed later
    assert first.running and second.running
    helper = warmup._helper
    deadline = time.monotonic() + 30
    while "tests.cells.recognition.warmup_probe" not in helper.taken:  # the last asked
        assert time.monotonic() < deadline
        time.sleep(0.01)
    first.wait()  # not begun by the helper: compiled here, at once
    assert other.read_text().split() == [str(os.getpid())]
    second.wait()  # compiled by the helper, in another process
    assert slow.read_text().split() not in ([], [str(os.getpid())])
    first.stop()
    assert helper.process.poll() is None  # the second cell still uses it
    second.stop()
    assert helper.process.poll() is not None and warmup._helper is None


def test_a_cell_stopped_early_ends_the_helper(tmp_path, monkeypatch):
    from cells.recognition import warmup
    monkeypatch.setenv("WARMUP_PROBE", str(tmp_path / "slow"))
    monkeypatch.setenv("WARMUP_PROBE_DELAY", "30")
    cell = KernelWarmup(("tests.cells.recognition.warmup_probe",))
    helper = warmup._helper
    cell.stop()  # before the helper is done: killed, not waited for
    assert helper.process.poll() is not None and warmup._helper is None
    assert not (tmp_path / "slow").exists()
