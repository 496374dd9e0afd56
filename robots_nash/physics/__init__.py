"""MuJoCo behind the plant interface: the robot scene (``MjSpec``) and the MuJoCo plant.

Importing this package imports no MuJoCo: the plant registers here as a small factory
(:class:`MuJoCoPlantKind`) that imports :mod:`robots_nash.physics.mujoco_plant` when a plant is built.
"""
from __future__ import annotations

from ..errors import PlantUnavailable
from ..model.registry import PLANTS

__all__ = ["MuJoCoPlantKind"]


@PLANTS.register("mujoco", scaled=True, scene=True, viewer=True, max_dim=2,
                 max_dim_reason="the MuJoCo scene is 1-D or planar")
class MuJoCoPlantKind:
    """The MuJoCo plant's registry entry: builds :class:`robots_nash.physics.mujoco_plant.MuJoCoPlant`.

    Facts: ``scaled`` (positions are ``plant.scale * x + plant.offset`` metres), ``scene`` (it builds
    the scene the video and the walls read), ``viewer`` (``robots-nash watch`` shows it), ``max_dim``
    (strategies of at most 2 coordinates).
    """

    @staticmethod
    def from_scenario(n_agents: int, dim: int, options: object, dt_s: float, **scene_kwargs):
        """:func:`robots_nash.physics.mujoco_plant.make_mujoco_plant`, MuJoCo imported now.

        Raises
        ------
        PlantUnavailable
            ``import mujoco`` failed (e.g. a broken ``MUJOCO_GL``).
        """
        try:
            from .mujoco_plant import make_mujoco_plant
        except Exception as exc:  # a broken MUJOCO_GL makes `import mujoco` itself fail
            raise PlantUnavailable("a MuJoCo that imports", "import mujoco failed") from exc
        return make_mujoco_plant(n_agents, dim, options, dt_s=dt_s, **scene_kwargs)
