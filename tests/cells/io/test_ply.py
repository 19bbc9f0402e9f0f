"""PLY reading: meshes and clouds through plyfile, hostile headers and faces refused."""

import numpy as np
import pytest

from cells.errors import DataError
from cells.io.ply import read_ply, read_ply_header
from cells.o3d import open3d as o3d

HEADER = (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
          b"property float z\n")


def test_a_mesh_written_by_open3d_reads_back(tmp_path):
    box = o3d.geometry.TriangleMesh.create_box(0.05, 0.04, 0.03)
    for ascii_ in (True, False):
        path = tmp_path / f"box_{ascii_}.ply"
        o3d.io.write_triangle_mesh(str(path), box, write_ascii=ascii_)
        ply = read_ply(path)
        np.testing.assert_allclose(ply.vertices, np.asarray(box.vertices), atol=1e-6)
        assert np.array_equal(ply.triangles, np.asarray(box.triangles))


def test_polygons_are_fanned_into_triangles(tmp_path):
    path = tmp_path / "quad.ply"
    path.write_bytes(HEADER.replace(b"vertex 3", b"vertex 4")
                     + b"element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                       b"0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n")
    assert read_ply(path).triangles.tolist() == [[0, 1, 2], [0, 2, 3]]


FACES = b"element face 1\nproperty list uchar int vertex_indices\nend_header\n"
THREE = b"0 0 0\n1 0 0\n0 1 0\n"


@pytest.mark.parametrize("body,message", [
    (FACES.replace(b"face 1", b"face 2147483648") + THREE + b"3 0 1 2\n",
     r"declares 2147483648 'face' elements"),
    (FACES + THREE + b"3 0 1 875639298\n", r"a face names a vertex outside 0..2"),
    (FACES + THREE + b"three a b c\n", r"unreadable PLY data"),
    (b"property weird w\nend_header\n", r"'property TYPE NAME' with a known type"),
])
def test_hostile_files_give_clear_errors(tmp_path, body, message):
    path = tmp_path / "bad.ply"
    path.write_bytes(HEADER + body)
    with pytest.raises(DataError, match=message) as info:
        read_ply(path)
    assert str(path) in str(info.value)


def test_not_a_ply_file(tmp_path):
    path = tmp_path / "x.ply"
    path.write_bytes(b"solid stl\n")
    with pytest.raises(DataError, match=r"not a PLY file"):
        read_ply_header(path)
