"""Mutated PCD, PLY, ROS 1 bag and graph files through the project's loaders, in a child
process under an address-space limit (default 4 GB): every input must load or be refused
with the project's own error (``DataError``, ``GraphCheckError``, a refused model), never
crash, hang or allocate past the limit.

    python tools/fuzz_loaders.py --cases 10000 --json

Mutations reach every header field: each PCD header line's values (``COUNT``, ``SIZE``,
``WIDTH``, ``HEIGHT``, ``POINTS``, ``TYPE``, ``DATA``…) and the compressed-size words, each PLY
element count, property type and format, each ROS 1 record's length words and chunk sizes,
and bytes anywhere (flips, inserts, truncation). Cases are seeded (``--seed``): a crash
gives the kind and case number to replay with ``--kind K --first N --cases 1``. A child
that dies (a signal, the limit) is counted as a crash and the run goes on after it.
``--json`` ends with one JSON object: ``cases``, ``crashes`` (a list), ``refused``,
``loaded`` per kind, ``peak_rss_mb`` and ``limit_gb``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import struct
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
KINDS = ("pcd", "ply", "bag", "graph")
HOSTILE = [b"0", b"-1", b"1", b"7", b"65536", b"1000000000", b"2147483648", b"4294967295",
           b"99999999999999999999", b"x", b"nan", b"1e9", b""]


# ---- seeds: small valid files of each kind -------------------------------------------

def seeds(folder: Path) -> dict[str, list[bytes]]:
    from cells.io.bag_writer import write_cloud_bag
    from cells.io.pcd import write_pcd
    from cells.o3d import open3d as o3d
    from cells.types import PointCloud
    rng = np.random.default_rng(0)
    pts = rng.uniform(0.5, 2.0, (4, 5, 3)).astype(np.float32)
    pts[0, 0] = np.nan
    rgb = rng.integers(0, 255, (4, 5, 3)).astype(np.uint8)
    cloud = PointCloud(pts, rgb, None, rng.integers(0, 9, (4, 5)))
    out: dict[str, list[bytes]] = {k: [] for k in KINDS}
    for encoding in ("ascii", "binary", "binary_compressed"):
        out["pcd"].append(write_pcd(folder / f"s_{encoding}.pcd", cloud, encoding).read_bytes())
    box = o3d.geometry.TriangleMesh.create_box(0.05, 0.04, 0.03)
    for ascii_ in (True, False):
        path = folder / f"s_{ascii_}.ply"
        o3d.io.write_triangle_mesh(str(path), box, write_ascii=ascii_)
        out["ply"].append(path.read_bytes())
    out["bag"].append(write_cloud_bag(folder / "s.bag", [(pts, rgb), (pts, rgb)]).read_bytes())
    out["graph"] = [(ROOT / "graphs" / n).read_bytes() for n in
                    ("hello.yaml", "tabletop.yaml", "occlusion_repair.yaml")]
    return out


# ---- mutations -------------------------------------------------------------------------

def _header_end(raw: bytes, kind: str) -> int:
    mark = {"pcd": b"\nDATA", "ply": b"end_header"}.get(kind)
    if mark is None or raw.find(mark) < 0:
        return len(raw)
    return raw.index(b"\n", raw.find(mark) + 1) + 1 if b"\n" in raw[raw.find(mark) + 1:] \
        else len(raw)


def _mutate_header_value(raw: bytearray, end: int, rng: np.random.Generator) -> None:
    """Replace one value of one header line with a hostile token, or drop the line."""
    lines = bytes(raw[:end]).split(b"\n")
    i = int(rng.integers(len(lines)))
    words = lines[i].split(b" ")
    if rng.random() < 0.1:
        del lines[i]
    elif len(words) > 1:
        words[int(rng.integers(1, len(words)))] = HOSTILE[int(rng.integers(len(HOSTILE)))]
        lines[i] = b" ".join(words)
    raw[:end] = b"\n".join(lines)


def _record_words(raw: bytes) -> list[int]:
    """Offsets of the length words of a ROS 1 bag's top-level records (seed structure)."""
    at, words = 13, []
    while at + 4 <= len(raw):
        header_len = struct.unpack_from("<I", raw, at)[0]
        words.append(at)
        at += 4 + header_len
        if at + 4 > len(raw):
            break
        words.append(at)
        at += 4 + struct.unpack_from("<I", raw, at)[0]
    return words


