"""One test per error class of graph checking: message, file:line:column, exit code 2."""

import re

import pytest

from graphkit import GraphCheckError, load_graph
from graphkit.cli import main
from tests.conftest import GRAPHS

CASES = [
    # (file, problem kind, line, message pattern)
    ("yaml_syntax.yaml", "yaml-syntax", 4, r"YAML syntax error: mapping values are not "
                                           r"allowed here"),
    ("unknown_cell.yaml", "unknown-cell", 3, r"unknown cell 'Countr'; did you mean "
                                             r"'Counter'\?"),
    ("unknown_port.yaml", "unknown-port", 7, r"cell 'counter' \(Counter\) has no output "
                                             r"'cont'; did you mean 'count'\?"),
    ("type_mismatch.yaml", "type-mismatch", 10, r"'counter.count' \(int\) cannot feed "
                                                r"'gate.open' \(bool\)"),
    ("unconnected_input.yaml", "unconnected-input", 5, r"required input 'show.value' of "
                                                       r"Print is not connected"),
    ("fed_twice.yaml", "input-fed-twice", 10, r"input 'show.value' is fed twice: by "
                                              r"'a.count' \(at .*fed_twice.yaml:9:5\) and "
                                              r"by 'b.count'"),
    ("cycle.yaml", "cycle", 9, r"cycle first -> second -> third -> first \(via "
                               r"first.value -> second.value; .*\)"),
    ("invalid_param.yaml", "invalid-param", 7, r"param 'n' of cell 'every' \(EveryN\) must "
                                               r"be greater than or equal to 1; got 0"),
    ("unknown_arg.yaml", "unknown-arg", 6, r"'\$\{limt\}' refers to no graph argument; did "
                                           r"you mean 'limit'\?"),
    ("missing_arg.yaml", "missing-arg", 2, r"graph argument 'limit' has no default and was "
                                           r"not given \(--arg limit=...\)"),
    ("object_tag.yaml", "yaml-tag", 3, r"tag '!!python/object/apply:os.system' is not "
                                       r"allowed"),
    ("import_os.yaml", "import-refused", 3, r"names code 'os:system' outside the registry"),
    ("escape_path.yaml", "invalid-param", 7, r"param 'prefix' of cell 'write' \(PcdWriter\) "
                                              r"must stay inside the run folder"),
]


@pytest.mark.parametrize("name,kind,line,pattern", CASES, ids=[c[1] for c in CASES])
def test_check_error_located_and_explained(name, kind, line, pattern):
    with pytest.raises(GraphCheckError) as info:
        load_graph(GRAPHS / name)
    matching = [p for p in info.value.errors if p.kind == kind]
    assert matching, f"no {kind} among {info.value.problems}"
    problem = matching[0]
    assert problem.location.source.endswith(name)
    assert problem.location.line == line
    assert problem.location.column is not None
    assert re.search(pattern, problem.message), problem.message


@pytest.mark.parametrize("name,kind,line,pattern", CASES, ids=[c[1] for c in CASES])
def test_cli_check_exit_code_2_with_file_line(name, kind, line, pattern, capsys):
    assert main(["check", str(GRAPHS / name)]) == 2
    err = capsys.readouterr().err
    assert re.search(rf"{re.escape(name)}:{line}:\d+: .*{pattern}", err), err
    assert "nothing was run" in err


def test_check_reports_all_problems_with_count(capsys):
    assert main(["check", str(GRAPHS / "many_problems.yaml")]) == 2
    err = capsys.readouterr().err
    assert "must not be 0; got 0" in err
    assert "did you mean 'Print'?" in err
    assert "'counter.count' (int) cannot feed 'gate.open' (bool)" in err
    assert "cell 'gate' (Gate) has no input 'vale'; did you mean 'value'?" in err
    assert "required input 'gate.value' of Gate is not connected" in err
    assert "5 errors in" in err


def test_unused_output_is_a_warning_not_an_error(capsys):
    assert main(["check", str(GRAPHS / "unused_output.yaml")]) == 0
    captured = capsys.readouterr()
    assert re.search(r"unused_output.yaml:5:3: warning: output 'tee.value' is not "
                     r"connected", captured.err)
    assert "ok (2 cells, 1 connections, 1 warning)" in captured.out


def test_discard_silences_unused_output_warning(tmp_path):
    f = tmp_path / "g.yaml"
    f.write_text("cells:\n  c:\n    cell: Counter\n    discard: [count]\n")
    assert load_graph(f).warnings == ()


