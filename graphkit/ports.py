"""Port declarations and the static type rule used to check connections before a run.

A port is a named, typed slot on a cell. Types are ordinary Python annotations: classes,
``X | None``, ``list[int]``, ``typing.Any``. :func:`type_fits` decides whether a value
declared as one type may feed a port declared as another; :func:`type_name` prints them.
"""

from __future__ import annotations

import types
import typing
from dataclasses import dataclass, field
from typing import Any

_REQUIRED = object()


@dataclass(frozen=True)
class Port:
    """One input or output of a cell.

    Parameters
    ----------
    name : str
        Identifier used in graph files (``cell.name``) and as the keyword of ``process``.
    type : type
        The Python type of the values carried; ``typing.Any`` accepts everything.
    doc : str
        One line for ``graphkit inspect``; say the shape, dtype and units.
    required : bool
        Inputs only: a required input must be connected, and the cell is not run in an
        iteration where its value is absent (for example behind a closed Gate).
    default : Any
        Inputs only: the value passed when an optional input is unconnected or absent.
    """

    name: str
    type: Any = Any
    doc: str = ""
    required: bool = True
    default: Any = None
    kind: str = field(default="input", compare=False)

    def describe(self) -> str:
        """A one-line description: ``name: Type  (optional, default=…) — doc``."""
        extra = ""
        if self.kind == "input" and not self.required:
            extra = f"  (optional, default={self.default!r})"
        doc = f" — {self.doc}" if self.doc else ""
        return f"{self.name}: {type_name(self.type)}{extra}{doc}"


def Input(name: str, type: Any = Any, doc: str = "", *, required: bool | None = None,
          default: Any = _REQUIRED) -> Port:
    """Declare an input. Giving a ``default`` makes it optional unless ``required=True``."""
    if required is None:
        required = default is _REQUIRED
    return Port(name, type, doc, required, None if default is _REQUIRED else default,
                kind="input")


def Output(name: str, type: Any = Any, doc: str = "") -> Port:
    """Declare an output."""
    return Port(name, type, doc, True, None, kind="output")


def type_name(tp: Any) -> str:
    """Readable name of an annotation: ``PointCloud``, ``int | None``, ``list[float]``."""
    if tp is Any:
        return "Any"
    if tp is type(None):
        return "None"
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return " | ".join(type_name(a) for a in typing.get_args(tp))
    if origin is not None:
        args = ", ".join(type_name(a) for a in typing.get_args(tp))
        base = getattr(origin, "__name__", str(origin))
        return f"{base}[{args}]"
    if isinstance(tp, type):
        return tp.__name__
    return str(tp)


def _union_members(tp: Any) -> tuple[Any, ...]:
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        return typing.get_args(tp)
    return (tp,)


def _class_fits(src: type, dst: type) -> bool:
    if dst is object:
        return True
    if dst is float and src in (int, bool):
        return True  # the numeric tower of PEP 484
    if dst is complex and src in (int, float, bool):
        return True
    try:
        return issubclass(src, dst)
    except TypeError:
        return False


def type_fits(src: Any, dst: Any) -> bool:
    """Whether a value declared as ``src`` may always be passed to a port declared ``dst``.

    Rules: ``Any`` on either side fits (it opts out of checking); a union fits when every
    member fits some member of the destination; a generic ``C[A]`` fits ``D[B]`` when ``C``
    fits ``D`` and the arguments fit pairwise (a bare ``D`` accepts any ``C[...]``); int
    fits float.
    """
    if src is Any or dst is Any:
        return True
    dst_members = _union_members(dst)
    src_members = _union_members(src)
    if len(src_members) > 1:
        return all(type_fits(s, dst) for s in src_members)
    if len(dst_members) > 1:
        return any(type_fits(src, d) for d in dst_members)
    src_origin, dst_origin = typing.get_origin(src), typing.get_origin(dst)
    src_cls = src_origin or src
    dst_cls = dst_origin or dst
    if src is type(None) or dst is type(None):
        return src is dst
    if not (isinstance(src_cls, type) and isinstance(dst_cls, type)):
        return src == dst
    if not _class_fits(src_cls, dst_cls):
        return False
    dst_args = typing.get_args(dst) if dst_origin else ()
    if not dst_args:
        return True
    src_args = typing.get_args(src) if src_origin else ()
    if not src_args:
        return False  # a bare list does not promise list[int]
    if len(src_args) != len(dst_args):
        return dst_args[-1:] == (Ellipsis,) or src_args[-1:] == (Ellipsis,)
    return all(a is Ellipsis or b is Ellipsis or type_fits(a, b)
               for a, b in zip(src_args, dst_args))
