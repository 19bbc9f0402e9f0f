"""The model database: models round-trip, features are cached, bad files are refused."""

import sqlite3

import numpy as np
import pytest

from cells.models.db import ModelDB, ModelDBError
from cells.models.model import Model, load_model_file
from cells.models.modelset import ModelSet
from graphkit.cli import main


def _model(name="cube"):
    rng = np.random.default_rng(0)
    pts = rng.random((50, 3))
    return Model(name, pts, pts / np.linalg.norm(pts, axis=1, keepdims=True))


def test_models_round_trip_and_features_are_computed_once(tmp_path):
    db = ModelDB(tmp_path / "m.sqlite")
    db.add(_model())
    back = db.get("cube")
    assert np.array_equal(back.points, _model().points) and back.diameter > 0
    calls = []

    def compute():
        calls.append(1)
        return {"keypoints": np.arange(5)}

    recipe = {"keypoints": "UniformKeypoints", "scene_radius": 0.01}
    memo = {}
    models = ModelSet([back], db)
    models.cached("cube", recipe, compute, memo)
    models.cached("cube", recipe, compute, memo)  # the cell's memo: not computed again
    assert calls == [1] and len(memo) == 1
    db.close()
    again = ModelDB(tmp_path / "m.sqlite", create=False)  # a later run, a new memo
    got = ModelSet([again.get("cube")], again).cached("cube", recipe, compute, {})
    assert calls == [1] and got["keypoints"].tolist() == [0, 1, 2, 3, 4]
    assert again.info("cube")["features"][0]["kind"] == "recipe"
    again.remove("cube")
    assert again.names() == [] and again.features("cube", "recipe", recipe) is None


def test_bad_databases_are_refused(tmp_path):
    with pytest.raises(ModelDBError, match="no model database"):
        ModelDB(tmp_path / "missing.sqlite", create=False)
    (tmp_path / "text.sqlite").write_text("not sqlite at all" * 100)
    with pytest.raises(ModelDBError, match="not a model database"):
        ModelDB(tmp_path / "text.sqlite")
    other = tmp_path / "other.sqlite"
    sqlite3.connect(other).execute("CREATE TABLE t (x)").connection.commit()
    with pytest.raises(ModelDBError, match="not a model database"):
        ModelDB(other)
    newer = tmp_path / "newer.sqlite"
    ModelDB(newer).close()
    con = sqlite3.connect(newer)
    con.execute("PRAGMA user_version = 99")
    con.commit()
    con.close()
    with pytest.raises(ModelDBError, match="schema version 99 is newer"):
        ModelDB(newer)
    db = ModelDB(tmp_path / "ok.sqlite")
    db.add(_model())
    with pytest.raises(ModelDBError, match="exists"):
        db.add(_model())
    with pytest.raises(ModelDBError, match="no model 'cub'; did you mean 'cube'"):
        db.get("cub")


def test_cad_mesh_in_millimetres_is_scaled_and_sampled(tmp_path):
    from cells.o3d import open3d as o3d
    box = o3d.geometry.TriangleMesh.create_box(40, 20, 10)  # millimetres
    o3d.io.write_triangle_mesh(str(tmp_path / "box.stl"), box.compute_triangle_normals())
    model = load_model_file("box", tmp_path / "box.stl", units="mm", resolution=0.002)
    assert np.allclose(np.ptp(model.points, axis=0), [0.04, 0.02, 0.01], atol=0.002)
    assert model.diameter == pytest.approx(np.sqrt(0.04**2 + 0.02**2 + 0.01**2), abs=0.002)
    assert (np.abs(model.normals).max(axis=1) > 0.99).all()  # flat faces, exact normals


def test_each_sampled_point_of_a_mesh_has_the_normal_of_the_face_it_lies_on(tmp_path):
    from cells.o3d import open3d as o3d
    size = np.array([0.08, 0.03, 0.008])  # a plate: two long triangles per face
    box = o3d.geometry.TriangleMesh.create_box(*size)
    o3d.io.write_triangle_mesh(str(tmp_path / "plate.ply"), box)
    model = load_model_file("plate", tmp_path / "plate.ply", resolution=0.003)
    # distance of each point to the six face planes: x = 0, x = size_x, y = 0, …
    gaps = np.column_stack([model.points, size - model.points])
    order = np.sort(gaps, axis=1)
    inside = order[:, 1] > 0.001  # not on an edge, where two faces meet
    face = np.argmin(gaps, axis=1)
    expected = np.zeros((len(face), 3))
    expected[np.arange(len(face)), face % 3] = np.where(face < 3, -1.0, 1.0)
    assert inside.sum() > 0.8 * len(face)
    assert np.allclose(model.normals[inside], expected[inside], atol=1e-6)