def mutate(kind: str, seed: bytes, rng: np.random.Generator) -> bytes:
    raw = bytearray(seed)
    for _ in range(int(rng.integers(1, 5))):
        if not raw:
            break
        op = rng.choice(["header", "header", "header", "flip", "insert", "truncate", "word"])
        end = _header_end(bytes(raw), kind)
        if op == "header" and kind in ("pcd", "ply"):
            _mutate_header_value(raw, end, rng)
        elif op == "word" and kind == "pcd" and end + 8 <= len(raw):
            raw[end:end + 8] = struct.pack("II", *rng.integers(0, 2**32, 2, dtype=np.uint64))
        elif op in ("word", "header") and kind == "bag":
            words = _record_words(bytes(raw)) or [0]
            at = words[int(rng.integers(len(words)))]
            raw[at:at + 4] = struct.pack("<I", int(rng.choice(
                [0, 1, 2**31, 2**32 - 1, int(rng.integers(0, 2**32))])))
        elif op == "flip":
            raw[int(rng.integers(len(raw)))] = int(rng.integers(256))
        elif op == "insert":
            at = int(rng.integers(len(raw) + 1))
            token = (rng.choice([b":", b"-", b"\n", b"${", b"!!", b"&a", b"*a", b"[", b"->"])
                     if kind == "graph" else HOSTILE[int(rng.integers(len(HOSTILE)))])
            raw[at:at] = token
        else:
            del raw[int(rng.integers(len(raw) + 1)):]
    return bytes(raw)


# ---- loading ---------------------------------------------------------------------------

def load(kind: str, path: Path) -> str:
    """'loaded' or 'refused' (the project's own error); anything else raises."""
    from cells.errors import DataError
    from graphkit import EndOfStream, GraphCheckError
    try:
        if kind == "pcd":
            from cells.io.pcd import read_pcd
            read_pcd(path)
        elif kind == "ply":
            from cells.models.model import load_model_file
            load_model_file("fuzz", path, resolution=0.003)
        elif kind == "bag":
            from cells.sources.kinect import KinectSource
            cell = KinectSource(backend="rosbag", path=str(path))
            try:
                with contextlib.suppress(EndOfStream):
                    cell.start()
                    for _ in range(3):
                        cell.process()
            finally:
                cell.stop()
        else:
            from graphkit import load_graph
            load_graph(path, text=path.read_bytes().decode("utf-8", errors="replace"))
    except (DataError, GraphCheckError):
        return "refused"
    except ValueError as err:  # a model the database refuses: too few points, no extent
        if kind == "ply" and str(path) in str(err):
            return "refused"
        raise
    return "loaded"


def child(opts: argparse.Namespace) -> int:
    """Run the cases, appending ``case kind start`` before each and ``case kind outcome``
    after it to the progress file (so a crash leaves its case as the last start)."""
    with tempfile.TemporaryDirectory() as tmp, open(opts.progress, "a") as log:
        folder = Path(tmp)
        seeds_ = seeds(folder)
        kinds = [opts.kind] if opts.kind else list(KINDS)
        for case in range(opts.first, opts.first + opts.cases):
            kind = kinds[case % len(kinds)]
            rng = np.random.default_rng([opts.seed, case])
            seed = seeds_[kind][int(rng.integers(len(seeds_[kind])))]
            path = folder / f"case.{ {'graph': 'yaml'}.get(kind, kind) }"
            path.write_bytes(mutate(kind, seed, rng))
            log.write(f"{case} {kind} start\n")
            log.flush()
            try:
                outcome = load(kind, path)
            except Exception as err:  # noqa: BLE001 - a crash is what we look for
                outcome = "crash"
                print(json.dumps({"kind": kind, "case": case,
                                  "error": f"{type(err).__name__}: {str(err)[:200]}",
                                  "where": traceback.format_exc()[-400:]}), flush=True)
            log.write(f"{case} {kind} {outcome}\n")
            log.flush()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"peak_rss_mb": round(peak, 1)}))
    return 0


