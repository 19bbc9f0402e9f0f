"""What running live on ROS 2 costs beyond the graph's own work, and whether a long run
holds its memory: graphs/ros2_tabletop.yaml against an in-process camera and robot, over
Zenoh on localhost (rmw_zenoh's wire format, no router).

* ``overhead_ms`` — median over frames of the end-to-end latency of a 640×480 cloud (from
  its publish, the attachment's source timestamp taken before the camera's put, to the
  robot receiving the frame's detections) minus the graph's processing of that frame (from
  the source taking the message off its queue to the detections' put): what Zenoh, the
  subscription and the scheduling add. Frames go one at a time, so none waits in a
  queue. Default: the ten mOSD scenes, 3 rounds, the
  first a warm-up.
* ``floor_ms`` — the same trips with a bare participant in the graph's place (it reads
  the cloud's payload and answers at once): what Zenoh and Python cost on this machine,
  measured in the same run; ``overhead_over_floor`` is the ratio. ``camera_put_ms``: how
  long the camera's put of the cloud blocks (the source timestamp is taken before it, as
  rmw_zenoh takes it; the graph may start on the frame before the put returns).
* the soak: the camera publishes at ``--rate`` Hz for ``--duration`` s (default 30 Hz, 300
  s) to the graph in a child process (``graphkit run --live``); ``drop_rate`` is the share
  of frames the graph dropped oldest-first, ``rss_growth`` its resident memory growth from
  the end of the first minute (``--warmup``) to the end.

``--json`` prints one JSON object last.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from data_paths import real_data

from cells.io.pcd import read_pcd
from cells.ros import messages, wire
from cells.ros.node import NodeSettings, Subscription, acquire, release
from cells.ros.player import CameraPlayer
from graphkit import RunContext, load_graph
from graphkit.schedulers import SequentialScheduler

ROOT = Path(__file__).resolve().parents[1]
GRAPH = ROOT / "graphs" / "ros2_tabletop.yaml"
PUBLISHERS = ("tabletop/kinect", "labels", "detections", "markers")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def connect_overrides(endpoint: str) -> list[str]:
    return [f"{c}.ros2.connect={json.dumps([endpoint])}" for c in PUBLISHERS] + [
        f"{c}.ros2.listen=[]" for c in PUBLISHERS]


class FrameWork:
    """An observer: per frame, the graph's processing of it up to its result, on the wall
    clock: from the source taking the message off its queue to the detections being
    sent (``PublishDetections``' attachment stamp)."""

    def __init__(self) -> None:
        self.frames: dict[int, int] = {}
        self._got: dict[int, int] = {}

    def wrap(self, step) -> None:
        process, cell = step.process, step.cell

        def timed(**kwargs):
            try:
                return process(**kwargs)
            finally:
                frame = cell.context.frame
                backend = getattr(cell, "_backend", None)
                if backend is not None and hasattr(backend, "got_ns"):
                    self._got[frame] = backend.got_ns
                elif type(cell).name == "PublishDetections" and frame in self._got:
                    self.frames[frame] = cell.publisher.last_sent_ns - self._got[frame]

        step.process = timed


def peer(endpoint: str, files: list[Path], n: int) -> None:
    """The robot's side, in its own process: a camera that sends a frame, waits for its
    detections, then sends the next; prints the end-to-end latencies (ns) as JSON."""
    camera = NodeSettings("kinect", "/", 0, (), (endpoint,))
    clouds = [read_pcd(f) for f in files]
    cam = CameraPlayer(camera, block=True)  # frames go one at a time: none lost
    robot = acquire(camera)
    results = Subscription(robot, "/graphkit/detections", messages.DETECTIONS,
                           wire.RESULT_QOS, 10)
    e2e, puts = [], []
    try:
        if not cam.pubs["cloud"].wait_for_subscribers(60):
            raise SystemExit("the graph did not subscribe within 60 s")
        time.sleep(0.5)  # the detections subscription matches too
        for i in range(n):
            cam.publish(clouds[i % len(clouds)])
            put_done = time.time_ns()
            t0 = cam.pubs["cloud"].last_sent_ns  # the attachment's source timestamp
            got = results.buffer.get(60)
            if got is None:
                raise SystemExit(f"no detections for frame {i} within 60 s")
            e2e.append(got.arrived_ns - t0)
            puts.append(put_done - t0)
    finally:
        results.close()
        release(robot)
        cam.close()
    print(json.dumps({"e2e_ns": e2e, "put_ns": puts}))


def _peer(endpoint: str, files: list[Path], n: int) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, __file__, "--peer", endpoint, "--frames",
                             str(n), *map(str, files)], stdout=subprocess.PIPE, text=True)


