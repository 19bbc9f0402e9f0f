"""PCD reading of every real file the tests carry, writing, round trips, and hostile files."""

import numpy as np
import pytest

from cells.io.pcd import PcdError, check_pcd, read_pcd, read_pcd_fields, write_pcd
from cells.types import PointCloud

ORGANIZED = ["mosd/learn0.pcd", "mosd/learn25.pcd",
             "pcl/milk_cartoon_all_small_clorox.pcd", "pcl/table_scene_mug_stereo_textured.pcd"]


def test_every_real_file_reads(data_dir):
    files = sorted(data_dir.glob("*/*.pcd"))
    assert len(files) == 10
    for f in files:
        cloud = read_pcd(f)
        assert len(cloud) > 0 and np.isfinite(cloud.points).any(), f


@pytest.mark.parametrize("name", ORGANIZED)
def test_organized_scenes_keep_shape_nan_and_color(data_dir, name):
    cloud = read_pcd(data_dir / name)
    assert cloud.organized and cloud.shape == (480, 640)
    assert np.isnan(cloud.points).any() and cloud.colors is not None
    z = cloud.points[..., 2][cloud.valid_mask()]
    assert 0.3 < z.min() and z.max() < 10  # metres, z forward


def test_mosd_labels_are_read(data_dir):
    cloud = read_pcd(data_dir / "mosd" / "learn0.pcd")
    assert set(np.unique(cloud.labels)) == {0, 1, 20, 30}
    assert (cloud.labels[~cloud.valid_mask()] == 0).all()


def test_old_version_header_and_normals(data_dir):
    bunny = read_pcd(data_dir / "pcl" / "bunny.pcd")  # VERSION .5, no VIEWPOINT
    assert bunny.shape == (397,)
    bun0 = read_pcd(data_dir / "pcl" / "bun0.pcd")
    assert bun0.normals is not None and np.allclose(bunny.points, bun0.points, atol=1e-5)


def test_round_trip_organized_with_labels_is_binary_compressed(tmp_path, data_dir):
    cloud = read_pcd(data_dir / "mosd" / "learn0.pcd")
    out = write_pcd(tmp_path / "x.pcd", cloud)
    assert b"DATA binary_compressed" in out.read_bytes()[:400]
    back = read_pcd(out)
    assert back.shape == cloud.shape
    np.testing.assert_array_equal(back.points, cloud.points)
    np.testing.assert_array_equal(back.colors, cloud.colors)
    np.testing.assert_array_equal(back.labels, cloud.labels)


@pytest.mark.parametrize("encoding", ["ascii", "binary", "binary_compressed"])
def test_round_trip_encodings_with_normals(tmp_path, encoding):
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(50, 3)).astype(np.float32)
    nrm = rng.normal(size=(50, 3)).astype(np.float32)
    cloud = PointCloud(pts, rng.integers(0, 255, (50, 3)), nrm, np.arange(50))
    back = read_pcd(write_pcd(tmp_path / "c.pcd", cloud, encoding))
    np.testing.assert_allclose(back.points, pts, rtol=1e-6)
    np.testing.assert_allclose(back.normals, nrm, rtol=1e-6)
    np.testing.assert_array_equal(back.colors, cloud.colors)
    np.testing.assert_array_equal(back.labels, cloud.labels)


def test_open3d_reads_what_we_write(tmp_path, data_dir):
    from cells.o3d import open3d as o3d
    cloud = read_pcd(data_dir / "pcl" / "milk_cartoon_all_small_clorox.pcd")
    path = write_pcd(tmp_path / "scene.pcd", cloud)
    pc = o3d.io.read_point_cloud(str(path), remove_nan_points=True)
    assert len(pc.points) == int(cloud.valid_mask().sum())
    assert pc.has_colors()
    np.testing.assert_allclose(np.asarray(pc.points)[:5], cloud.finite().points[:5],
                               rtol=1e-6)