def test_models_cli(tmp_path, data_dir, capsys):
    db = str(tmp_path / "m.sqlite")
    milk = str(data_dir / "pcl" / "milk.pcd")
    assert main(["models", "add", "milk", milk, "--db", db]) == 0
    assert main(["models", "list", "--db", db]) == 0
    assert "milk" in capsys.readouterr().out
    assert main(["models", "add", "milk", milk, "--db", db]) == 2
    assert "exists" in capsys.readouterr().err
    assert main(["models", "show", "milk", "--db", db]) == 0
    assert '"points"' in capsys.readouterr().out
    assert main(["models", "add", "x", str(tmp_path / "nope.stl"), "--db", db]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["models", "remove", "milk", "--db", db]) == 0
    assert main(["models", "list", "--db", str(tmp_path / "none.sqlite")]) == 2


def test_models_that_recognition_cannot_use_are_refused(tmp_path, capsys):
    db = str(tmp_path / "m.sqlite")
    few = tmp_path / "few.ply"  # the file: 3 vertices, 2^31 faces declared
    few.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                    b"property float y\nproperty float z\nelement face 2147483648\n"
                    b"property list uchar int vertex_indices\nend_header\n"
                    b"0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
    assert main(["models", "add", "few", str(few), "--db", db]) == 2
    assert "declares 2147483648 'face' elements" in capsys.readouterr().err
    one = tmp_path / "one.ply"
    one.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                    b"property float y\nproperty float z\nend_header\n"
                    b"0 0 0\n0 0 0\n0.0001 0 0\n")
    assert main(["models", "add", "one", str(one), "--db", db]) == 2
    assert "a model needs at least 10" in capsys.readouterr().err
    from cells.o3d import open3d as o3d
    tiny = tmp_path / "cube.ply"  # a 1 m cube given in the wrong units: 1 mm
    o3d.io.write_triangle_mesh(str(tiny), o3d.geometry.TriangleMesh.create_box())
    assert main(["models", "add", "cube", str(tiny), "--db", db, "--units", "mm"]) == 2
    assert "less than twice the resolution 0.003 m" in capsys.readouterr().err


def test_a_missing_database_says_how_to_make_one_and_names_the_model_sets(tmp_path):
    from cells.models.db import ModelDBError
    from graphkit.errors import InputError
    with pytest.raises(ModelDBError, match=r"nope.sqlite: no model database \(create one "
                       r"with 'graphkit models add NAME FILE --db .*nope.sqlite'\)$"):
        ModelDB(tmp_path / "nope.sqlite", create=False)
    with pytest.raises(InputError, match=r"or a model set: sim:bin_parts"):
        ModelDB("sim:nope", create=False)  # a typo of a model set's name


def test_a_mesh_model_keeps_its_surface_and_the_key_tells_a_changed_database(tmp_path):
    from cells.o3d import open3d as o3d
    box = tmp_path / "box.stl"
    mesh = o3d.geometry.TriangleMesh.create_box(40, 30, 20)  # millimetres
    mesh.compute_triangle_normals()
    o3d.io.write_triangle_mesh(str(box), mesh)
    db = ModelDB(tmp_path / "m.sqlite")
    db.add(load_model_file("box", box, "mm"))
    back = db.get("box")
    assert back.mesh is not None and len(back.mesh.triangles) == 12
    assert np.allclose(np.ptp(back.mesh.vertices, axis=0), [0.04, 0.03, 0.02])
    key = db.models_key()
    db.add(_model("other"))
    assert db.models_key() != key
    db.remove("other")
    assert db.models_key() == key


def test_a_version_1_database_is_upgraded_and_keeps_its_models(tmp_path):
    path = tmp_path / "old.sqlite"
    conn = sqlite3.connect(path)
    conn.executescript("""
        CREATE TABLE models (name TEXT PRIMARY KEY, source TEXT NOT NULL,
            symmetric INTEGER NOT NULL, diameter REAL NOT NULL, added REAL NOT NULL,
            points BLOB NOT NULL);
        CREATE TABLE features (model TEXT NOT NULL, kind TEXT NOT NULL,
            params TEXT NOT NULL, data BLOB NOT NULL, PRIMARY KEY (model, kind, params));
        PRAGMA user_version = 1;""")
    from cells.models.db import _pack
    m = _model()
    conn.execute("INSERT INTO models VALUES (?, ?, ?, ?, ?, ?)",
                 ("cube", "x", 0, 1.0, 0.0, _pack({"points": m.points,
                                                  "normals": m.normals})))
    conn.commit()
    conn.close()
    db = ModelDB(path, create=False)
    back = db.get("cube")
    assert np.array_equal(back.points, m.points) and back.mesh is None
    assert db.trained("pose-acceptance") is None
    assert db.conn.execute("PRAGMA user_version").fetchone()[0] == 2


def test_train_refuses_a_missing_database_and_a_bad_count(tmp_path, capsys):
    assert main(["models", "train", "--db", str(tmp_path / "none.sqlite")]) == 2
    assert "no model database" in capsys.readouterr().err
    db = ModelDB(tmp_path / "m.sqlite")
    db.add(_model())
    db.close()
    assert main(["models", "train", "--db", str(tmp_path / "m.sqlite"),
                 "--scenes", "1"]) == 2
    assert "--scenes must be at least 2" in capsys.readouterr().err
