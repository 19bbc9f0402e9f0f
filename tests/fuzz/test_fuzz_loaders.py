"""Fuzzing: random and mutated inputs give the project's own clear errors, never a crash.

Bounded here (CI); ``GRAPHKIT_FUZZ_EXAMPLES=N`` runs them at length.
"""

import os
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cells.errors import DataError
from cells.io.pcd import PcdError, read_pcd, write_pcd
from cells.types import PointCloud
from graphkit import GraphCheckError, load_graph
from tests.conftest import GRAPHS, REPO

EXAMPLES = int(os.environ.get("GRAPHKIT_FUZZ_EXAMPLES", "150"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None,
                suppress_health_check=[HealthCheck.too_slow,
                                       HealthCheck.function_scoped_fixture])

SEEDS = [p.read_text() for p in sorted(GRAPHS.glob("*.yaml"))] + [
    (REPO / "graphs" / n).read_text() for n in ("hello.yaml", "tabletop.yaml")]

scalars = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=True),
                    st.text(max_size=20))
documents = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=12), inner, max_size=4)),
    max_leaves=20)


def _load_text(tmp_path, text):
    path = tmp_path / "fuzz.yaml"
    try:
        load_graph(path, text=text)
    except GraphCheckError as err:
        assert err.problems and all(str(p) for p in err.problems)


@FUZZ
@given(documents)
def test_random_documents_load_or_give_located_problems(tmp_path_factory, doc):
    import yaml
    _load_text(tmp_path_factory.mktemp("g"), yaml.safe_dump(doc))


@FUZZ
@given(st.sampled_from(SEEDS), st.data())
def test_mutated_graph_files(tmp_path_factory, seed, data):
    raw = bytearray(seed.encode())
    for _ in range(data.draw(st.integers(1, 8))):
        op = data.draw(st.sampled_from(["flip", "insert", "delete", "truncate"]))
        i = data.draw(st.integers(0, max(len(raw) - 1, 0)))
        if op == "flip" and raw:
            raw[i] = data.draw(st.integers(0, 255))
        elif op == "insert":
            raw[i:i] = data.draw(st.sampled_from([b":", b"-", b"\n", b"  ", b"${", b"!!",
                                                  b"&a", b"*a", b"[", b"{", b"->", b"\t"]))
        elif op == "delete" and raw:
            del raw[i:i + data.draw(st.integers(1, 10))]
        else:
            del raw[i:]
    _load_text(tmp_path_factory.mktemp("g"), raw.decode("utf-8", errors="replace"))


def _valid_pcd(tmp_path, encoding):
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(4, 5, 3)).astype(np.float32)
    pts[0, 0] = np.nan
    cloud = PointCloud(pts, rng.integers(0, 255, (4, 5, 3)), None, rng.integers(0, 9, (4, 5)))
    return write_pcd(tmp_path / f"seed_{encoding}.pcd", cloud, encoding).read_bytes()


@pytest.fixture(scope="module")
def pcd_seeds(tmp_path_factory):
    d = tmp_path_factory.mktemp("pcd")
    return [_valid_pcd(d, e) for e in ("ascii", "binary", "binary_compressed")]


@FUZZ
@given(st.data())
def test_mutated_pcd_files(tmp_path_factory, pcd_seeds, data):
    raw = bytearray(data.draw(st.sampled_from(pcd_seeds)))
    header_end = raw.find(b"DATA")
    for _ in range(data.draw(st.integers(1, 6))):
        if len(raw) < 2:
            break
        op = data.draw(st.sampled_from(["flip", "header", "truncate", "size", "digits"]))
        if op == "flip":
            i = data.draw(st.integers(0, len(raw) - 1))
            raw[i] = data.draw(st.integers(0, 255))
        elif op == "header":
            i = data.draw(st.integers(0, max(header_end, 1)))
            raw[i:i] = data.draw(st.sampled_from([b" 9", b"\n", b"x", b"-1", b"99999999999"]))
        elif op == "truncate":
            del raw[data.draw(st.integers(0, len(raw))):]
        elif op == "size" and len(raw) > header_end + 20:
            at = raw.find(b"\n", header_end) + 1  # compressed-size words
            raw[at:at + 8] = struct.pack("II", *data.draw(st.tuples(
                st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1))))
        else:
            for key in (b"WIDTH", b"HEIGHT", b"POINTS", b"COUNT"):
                j = raw.find(key)
                if j >= 0:
                    raw[j + len(key) + 1:j + len(key) + 2] = data.draw(st.sampled_from(
                        [b"0", b"7", b"9", b"a"]))
    path = tmp_path_factory.mktemp("p") / "m.pcd"
    path.write_bytes(bytes(raw))
    try:
        cloud = read_pcd(path)
    except PcdError as err:
        assert str(path) in str(err)
    else:
        assert cloud.points.shape[-1] == 3


@pytest.fixture(scope="module")
def bag_seed(tmp_path_factory):
    from tests.cells.sources.test_rosbag import _clouds, _write
    path = tmp_path_factory.mktemp("bag") / "seed.bag"
    _write(path, "ros1", _clouds(2))
    return path.read_bytes()


@FUZZ
@given(st.data())
def test_mutated_ros1_bags(tmp_path_factory, bag_seed, data):
    from cells.sources.kinect import KinectSource
    from graphkit import EndOfStream
    raw = bytearray(bag_seed)
    for _ in range(data.draw(st.integers(1, 6))):
        if len(raw) <= 14:
            break
        if data.draw(st.booleans()):
            i = data.draw(st.integers(0, len(raw) - 1))
            raw[i] = data.draw(st.integers(0, 255))
        else:
            del raw[data.draw(st.integers(13, len(raw))):]
    path = tmp_path_factory.mktemp("b") / "m.bag"
    path.write_bytes(bytes(raw))
    cell = KinectSource(backend="rosbag", path=str(path))
    try:
        cell.start()
        for _ in range(3):
            cell.process()
    except (DataError, EndOfStream):
        pass
    finally:
        cell.stop()


def test_every_loader_under_an_address_space_limit(record_property):
    """tools/fuzz_loaders.py, briefly: mutated PCD, PLY, bag and graph files (every header
    field) in a child process limited to 4 GB of address space, none crashing it."""
    import json
    import subprocess
    import sys
    cases = int(os.environ.get("GRAPHKIT_FUZZ_CASES", "300"))
    proc = subprocess.run([sys.executable, str(REPO / "tools" / "fuzz_loaders.py"), "--cases",
                           str(cases), "--limit-gb", "4", "--json"], check=False,
                          capture_output=True, text=True, timeout=600)
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    record_property("peak_rss_mb", result["peak_rss_mb"])
    print(f"fuzz: {cases} cases, peak RSS {result['peak_rss_mb']} MB")
    assert result["crashes"] == [], result["crashes"]
    assert proc.returncode == 0
    assert result["refused"] > 0 and sum(result["loaded"].values()) > 0
    assert result["peak_rss_mb"] < 2000
