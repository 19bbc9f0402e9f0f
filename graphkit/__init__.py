"""graphkit: typed dataflow cells wired into YAML graphs, checked before they run.

The framework knows nothing about point clouds; the cell library lives in ``cells``.
"""

from graphkit.build import load_graph
from graphkit.cell import (
    Cell,
    EndOfStream,
    Interrupted,
    Params,
    RunContext,
    Seekable,
    Signal,
    SkipIteration,
)
from graphkit.errors import (
                             CellDefinitionError,
                             CellFailure,
                             GraphCheckError,
                             GraphkitError,
                             Location,
                             Problem,
                             RegistryError,
                             UsageError,
)
from graphkit.functional import cell
from graphkit.graph import Edge, Graph, GraphBuilder, Node
from graphkit.ports import Input, Output, Port
from graphkit.registry import Registry, default_registry

__version__ = "0.1.0"

__all__ = [
    "Cell", "CellDefinitionError", "CellFailure", "Edge", "EndOfStream", "Graph",
    "GraphBuilder", "GraphCheckError", "GraphkitError", "Input", "Interrupted", "Location", "Node",
    "Output", "Params", "Port", "Problem", "Registry", "RegistryError", "RunContext",
    "Seekable", "Signal", "SkipIteration", "UsageError", "cell", "default_registry", "load_graph",
]