def test_discard_of_unknown_output_is_an_error(tmp_path):
    f = tmp_path / "g.yaml"
    f.write_text("cells:\n  c:\n    cell: Counter\n    discard: [cont]\n")
    with pytest.raises(GraphCheckError, match=r"'discard' names 'cont'.*did you mean "
                                              r"'count'\?"):
        load_graph(f)


def test_unknown_param_suggests_the_close_one():
    with pytest.raises(GraphCheckError, match=r"invalid_param.yaml:8:7: cell 'every' "
                                              r"\(EveryN\) has no param 'ofset'; did you "
                                              r"mean 'offset'\?"):
        load_graph(GRAPHS / "invalid_param.yaml")


def test_a_list_param_short_of_items_names_the_missing_one(tmp_path):
    f = tmp_path / "g.yaml"
    f.write_text("cells:\n  crop:\n    cell: CropBox\n    params: {min: [0, 0], "
                 "max: [1, 1, 1]}\n")
    with pytest.raises(GraphCheckError, match=r"g.yaml:4:14: param 'min' of cell 'crop' "
                                              r"\(CropBox\) lacks its item \[2\]: Lower "
                                              r"corner \(x, y, z\), metres"):
        load_graph(f)


def test_duplicate_key_is_an_error(tmp_path):
    f = tmp_path / "dup.yaml"
    f.write_text("cells:\n  a:\n    cell: Counter\n  a:\n    cell: Print\n")
    with pytest.raises(GraphCheckError, match=r"dup.yaml:4:3: duplicate key 'a' \(the first "
                                              r"one is at .*dup.yaml:2:3\)"):
        load_graph(f)


def test_missing_file_is_reported(tmp_path):
    with pytest.raises(GraphCheckError, match=r"graph file '.*nope.yaml' does not exist"):
        load_graph(tmp_path / "nope.yaml")


def test_unknown_top_level_key_suggests(tmp_path):
    f = tmp_path / "g.yaml"
    f.write_text("cels:\n  a:\n    cell: Counter\n")
    with pytest.raises(GraphCheckError) as info:
        load_graph(f)
    text = str(info.value)
    assert "g.yaml:1:1: cels: unknown key 'cels'; did you mean 'cells'?" in text
    assert "cells: Field required" in text


def test_cell_entry_needs_cell_or_graph(tmp_path):
    f = tmp_path / "g.yaml"
    f.write_text("cells:\n  a:\n    params: {x: 1}\n")
    with pytest.raises(GraphCheckError, match=r"g.yaml:2:3: cells.a: give exactly one of "
                                              r"'cell'"):
        load_graph(f)


def test_bad_connection_syntax(tmp_path):
    f = tmp_path / "g.yaml"
    f.write_text("cells:\n  c: {cell: Counter}\n  p: {cell: Print}\n"
                 "connections:\n  - c.count => p.value\n")
    with pytest.raises(GraphCheckError, match=r"g.yaml:5:5: 'c.count => p.value' is not a "
                                              r"connection; write 'src.port -> dst.port'"):
        load_graph(f)


def test_connection_to_unknown_cell_suggests(tmp_path):
    f = tmp_path / "g.yaml"
    f.write_text("cells:\n  counter: {cell: Counter}\n  p: {cell: Print}\n"
                 "connections:\n  - countr.count -> p.value\n")
    with pytest.raises(GraphCheckError, match=r"names cell 'countr', which is not in the "
                                              r"graph; did you mean 'counter'\?"):
        load_graph(f)


def test_not_a_mapping_is_reported(tmp_path):
    f = tmp_path / "g.yaml"
    f.write_text("- just\n- a list\n")
    with pytest.raises(GraphCheckError, match=r"a graph file is a mapping"):
        load_graph(f)


def test_alias_bomb_is_bounded(tmp_path):
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, 9):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]")
    lines.append("cells: {c: {cell: Counter, params: {stop: *a8}}}")
    f = tmp_path / "bomb.yaml"
    f.write_text("\n".join(lines) + "\n")
    with pytest.raises(GraphCheckError, match=r"expands to more than"):
        load_graph(f)


def test_key_named_like_a_pydantic_tag(tmp_path):
    f = tmp_path / "g.yaml"  # found by fuzzing: a top-level key 'str'
    f.write_text("str: null\n")
    with pytest.raises(GraphCheckError) as info:
        load_graph(f)
    text = str(info.value)
    assert "unknown key 'str'" in text and "cells: Field required" in text
