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
    assert all(len(s) == 1 for s in before.values())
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