def _limit(gb: float):
    def apply() -> None:
        limit = int(gb * (1 << 30))
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    return apply


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", type=int, default=1000, help="mutated inputs in all")
    ap.add_argument("--first", type=int, default=0, help="number of the first case")
    ap.add_argument("--kind", choices=KINDS, help="only this kind (default: all in turn)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--limit-gb", type=float, default=4.0, help="address-space limit")
    ap.add_argument("--timeout", type=float, default=600, help="seconds per child")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--progress", help=argparse.SUPPRESS)
    opts = ap.parse_args(argv)
    if opts.child:
        return child(opts)
    start = time.perf_counter()
    crashes: list[dict] = []
    peak = 0.0
    first, end = opts.first, opts.first + opts.cases
    with tempfile.NamedTemporaryFile("w+", suffix=".progress") as progress:
        while first < end:
            cmd = [sys.executable, __file__, "--child", "--cases", str(end - first),
                   "--first", str(first), "--seed", str(opts.seed), "--progress",
                   progress.name] + (["--kind", opts.kind] if opts.kind else [])
            try:
                proc = subprocess.run(cmd, check=False, capture_output=True, text=True,
                                      errors="replace",
                                      preexec_fn=_limit(opts.limit_gb), timeout=opts.timeout,
                                      env={**os.environ, "PYTHONPATH": str(ROOT)})
                died, how, out = proc.returncode != 0, f"exit {proc.returncode}", proc.stdout
                detail = proc.stderr[-400:]
            except subprocess.TimeoutExpired as err:
                died, how, detail = True, "timeout", f"no answer in {opts.timeout} s"
                out = err.stdout.decode(errors="replace") if err.stdout else ""
            for line in out.splitlines():
                if line.startswith("{"):
                    record = json.loads(line)
                    if "case" in record:
                        crashes.append(record)
                    else:
                        peak = max(peak, record["peak_rss_mb"])
            log = [line.split() for line in Path(progress.name).read_text().splitlines()]
            if not died:
                break
            last = log[-1] if log else None
            case = int(last[0]) if last and last[2] == "start" else first
            kind = last[1] if last else "?"
            crashes.append({"kind": kind, "case": case,
                            "error": f"the loader process died ({how})", "where": detail})
            with open(progress.name, "a") as f:
                f.write(f"{case} {kind} crash\n")
            first = case + 1
        counts = {k: {"loaded": 0, "refused": 0, "crash": 0} for k in KINDS}
        for case, kind, outcome in (line.split() for line in
                                    Path(progress.name).read_text().splitlines()):
            if outcome != "start":
                counts[kind][outcome] += 1
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    peak = max(peak, children)
    refused = sum(c["refused"] for c in counts.values())
    for kind in KINDS:
        print(f"{kind}: {counts[kind]['loaded']} loaded, {counts[kind]['refused']} refused")
    for c in crashes:
        print(f"CRASH {c.get('kind', '?')} case {c['case']}: {c['error']}")
    print(f"{opts.cases} cases, {len(crashes)} crashes, peak RSS {peak:.0f} MB under "
          f"{opts.limit_gb:g} GB of address space, {time.perf_counter() - start:.0f} s")
    if opts.json:
        print(json.dumps({"cases": opts.cases, "crashes": crashes, "refused": refused,
                          "loaded": {k: c["loaded"] for k, c in counts.items()},
                          "peak_rss_mb": round(peak, 1), "limit_gb": opts.limit_gb}))
    return 1 if crashes else 0


if __name__ == "__main__":
    sys.exit(main())
