"""Turn a typed plain function into a cell: ports from its hints, params from keyword-only args.

>>> from graphkit import cell
>>> @cell(outputs=("total",))
... def add(a: float, b: float = 0.0, *, scale: float = 1.0) -> float:
...     '''Add two numbers and scale the sum.'''
...     return (a + b) * scale
>>> [p.name for p in add.inputs], [p.name for p in add.outputs]
(['a', 'b'], ['total'])
>>> add(scale=2).process(a=1.0, b=2.0)
{'total': 6.0}

Positional-or-keyword arguments become inputs (a default makes the input optional);
keyword-only arguments become fields of the ``Params`` model (``Annotated[float,
Field(gt=0)]`` declares bounds). The return annotation gives the outputs: one type gives one
output (named ``out`` unless ``outputs=`` names it), a ``NamedTuple`` gives one output per
field, ``None`` gives none.
"""

from __future__ import annotations

import inspect
import typing
from collections.abc import Callable
from typing import Any

import pydantic

from graphkit.cell import Cell, Params
from graphkit.errors import CellDefinitionError
from graphkit.ports import Input, Output, Port


def _is_namedtuple(tp: Any) -> bool:
    return isinstance(tp, type) and issubclass(tp, tuple) and hasattr(tp, "_fields")


def _output_ports(fn: Callable, ret: Any, names: tuple[str, ...] | None) -> tuple[Port, ...]:
    if ret is None or ret is type(None):
        return ()
    if _is_namedtuple(ret):
        hints = typing.get_type_hints(ret)
        fields = ret._fields
        if names and tuple(names) != fields:
            raise CellDefinitionError(f"{fn.__name__}: outputs={names} disagrees with the "
                                      f"NamedTuple fields {fields}")
        return tuple(Output(f, hints.get(f, Any)) for f in fields)
    names = names or ("out",)
    if len(names) != 1:
        raise CellDefinitionError(f"{fn.__name__}: {len(names)} output names given but the "
                                  "return annotation is one type; return a NamedTuple")
    return (Output(names[0], ret),)


def cell(fn: Callable | None = None, *, name: str | None = None,
         outputs: tuple[str, ...] | None = None) -> Any:
    """Decorator: make a :class:`~graphkit.Cell` subclass from a typed function."""
    if fn is None:
        return lambda f: cell(f, name=name, outputs=outputs)

    sig = inspect.signature(fn)
    hints = typing.get_type_hints(fn, include_extras=True)
    in_ports: list[Port] = []
    param_fields: dict[str, Any] = {}
    for p in sig.parameters.values():
        if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            raise CellDefinitionError(f"{fn.__name__}: *args/**kwargs cannot be ports")
        tp = hints.get(p.name, Any)
        if p.kind is p.KEYWORD_ONLY:
            default = ... if p.default is p.empty else p.default
            param_fields[p.name] = (tp, default)
        elif p.default is p.empty:
            in_ports.append(Input(p.name, _strip_annotated(tp)))
        else:
            in_ports.append(Input(p.name, _strip_annotated(tp), default=p.default))
    ret = hints.get("return", Any)
    out_ports = _output_ports(fn, ret, outputs)

    params_model = pydantic.create_model(f"{fn.__name__}_Params", __base__=Params,
                                         **param_fields)
    out_names = tuple(p.name for p in out_ports)
    multi = _is_namedtuple(ret)
    single = out_names[0] if len(out_names) == 1 and not multi else None

    def process(self: Cell, **inputs: Any) -> dict[str, Any] | None:
        result = fn(**inputs, **self._param_kwargs)
        if single is not None:
            return {single: result}
        if multi:
            return dict(zip(out_names, result))
        return None

    def __init__(self: Cell, params: Any = None, **kwargs: Any) -> None:
        Cell.__init__(self, params, **kwargs)
        self._param_kwargs = {k: getattr(self.params, k) for k in param_fields}

    namespace = {
        "__doc__": fn.__doc__,
        "__module__": fn.__module__,
        "__qualname__": name or fn.__name__,
        "inputs": tuple(in_ports),
        "outputs": out_ports,
        "Params": params_model,
        "name": name or fn.__name__,
        "process": process,
        "__init__": __init__,
        "function": staticmethod(fn),
    }
    return type(name or fn.__name__, (Cell,), namespace)


def _strip_annotated(tp: Any) -> Any:
    if typing.get_origin(tp) is typing.Annotated:
        return typing.get_args(tp)[0]
    return tp
