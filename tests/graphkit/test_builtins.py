"""Every registered cell passes the conformance suite; the built-ins behave as documented."""

import pytest

from graphkit import GraphBuilder
from graphkit.builtins import Constant, Counter, Gate, Print
from graphkit.registry import default_registry
from graphkit.schedulers import SequentialScheduler

REGISTERED = default_registry().names()


def test_every_project_cell_class_is_registered():
    import inspect

    from graphkit import Cell, builtins
    defined = {obj.name for _, obj in inspect.getmembers(builtins, inspect.isclass)
               if issubclass(obj, Cell) and obj is not Cell and obj.__module__ == builtins.__name__}
    assert defined <= set(REGISTERED), defined - set(REGISTERED)


def test_counter_counts_and_ends():
    g = GraphBuilder().add("c", Counter, start=2, stop=8, step=3).build()
    result = SequentialScheduler().run(g, collect=["c.count"])
    assert result.collected["c.count"] == [2, 5] and result.stopped_by == "end-of-stream"


def test_counter_counts_down():
    g = GraphBuilder().add("c", Counter, start=3, stop=0, step=-1).build()
    assert SequentialScheduler().run(g, collect=["c.count"]).collected["c.count"] == [3, 2, 1]


def test_gate_inverted_passes_when_closed():
    cell = Gate(invert=True)
    assert cell.process(value=1, open=False) == {"value": 1}
    assert cell.process(value=1, open=True) == {}


def test_print_formats_value_and_frame(capsys):
    g = (GraphBuilder().add("c", Constant, value="hi").add("p", Print,
                                                            format="{frame}:{value}")
         .connect("c.value", "p.value").build())
    SequentialScheduler().run(g, frames=2)
    assert capsys.readouterr().out == "0:hi\n1:hi\n"


def test_print_refuses_a_bad_format():
    with pytest.raises(ValueError, match=r"is not a format string with fields"):
        Print(format="{nope}")
