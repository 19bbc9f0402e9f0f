"""The shipped trained models: present, fresh for the current code (else "stale: retrain
with …"), read safely, and refused with a clear message when damaged or foreign."""

import json
import shutil
import sys
from dataclasses import replace

import numpy as np
import pytest

from cells import artifacts
from cells.binpicking import training as acceptance_training
from cells.errors import DataError
from cells.occlusion import training as boundary_training
from tests.conftest import REPO

TRAINERS = {"boundary-classifier": boundary_training, "pose-acceptance": acceptance_training}


@pytest.mark.parametrize("name", sorted(TRAINERS))
def test_every_shipped_model_is_fresh(name):
    _, card = artifacts.load(name)
    try:
        artifacts.check_fresh(card, TRAINERS[name].data_key())
    except artifacts.StaleModel as err:
        pytest.fail(str(err))


@pytest.mark.parametrize("name", sorted(TRAINERS))
def test_cards_say_what_it_was_trained_on_and_how_well_it_did(name):
    _, card = artifacts.load(name)
    assert card.name == name and card.format == artifacts.FORMAT
    assert card.settings and card.trained_on and card.sklearn and card.scores
    assert card.retrain == f"python tools/train_models.py {name}"
    model_file = artifacts.TRAINED / f"{name}.skops"
    assert model_file.stat().st_size < 5_000_000  # small enough to ship


def test_held_out_scores_beat_the_baselines_they_replace():
    _, boundary = artifacts.load("boundary-classifier")
    learned, rules = boundary.scores["f_learned"], boundary.scores["f_rules"]
    assert np.mean(list(learned.values())) > np.mean(list(rules.values()))
    _, poses = artifacts.load("pose-acceptance")
    assert poses.scores["auc_both_stages"] > poses.scores["auc_score"]


def test_other_settings_make_a_model_stale():
    _, card = artifacts.load("boundary-classifier")
    other = boundary_training.data_key(replace(boundary_training.TrainingSettings(),
                                               scenes=13))
    with pytest.raises(artifacts.StaleModel,
                       match=r"stale: .*retrain with `python tools/train_models.py "
                             r"boundary-classifier`"):
        artifacts.check_fresh(card, other)


def test_a_graph_source_keys_by_its_data_not_its_comments(tmp_path, monkeypatch):
    graph = tmp_path / "g.yaml"
    monkeypatch.setattr(artifacts, "source_path", lambda name: graph)
    graph.write_text("cells:\n  a: {cell: Counter, params: {stop: 3}}\n")
    key = artifacts.data_key({}, ["graphs/g.yaml"])
    graph.write_text("# a comment\ncells:\n  a: {cell: Counter, params: {stop: 3}}  # why\n")
    assert artifacts.data_key({}, ["graphs/g.yaml"]) == key
    graph.write_text("cells:\n  a: {cell: Counter, params: {stop: 4}}\n")
    assert artifacts.data_key({}, ["graphs/g.yaml"]) != key


def test_a_module_source_keys_by_its_code_not_its_docstrings_or_comments(tmp_path,
                                                                         monkeypatch):
    module = tmp_path / "m.py"
    monkeypatch.setattr(artifacts, "source_path", lambda name: module)
    module.write_text('"""Doc."""\n\ndef f(x):\n    """What f does."""\n    return x + 1\n')
    key = artifacts.data_key({}, ["m.py"])
    module.write_text('"""Other words."""\n\n\ndef f(x):  # why\n    """Said '
                      'again."""\n    return x + 1\n')
    assert artifacts.data_key({}, ["m.py"]) == key
    module.write_text('"""Doc."""\n\ndef f(x):\n    """What f does."""\n    return x + 2\n')
    assert artifacts.data_key({}, ["m.py"]) != key


def test_the_check_tool_reports_fresh_models(capsys, monkeypatch):
    import runpy
    monkeypatch.setattr(sys, "argv", ["train_models.py", "--check", "--json"])
    with pytest.raises(SystemExit) as done:
        runpy.run_path(str(REPO / "tools" / "train_models.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert done.value.code == 0, out
    assert "boundary-classifier: fresh" in out
    assert json.loads(out.splitlines()[-1])["pose-acceptance"]["fresh"] is True


def test_a_saved_model_reads_back_the_same(tmp_path):
    model, card = artifacts.load("boundary-classifier")
    artifacts.save("boundary-classifier", model, card, tmp_path)
    again, again_card = artifacts.load("boundary-classifier", tmp_path)
    x = np.random.default_rng(0).normal(size=(50, model.n_features_in_))
    assert np.array_equal(model.predict(x), again.predict(x))
    assert again_card.data_key == card.data_key


def _copy_card(tmp_path, name="boundary-classifier"):
    shutil.copy(artifacts.TRAINED / f"{name}.json", tmp_path / f"{name}.json")


def test_a_missing_model_says_how_to_make_it(tmp_path):
    _copy_card(tmp_path)
    with pytest.raises(DataError, match=r"missing; make it with `python tools/train_models"):
        artifacts.load("boundary-classifier", tmp_path)


def test_a_damaged_model_says_how_to_make_it_again(tmp_path):
    _copy_card(tmp_path)
    (tmp_path / "boundary-classifier.skops").write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(DataError, match=r"not a readable trained model .*make it again"):
        artifacts.load("boundary-classifier", tmp_path)


def test_a_model_file_holding_other_types_is_refused(tmp_path):
    import skops.io as sio
    from sklearn.preprocessing import FunctionTransformer
    _copy_card(tmp_path)
    sio.dump(FunctionTransformer(func=print), tmp_path / "boundary-classifier.skops")
    with pytest.raises(DataError, match=r"holds types a trained model may not"):
        artifacts.load("boundary-classifier", tmp_path)
