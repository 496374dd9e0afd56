"""The flat module names of robots_nash 0.1 (``robots_nash.games``, ``robots_nash.simulate``, ...),
kept importable after the package was split into layers.

``import robots_nash.games`` gives the very module object ``robots_nash.model.games`` (no copy,
no second definition), so old scripts, pickles and ``isinstance`` checks keep working.
"""
from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys

__all__ = ["MOVED", "install"]

#: Old name (below ``robots_nash``) -> where the module lives now.
MOVED = {
    "games": "model.games", "graphs": "model.graphs", "nash": "model.nash", "theory": "model.theory",
    "rule": "model.rule", "communication": "model.communication", "network": "model.network",
    "compiled": "model.compiled", "plant": "sim.plant", "record": "sim.record", "simulate": "sim.simulation",
    "scene": "physics.scene", "mujoco_plant": "physics.mujoco_plant", "video": "render.video",
    "video_overlay": "render.overlay", "glbackend": "render.glbackend", "cli": "app.cli",
    "outputs": "app.outputs", "plots": "app.plots", "tables": "app.tables", "sweep": "app.sweep",
    "bench": "app.bench", "config": "app.config", "config.schema": "app.config.schema",
    "config.loading": "app.config.loading", "config.setup": "app.config.setup",
}


class _Alias(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds ``robots_nash.<old>`` and loads it as the module at its new place."""

    def find_spec(self, fullname, path=None, target=None):
        head, _, rest = fullname.partition(".")
        if head != "robots_nash" or rest not in MOVED:
            return None
        return importlib.util.spec_from_loader(fullname, self)

    def create_module(self, spec):
        module = importlib.import_module("robots_nash." + MOVED[spec.name.partition(".")[2]])
        self._own_spec = module.__spec__  # the import system overwrites it next; put it back
        return module

    def exec_module(self, module):
        """Nothing to run (the module ran at its new name); its own ``__spec__`` is restored."""
        module.__spec__ = self._own_spec


def install() -> None:
    """Put the alias finder on ``sys.meta_path`` once."""
    if not any(isinstance(f, _Alias) for f in sys.meta_path):
        sys.meta_path.insert(0, _Alias())  # before the path finder, which would load a second copy
