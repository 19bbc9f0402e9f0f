"""KinectSource backends: sim, pcd, ply, rgbd, dataset, freenect; looping and pacing."""

import json
import time

import numpy as np
import pydantic
import pytest

from cells.errors import DataError, DeviceError
from cells.io.pcd import write_pcd
from cells.sources.freenect import raw_disparity_to_metres
from cells.sources.kinect import KinectSource
from cells.types import PointCloud
from graphkit import EndOfStream


def _drain(cell, limit=100):
    cell.start()
    out = []
    try:
        for _ in range(limit):
            out.append(cell.process())
    except EndOfStream:
        pass
    cell.stop()
    return out


def test_sim_is_default_and_reproducible():
    a = _drain(KinectSource(scenes=2, frames_per_scene=2))
    b = _drain(KinectSource(scenes=2, frames_per_scene=2))
    assert len(a) == 4
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x["frame"].depth, y["frame"].depth)
    # frames of one scene differ only by noise; the next scene is another scene
    assert not np.array_equal(a[0]["frame"].depth, a[1]["frame"].depth, equal_nan=True)
    assert a[0]["truth"].scene == a[1]["truth"].scene != a[2]["truth"].scene
    cloud, truth = a[0]["cloud"], a[0]["truth"]
    assert cloud.organized and cloud.shape == (480, 640)
    np.testing.assert_array_equal(cloud.labels, truth.labels)
    assert (truth.labels[~cloud.valid_mask()] == 0).all()


def test_every_scene_family_is_a_family_the_source_takes():
    from typing import get_args

    from cells.sim.families import FAMILIES
    assert set(get_args(KinectSource.Params.model_fields["family"].annotation)) == \
        set(FAMILIES)
    out = _drain(KinectSource(family="bin_wide", scenes=1, width=160, height=120))
    assert out[0]["truth"].scene["family"] == "bin_wide"


def test_sim_renders_a_scene_file(tmp_path):
    from cells.sim.families import make_scene
    path = make_scene("bin", 2).save(tmp_path / "bin.yaml")
    out = _drain(KinectSource(scene_file=str(path)))
    assert len(out) == 1 and out[0]["truth"].scene["family"] == "bin"


def test_sim_large_frames():
    out = _drain(KinectSource(scenes=1, width=1280, height=960))
    assert out[0]["frame"].depth.shape == (960, 1280)
    assert out[0]["frame"].intrinsics.fx == pytest.approx(1160.0)


def test_pcd_backend_globs_folders_labels_and_loop(tmp_path, data_dir):
    files = _drain(KinectSource(backend="pcd", path=str(data_dir / "mosd" / "learn*.pcd")))
    assert len(files) == 5
    first = files[0]
    assert first["truth"] is not None and 20 in np.unique(first["truth"].labels)
    assert first["frame"].intrinsics.fx == pytest.approx(525.0, rel=0.01)
    looped = _drain(KinectSource(backend="pcd", loop=True,
                                 path=[str(data_dir / "pcl" / "milk.pcd")]), limit=3)
    assert len(looped) == 3 and looped[0]["frame"] is None  # unorganized: no frame
    folder = _drain(KinectSource(backend="pcd", path=str(data_dir / "mosd")))
    assert len(folder) == 5


def test_missing_files_are_reported(tmp_path):
    with pytest.raises(DataError, match=r"no files match '.*/none\*.pcd'"):
        KinectSource(backend="pcd", path=str(tmp_path / "none*.pcd")).start()
    with pytest.raises(DataError, match=r"file '.*/x.pcd' does not exist"):
        KinectSource(backend="pcd", path=str(tmp_path / "x.pcd")).start()


def test_file_backends_need_a_path():
    with pytest.raises(pydantic.ValidationError, match="backend 'pcd' needs 'path'"):
        KinectSource(backend="pcd")
    with pytest.raises(pydantic.ValidationError, match="Input should be 'tabletop'"):
        KinectSource(family="kitchen")


def test_ply_backend(tmp_path):
    from cells.o3d import open3d as o3d
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.random.default_rng(0)
                                                            .random((30, 3))))
    o3d.io.write_point_cloud(str(tmp_path / "a.ply"), pc)
    out = _drain(KinectSource(backend="ply", path=str(tmp_path / "a.ply")))
    assert out[0]["cloud"].shape == (30,) and out[0]["frame"] is None
    (tmp_path / "bad.ply").write_text("not a ply")
    with pytest.raises(DataError, match="bad.ply: not a PLY file"):
        _drain(KinectSource(backend="ply", path=str(tmp_path / "bad.ply")))


