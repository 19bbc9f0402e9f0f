"""Killing a run mid-write leaves no partial output file: each output is complete or absent
(a hidden ``.name.*.tmp`` may remain from the write that was cut)."""

import signal
import subprocess
import sys
import time

from cells.io.pcd import read_pcd
from tests.conftest import REPO


def test_sigkill_during_writes_leaves_only_complete_files(tmp_path):
    out = tmp_path / "out"
    cut_writes = 0
    for attempt, delay in enumerate((0.3, 0.6, 0.9)):
        proc = subprocess.Popen(
            [sys.executable, "-m", "graphkit.cli", "run", str(REPO / "graphs" / "capture.yaml"),
             "-q", "--out", str(out), "--arg", "scenes=50", "--set",
             "write.encoding=ascii", "--set", f"write.prefix=try{attempt}/frame_"],
            cwd=REPO, stderr=subprocess.PIPE)
        folder = out / f"try{attempt}"
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (folder.exists() and any(
                p.suffix == ".pcd" for p in folder.iterdir())):
            time.sleep(0.02)
        time.sleep(delay)  # ASCII files are slow to write: land inside one
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        finished = [p for p in folder.iterdir() if not p.name.startswith(".")]
        cut_writes += any(p.name.endswith(".tmp") for p in folder.iterdir())
        assert finished, "nothing was written before the kill"
        for path in finished:
            cloud = read_pcd(path)  # raises on a partial file
            assert cloud.shape == (480, 640)
        if cut_writes:
            break  # a kill landed inside a write and left only complete files
    assert cut_writes, "no kill landed inside a write; the test proved nothing"
