"""The cell contract: declarations, strict params, lifecycle, the function decorator."""

from typing import Annotated, Any, NamedTuple

import pydantic
import pytest
from pydantic import Field

from graphkit import Cell, CellDefinitionError, Input, Output, Params, cell


class Scale(Cell):
    """Multiply by a factor."""

    inputs = (Input("x", float, "value"),)
    outputs = (Output("y", float, "scaled value"),)

    class Params(Params):
        factor: float = Field(2.0, gt=0, description="multiplier")

    def process(self, x):
        return {"y": x * self.params.factor}


def test_cell_is_introspectable_without_instance():
    assert [p.name for p in Scale.inputs] == ["x"]
    assert Scale.output_port("y").type is float
    assert Scale.Params.model_fields["factor"].default == 2.0
    assert Scale.summary() == "Multiply by a factor."
    assert Scale.name == "Scale"


def test_params_are_validated_once_at_construction():
    assert Scale(factor=3).params.factor == 3
    with pytest.raises(pydantic.ValidationError, match="greater than 0"):
        Scale(factor=-1)
    with pytest.raises(pydantic.ValidationError, match="Extra inputs are not permitted"):
        Scale(facter=3)


def test_params_are_frozen():
    s = Scale()
    with pytest.raises(pydantic.ValidationError):
        s.params.factor = 5


def test_params_model_must_forbid_extra_keys():
    with pytest.raises(CellDefinitionError, match="must forbid unknown keys"):
        class Loose(Cell):
            """Loose."""

            class Params(pydantic.BaseModel):
                a: int = 1


def test_process_signature_must_match_inputs():
    with pytest.raises(CellDefinitionError, match=r"process takes \['z'\] but the declared "
                                                  r"inputs are \['x'\]"):
        class Wrong(Cell):
            """Wrong."""

            inputs = (Input("x", int),)

            def process(self, z):
                return None


def test_duplicate_port_is_refused():
    with pytest.raises(CellDefinitionError, match="input port 'x' declared twice"):
        class Twice(Cell):
            """Twice."""

            inputs = (Input("x", int), Input("x", int))

            def process(self, **kw):
                return None


def test_function_cell_ports_and_params_from_hints():
    @cell(outputs=("total",))
    def add(a: float, b: float = 1.0, *, scale: Annotated[float, Field(gt=0)] = 1.0) -> float:
        """Add and scale."""
        return (a + b) * scale

    assert [(p.name, p.type, p.required) for p in add.inputs] == [
        ("a", float, True), ("b", float, False)]
    assert add.outputs[0].name == "total" and add.outputs[0].type is float
    assert add(scale=2).process(a=1.0, b=2.0) == {"total": 6.0}
    with pytest.raises(pydantic.ValidationError):
        add(scale=0)
    assert add.summary() == "Add and scale."


def test_function_cell_named_tuple_gives_several_outputs():
    class MinMax(NamedTuple):
        low: float
        high: float

    @cell
    def bounds(values: list[float]) -> MinMax:
        """Smallest and largest value."""
        return MinMax(min(values), max(values))

    assert [p.name for p in bounds.outputs] == ["low", "high"]
    assert bounds().process(values=[3.0, 1.0, 2.0]) == {"low": 1.0, "high": 3.0}


def test_function_cell_without_return_has_no_outputs():
    seen = []

    @cell
    def sink(value: Any) -> None:
        """Remember the value."""
        seen.append(value)

    assert sink.outputs == ()
    assert sink().process(value=4) is None and seen == [4]


def test_function_cell_required_keyword_param():
    @cell
    def offset(x: int, *, by: int) -> int:
        """Add an offset."""
        return x + by

    with pytest.raises(pydantic.ValidationError, match="by"):
        offset()
    assert offset(by=3).process(x=1) == {"out": 4}