def _write_png(path, array):
    from cells.o3d import open3d as o3d
    path.parent.mkdir(parents=True, exist_ok=True)
    o3d.io.write_image(str(path), o3d.geometry.Image(np.ascontiguousarray(array)))


def test_rgbd_plain_folder_in_millimetres(tmp_path):
    depth = np.full((48, 64), 1500, np.uint16)
    depth[0, 0] = 0
    color = np.zeros((48, 64, 3), np.uint8)
    color[..., 1] = 200
    for i in range(2):
        _write_png(tmp_path / "depth" / f"{i:04d}.png", depth)
        _write_png(tmp_path / "color" / f"{i:04d}.png", color)
    (tmp_path / "intrinsics.json").write_text(json.dumps(
        {"width": 64, "height": 48, "fx": 60, "fy": 60, "cx": 31.5, "cy": 23.5}))
    out = _drain(KinectSource(backend="rgbd", path=str(tmp_path)))
    assert len(out) == 2
    f = out[0]["frame"]
    assert np.isnan(f.depth[0, 0]) and f.depth[5, 5] == pytest.approx(1.5)
    assert (f.color[..., 1] == 200).all()
    assert out[0]["cloud"].points[5, 5, 2] == pytest.approx(1.5)


def test_rgbd_tum_layout_with_association(tmp_path):
    depth = np.full((48, 64), 5000, np.uint16)  # 1 m at TUM's 1/5000
    _write_png(tmp_path / "depth" / "1.000.png", depth)
    _write_png(tmp_path / "rgb" / "1.010.png", np.zeros((48, 64, 3), np.uint8))
    (tmp_path / "depth.txt").write_text("# tum\n1.000 depth/1.000.png\n")
    (tmp_path / "rgb.txt").write_text("1.010 rgb/1.010.png\n")
    out = _drain(KinectSource(backend="rgbd", path=str(tmp_path), depth_scale="tum",
                              intrinsics="kinect_v1"))
    assert out[0]["frame"].depth[10, 10] == pytest.approx(1.0)
    assert out[0]["frame"].color is not None and out[0]["frame"].timestamp == 1.0


def test_rgbd_without_intrinsics_says_what_to_add(tmp_path):
    _write_png(tmp_path / "depth" / "0.png", np.ones((8, 8), np.uint16))
    with pytest.raises(DataError, match=r"no intrinsics: write .*intrinsics.json"):
        _drain(KinectSource(backend="rgbd", path=str(tmp_path)))


def test_freenect_raw_disparity_conversion():
    raw = np.array([[0, 500, 1000, 2047]], np.uint16)
    z = raw_disparity_to_metres(raw)
    assert z[0, 1] == pytest.approx(1 / (500 * -0.0030711016 + 3.3309495161))
    assert z[0, 2] > z[0, 1] > 0 and np.isnan(z[0, 3])
    assert 0.5 < raw_disparity_to_metres(np.array([700]))[0] < 1.2