def _header(points=4, data="binary", fields="x y z", size="4 4 4", type_="F F F",
            count="1 1 1", width=None):
    width = points if width is None else width
    return (f"VERSION 0.7\nFIELDS {fields}\nSIZE {size}\nTYPE {type_}\nCOUNT {count}\n"
            f"WIDTH {width}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {points}\n"
            f"DATA {data}\n").encode()


@pytest.mark.parametrize("raw,message", [
    (_header() + b"\x00" * 20, r"truncated: 4 points need 48 bytes"),
    (_header(points=10**12), r"declares 1000000000000 points"),
    (_header(width=3), r"WIDTH 3 × HEIGHT 1 does not equal POINTS 4"),
    (_header(size="4 4"), r"FIELDS, SIZE, TYPE and COUNT have different lengths"),
    (_header(type_="F F Q"), r"unsupported TYPE Q"),
    (_header(data="lzma"), r"DATA 'lzma' is not ascii"),
    (b"VERSION 0.7\nFIELDS x y z\n", r"header ends before its DATA line"),
    (_header(data="binary_compressed") + b"\x01\x00", r"no compressed-size words"),
    (_header(data="binary_compressed") + (10).to_bytes(4, "little") * 2 + b"x",
     r"compressed block says 10 bytes but 4 points of these fields need 48"),
    (_header(fields="a b c") + b"\x00" * 48, r"no x/y/z field"),
    # the file: ten ASCII points, one field of COUNT 10^9 (grew to 9 GB before)
    (_header(points=10, data="ascii", count="1000000000 1 1") + b"1 2 3\n" * 10,
     r"truncated: 10 points of 1000000002 values each need at least 20000000040 bytes"),
    (_header(points=10**7, data="binary_compressed") + (100).to_bytes(4, "little")
     + (12 * 10**7).to_bytes(4, "little") + b"\x00" * 100,
     r"need 120000000 bytes, more than a compressed block of 100 bytes can hold"),
    (_header(fields="x y z rgb", size="4 4 4 1", type_="F F F U", count="1 1 1 1")
     + b"\x00" * 52, r"field 'rgb' is uint8; packed colours are one 4-byte value"),
    (b"HELLO world\n", r"unknown header line"),
])
def test_hostile_files_give_clear_errors(tmp_path, raw, message):
    path = tmp_path / "bad.pcd"
    path.write_bytes(raw)
    with pytest.raises(PcdError, match=message) as info:
        read_pcd(path)
    assert str(path) in str(info.value)
    if "field" not in message:  # what the header and the file's size tell, read first
        with pytest.raises(PcdError, match=message):
            check_pcd(path)


@pytest.mark.parametrize("encoding", ["ascii", "binary", "binary_compressed"])
def test_the_header_check_passes_every_good_file(tmp_path, encoding):
    cloud = PointCloud(np.random.default_rng(0).normal(size=(7, 5, 3)).astype(np.float32))
    header = check_pcd(write_pcd(tmp_path / "good.pcd", cloud, encoding))
    assert (header.width, header.height, header.points) == (5, 7, 35)


def test_missing_file(tmp_path):
    with pytest.raises(PcdError, match=r"nope.pcd: cannot read"):
        read_pcd_fields(tmp_path / "nope.pcd")


def test_ascii_file_with_one_point(tmp_path):
    path = write_pcd(tmp_path / "one.pcd", PointCloud(np.ones((1, 3))), "ascii")
    assert read_pcd(path).shape == (1,)  # found by fuzzing: one record loads as a scalar


def test_a_hostile_header_is_refused_fast_and_small(tmp_path):
    """The COUNT 10^9 file: refused in well under a second, allocating next to nothing."""
    import time
    import tracemalloc
    path = tmp_path / "count.pcd"
    path.write_bytes(_header(points=10, data="ascii", count="1000000000 1 1")
                     + b"1 2 3\n" * 10)
    tracemalloc.start()
    t0 = time.perf_counter()
    with pytest.raises(PcdError):
        read_pcd(path)
    seconds = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 1_000_000 and seconds < 1.0, (peak, seconds)