def _latencies(child: subprocess.Popen) -> tuple[list[int], list[int]]:
    """The peer's end-to-end latencies and its own put times (ns), per frame."""
    stdout, _ = child.communicate(timeout=180)
    if child.returncode != 0:
        raise SystemExit(f"the peer failed ({child.returncode})")
    data = json.loads(stdout.strip().splitlines()[-1])
    return data["e2e_ns"], data["put_ns"]


def echo(endpoint: str, n: int) -> dict[int, int]:
    """The floor: a bare participant (no graph) that reads each cloud's payload and
    answers with an empty Detection3DArray; per frame, its own work (got → put), ns."""
    node = acquire(NodeSettings("graphkit", "/", 0, (endpoint,), ()))
    sub = Subscription(node, "/camera/depth/points", messages.CLOUD, wire.SENSOR_QOS, 1)
    from cells.ros.node import Publisher
    pub = Publisher(node, "/graphkit/detections", messages.DETECTIONS, wire.RESULT_QOS)
    answer = messages.serialize(messages.new(messages.DETECTIONS, header=messages.header(
        0, "camera"), detections=[]), messages.DETECTIONS)
    work = {}
    try:
        for i in range(n):
            item = None
            while item is None:
                item = sub.buffer.get(1.0)
            got = time.time_ns()
            _ = item.payload  # read, as the source reads it
            pub.publish_cdr(answer)
            work[i] = pub.last_sent_ns - got
    finally:
        pub.close()
        sub.close()
        release(node)
    return work


def _summary(trips: tuple[list[int], list[int]], work: dict[int, int], warm: int) -> dict:
    e2e, puts = trips
    over = [(e2e[i] - work[i]) * 1e-6 for i in range(warm, len(e2e))]
    return {"median": statistics.median(over),
            "put": statistics.median(puts[warm:]) * 1e-6,
            "p95": statistics.quantiles(over, n=20)[18] if len(over) > 1 else over[0],
            "e2e": statistics.median(e2e[warm:]) * 1e-6,
            "work": statistics.median(work[i] for i in range(warm, len(e2e))) * 1e-6,
            "frames": len(over)}


def overhead(files: list[Path], rounds: int) -> dict:
    """The graph in this process; the camera and the robot in a child (``--peer``), so
    neither shares the graph's interpreter. Then the same trips with a bare participant
    in the graph's place: the floor that Zenoh and Python set on this machine."""
    n = len(files) * rounds
    warm = len(files) if rounds > 1 else 0
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    child = _peer(endpoint, files, n)
    graph = load_graph(GRAPH, overrides=connect_overrides(endpoint) + [
        "tabletop/kinect.timeout=60"])
    work = FrameWork()
    with tempfile.TemporaryDirectory() as out:
        context = RunContext(out, graph.name)
        context.live = True
        SequentialScheduler(observers=[work]).run(graph, frames=n, context=context)
    g = _summary(_latencies(child), work.frames, warm)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    child = _peer(endpoint, files, n)
    echo_work = echo(endpoint, n)
    f = _summary(_latencies(child), echo_work, warm)
    return {"overhead_ms": g["median"], "overhead_p95_ms": g["p95"],
            "e2e_median_ms": g["e2e"], "graph_median_ms": g["work"], "frames": g["frames"],
            "camera_put_ms": g["put"],
            "floor_ms": f["median"], "floor_p95_ms": f["p95"],
            "overhead_over_floor": g["median"] / f["median"] if f["median"] else None}


def rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def soak(files: list[Path], rate: float, duration: float, warmup: float) -> dict:
    """The graph in a child process, fed at ``rate`` Hz for ``duration`` s."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    camera = NodeSettings("kinect", "/", 0, (), (endpoint,))
    cam = CameraPlayer(camera)
    # serialized once; each send patches the header stamp (bytes 4..12), so the camera
    # keeps up with the rate
    frames = [bytearray(messages.serialize(messages.cloud_message(
        read_pcd(f), 0, "camera_depth_optical_frame"), messages.CLOUD)) for f in files]
    robot = acquire(camera)
    results = Subscription(robot, "/graphkit/detections", messages.DETECTIONS,
                           wire.RESULT_QOS, 10)
    with tempfile.TemporaryDirectory() as out:
        stats = Path(out) / "stats.json"
        cmd = [sys.executable, "-m", "graphkit.cli", "run", str(GRAPH), "--live", "-q",
               "--out", out, "--stats", str(stats),
               *[arg for o in connect_overrides(endpoint) for arg in ("--set", o)],
               "--set", "tabletop/kinect.timeout=10"]
        child = subprocess.Popen(cmd, cwd=ROOT, stderr=subprocess.PIPE, text=True)
        try:
            if not cam.pubs["cloud"].wait_for_subscribers(60):
                raise SystemExit("the graph did not subscribe within 60 s")
            period, sent = 1.0 / rate, 0
            t0 = time.monotonic()
            rss_start = rss_peak = 0
            while time.monotonic() - t0 < duration:
                due = t0 + sent * period
                if due > time.monotonic():
                    time.sleep(due - time.monotonic())
                data = frames[sent % len(frames)]
                now = time.time_ns()
                data[4:8] = (now // 10**9).to_bytes(4, "little", signed=True)
                data[8:12] = (now % 10**9).to_bytes(4, "little")
                cam.pubs["cloud"].publish_cdr(bytes(data))
                sent += 1
                if sent % int(rate) == 0:
                    rss = rss_kb(child.pid)
                    rss_peak = max(rss_peak, rss)
                    if not rss_start and time.monotonic() - t0 >= warmup:
                        rss_start = rss
            rss_end = rss_kb(child.pid)
            while results.buffer.get(0.01) is not None:
                pass
            received = results.buffer.received
            child.wait(120)  # its source ends 10 s after the last frame
        finally:
            if child.poll() is None:
                child.kill()
            results.close()
            release(robot)
            cam.close()
        if child.returncode != 0:
            raise SystemExit(f"the graph failed ({child.returncode}): "
                             f"{child.stderr.read()[-2000:]}")
        live = json.loads(stats.read_text())["live"]
    return {"sent": sent, "graph_received": live["received"],
            "processed": received, "dropped": live["dropped"],
            "drop_rate": live["dropped"] / sent if sent else 0.0,
            "latency_median_ms": live["latency_median_ms"],
            "rss_start_mb": rss_start / 1024, "rss_end_mb": rss_end / 1024,
            "rss_peak_mb": rss_peak / 1024,
            "rss_growth": (rss_end - rss_start) / rss_start if rss_start else None}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3, help="rounds over the scenes "
                    "for the overhead (the first is a warm-up)")
    ap.add_argument("--rate", type=float, default=30.0, help="soak input rate, Hz")
    ap.add_argument("--duration", type=float, default=300.0, help="soak length, s "
                    "(0: no soak)")
    ap.add_argument("--warmup", type=float, default=60.0, help="soak seconds before the "
                    "first RSS sample")
    ap.add_argument("--json", action="store_true", help="print one JSON object last")
    ap.add_argument("--peer", metavar="ENDPOINT", help=argparse.SUPPRESS)
    ap.add_argument("--frames", type=int, help=argparse.SUPPRESS)
    ap.add_argument("files", nargs="*", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.peer:
        peer(args.peer, [Path(f) for f in args.files], args.frames)
        return 0
    files = sorted(real_data("mosd").glob("*.pcd"))
    if not files:
        print("bench_ros2: no mOSD PCD files found", file=sys.stderr)
        return 2
    report = {"scenes": len(files), **overhead(files, args.rounds)}
    print(f"overhead: median {report['overhead_ms']:.2f} ms (p95 "
          f"{report['overhead_p95_ms']:.2f}) = end to end {report['e2e_median_ms']:.1f} ms "
          f"- graph {report['graph_median_ms']:.1f} ms, over {report['frames']} frames; "
          f"floor (a bare participant in the graph's place) {report['floor_ms']:.2f} ms; "
          f"the camera's put {report['camera_put_ms']:.2f} ms",
          file=sys.stderr)
    if args.duration > 0:
        s = soak(files, args.rate, args.duration, min(args.warmup, args.duration / 2))
        report["soak"] = s
        print(f"soak: {s['sent']} frames at {args.rate:g} Hz in {args.duration:g} s; "
              f"{s['dropped']} dropped ({100 * s['drop_rate']:.1f} %); latency median "
              f"{s['latency_median_ms']:.0f} ms; RSS {s['rss_start_mb']:.0f} → "
              f"{s['rss_end_mb']:.0f} MB ({100 * (s['rss_growth'] or 0):+.1f} %)",
              file=sys.stderr)
    if args.json:
        print(json.dumps(report))
    return 0


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
