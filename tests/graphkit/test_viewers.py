"""--rerun and --mcap: every tapped edge per frame, in the viewers' own formats."""

from collections import Counter

import pytest

from graphkit.cli import main
from tests.conftest import REPO

rerun_chunk = pytest.importorskip("rerun.chunk")  # installed with the test extra
mcap_reader = pytest.importorskip("mcap.reader")

TABLETOP = str(REPO / "graphs" / "tabletop.yaml")
TAPS = ["--tap", "labelled.cloud", "--tap", "kinect.frame", "--tap", "describe.objects",
        "--tap", "segment.labels", "--tap", "plane.plane", "--tap", "recognize.detections"]


def test_rerun_and_mcap_log_every_tapped_edge_per_frame(tmp_path, capsys):
    rrd, mcap = tmp_path / "run.rrd", tmp_path / "run.mcap"
    code = main(["run", TABLETOP, "-q", "--set", "kinect.scenes=3", "--out",
                 str(tmp_path / "out"), *TAPS, "--rerun", str(rrd), "--mcap", str(mcap)])
    assert code == 0, capsys.readouterr().err
    summary = rerun_chunk.RrdReader(str(rrd)).store().summary()
    rows = Counter()
    for line in summary.splitlines():
        entity, _, rest = line.partition(" rows=")
        rows[entity] += int(rest.split()[0]) if rest else 0
    assert rows["/labelled/cloud"] == 3 and rows["/kinect/frame/depth"] == 3
    assert "Points3D:positions" in summary and "Boxes3D:half_sizes" in summary
    assert "SegmentationImage:buffer" in summary and "LineStrips3D" in summary
    with open(mcap, "rb") as f:
        seen = Counter((ch.topic, s.name if s else None) for s, ch, _ in
                       mcap_reader.make_reader(f).iter_messages())
    assert seen[("/labelled/cloud", "foxglove.PointCloud")] == 3
    assert seen[("/kinect/frame", "foxglove.RawImage")] == 3
    assert seen[("/describe/objects", "foxglove.SceneUpdate")] == 3
    assert seen[("/plane/plane", "foxglove.SceneUpdate")] == 3
    assert sum(n for (topic, _), n in seen.items() if topic == "/recognize/detections") == 3


def test_viewers_need_taps(capsys):
    assert main(["run", TABLETOP, "--rerun", "x.rrd"]) == 2
    assert "go with --tap cell.port" in capsys.readouterr().err
