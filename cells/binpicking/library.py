"""The bin-picking model library: the models to recognize, from a model database or a
named model set, the same every frame."""

from __future__ import annotations

from typing import Any

from pydantic import Field

from cells.models.modelset import ModelSet
from graphkit import Cell, Output, Params, Seekable


class ModelLibrary(Cell, Seekable):
    """The models to recognize, from a model database file or the simulator's parts;
    the same model set every frame (its feature cache lives for the run)."""

    outputs = (Output("models", ModelSet, "the models and the database that keeps their "
                      "features"),)

    class Params(Params):
        db: str = Field("sim:bin_parts", description="Path of a model database "
                        "(graphkit models add …), or 'sim:bin_parts' for the simulator's "
                        "parts sampled at 'resolution'.")
        names: list[str] | None = Field(None, description="Only these models (default "
                                        "all in the database).")
        resolution: float = Field(0.003, gt=0, description="Sampling of the simulator's "
                                  "parts, m.")

    def start(self) -> None:
        from cells.models.sets import model_set_names, named_model_set
        if self.params.db in model_set_names():
            models, db = named_model_set(self.params.db, self.params.resolution), None
        else:
            from cells.models.db import ModelDB
            db = ModelDB(self.params.db, create=False)
            models = [db.get(n) for n in (self.params.names or db.names())]
            if not models:
                raise ValueError(f"{self.params.db}: the database holds no models")
        if self.params.names and db is None:
            known = {m.name for m in models}
            missing = set(self.params.names) - known
            if missing:
                raise ValueError(f"no simulated part {sorted(missing)}; parts: "
                                 f"{sorted(known)}")
            models = [m for m in models if m.name in self.params.names]
        self._set = ModelSet(models, db)

    def process(self) -> dict[str, Any]:
        return {"models": self._set}

    def frame_count(self) -> None:
        """No count: the same model set at every frame, for as long as the run goes."""
        return

    def seek(self, index: int) -> None:
        """Nothing to move to: frame ``index`` has the same models as every other."""

    def stop(self) -> None:
        if getattr(self, "_set", None) is not None and self._set.db is not None:
            self._set.db.close()