def test_freenect_without_driver_names_what_is_missing(monkeypatch):
    import builtins
    real_import = builtins.__import__

    def no_freenect(name, *args, **kwargs):
        if name == "freenect":
            raise ImportError("No module named 'freenect'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_freenect)
    with pytest.raises(DeviceError, match=r"needs libfreenect's Python bindings \(module "
                                          r"'freenect'\)"):
        KinectSource(backend="freenect").start()


def test_freenect_without_device(monkeypatch):
    import sys
    import types
    fake = types.SimpleNamespace(sync_get_depth=lambda *a: None, sync_get_video=lambda *a:
                                 None, sync_stop=lambda: None)
    monkeypatch.setitem(sys.modules, "freenect", fake)
    with pytest.raises(DeviceError, match=r"no Kinect v1 answered as device 0"):
        KinectSource(backend="freenect").start()


def test_freenect_with_a_fake_device(monkeypatch):
    import sys
    import types
    raw = np.full((480, 640), 700, np.uint16)
    fake = types.SimpleNamespace(sync_get_depth=lambda *a: (raw, 0),
                                 sync_get_video=lambda *a: (np.zeros((480, 640, 3)), 0),
                                 sync_stop=lambda: None)
    monkeypatch.setitem(sys.modules, "freenect", fake)
    cell = KinectSource(backend="freenect")
    cell.start()
    out = cell.process()
    assert out["frame"].depth[0, 0] == pytest.approx(raw_disparity_to_metres(raw)[0, 0])


def test_realtime_paces_at_the_rate(tmp_path):
    path = write_pcd(tmp_path / "a.pcd", PointCloud(np.zeros((4, 3))))
    cell = KinectSource(backend="pcd", path=[str(path)] * 4, realtime=True, rate=20.0)
    t0 = time.monotonic()
    assert len(_drain(cell)) == 4
    assert time.monotonic() - t0 >= 3 / 20.0 * 0.95


def test_missing_file_in_a_run_is_one_clear_line(capsys):
    from graphkit.cli import main
    from tests.conftest import REPO
    code = main(["run", str(REPO / "graphs" / "tabletop.yaml"), "-q", "--set",
                 "kinect.backend=pcd", "--set", "kinect.path=nope.pcd"])
    err = capsys.readouterr().err
    assert code == 2  # bad input
    assert "cell 'kinect' (KinectSource) failed in start: DataError: file 'nope.pcd' does " \
           "not exist" in err
    assert "Traceback" not in err


@pytest.mark.parametrize("name,raw,message", [
    ("count.pcd", b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n"
     b"COUNT 1000000000 1 1\nWIDTH 10\nHEIGHT 1\nPOINTS 10\nDATA ascii\n" + b"1 2 3\n" * 10,
     "count.pcd: truncated: 10 points of 1000000002 values"),
    ("faces.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
     b"property float y\nproperty float z\nelement face 2147483648\n"
     b"property list uchar int vertex_indices\nend_header\n" + b"\x00" * 36,
     "faces.ply: its header declares 2147483648 'face' elements"),
])
def test_a_hostile_file_among_good_ones_is_refused_before_the_first_frame(
        tmp_path, capsys, name, raw, message):
    from graphkit.cli import main
    from tests.conftest import REPO
    good = write_pcd(tmp_path / "good.pcd", PointCloud(np.ones((20, 3), np.float32)))
    if name.endswith(".ply"):
        good = tmp_path / "good.ply"
        good.write_text("ply\nformat ascii 1.0\nelement vertex 20\nproperty float x\n"
                        "property float y\nproperty float z\nend_header\n" + "1 2 3\n" * 20)
    bad = tmp_path / name
    bad.write_bytes(raw)
    stats, backend = tmp_path / "stats.json", bad.suffix[1:]
    code = main(["run", str(REPO / "graphs" / "tabletop.yaml"), "-q", "--stats", str(stats),
                 "--out", str(tmp_path / "out"), "--set", f"kinect.backend={backend}",
                 "--set", "kinect.path=" + json.dumps([str(good), str(bad)])])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "cell 'kinect' (KinectSource) failed in start" in err and message in err
    assert json.loads(stats.read_text())["frames"] == 0  # refused before frame 0 ran


def test_a_param_of_another_backend_is_refused_where_it_is_written(tmp_path, capsys):
    from graphkit.cli import main
    graph = tmp_path / "g.yaml"
    graph.write_text("cells:\n  kinect:\n    cell: KinectSource\n"
                     "    params: {backend: pcd, path: x.pcd, topic: /points}\n")
    assert main(["check", str(graph)]) == 2
    err = capsys.readouterr().err
    assert f"{graph}:4:41: param 'topic' of cell 'kinect' (KinectSource) does not apply " \
           "to backend 'pcd' (it is for rosbag and ros2)" in err
    with pytest.raises(pydantic.ValidationError, match="'family' does not apply to "
                       "backend 'pcd'"):
        KinectSource(backend="pcd", path="x.pcd", family="bin")


def test_choosing_another_backend_drops_the_files_params_of_the_old_one(capsys):
    from graphkit.cli import main
    from tests.conftest import REPO
    graph = str(REPO / "graphs" / "bin_picking.yaml")
    assert main(["check", graph, "--set", "kinect.backend=pcd", "--set",
                 "kinect.path=x.pcd"]) == 0
    assert "param 'family' of cell 'kinect' does not apply to backend 'pcd' (it is for " \
           "sim) (set by --set kinect.backend); dropped" in capsys.readouterr().err
    assert main(["check", graph, "--set", "kinect.backend=pcd", "--set", "kinect.path=x.pcd",
                 "--set", "kinect.seed=3"]) == 2  # given with the new backend: an error
    assert "--set kinect.seed=3: param 'seed' of cell 'kinect'" in capsys.readouterr().err
