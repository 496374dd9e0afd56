"""MuJoCo behind the plant interface: the robot scene (``MjSpec``) and the MuJoCo plant.

Importing this package imports no MuJoCo: the plant registers here as a small factory
(:class:`MuJoCoPlantKind`) that imports :mod:`robots_nash.physics.mujoco_plant` when a plant is built,
and so do the robot models of ``plant.robot`` (:data:`~robots_nash.model.registry.ROBOTS`):
``point_mass`` (the default) and ``diff_drive`` (:mod:`robots_nash.physics.diff_drive`; on the ideal
plant its twin, :mod:`robots_nash.physics.unicycle_twin`).
"""
from __future__ import annotations

from ..errors import PlantUnavailable
from ..model.registry import PLANTS, ROBOTS

__all__ = ["DiffDriveRobot", "MuJoCoPlantKind", "PointMassRobot"]


@ROBOTS.register("point_mass", default=True)
class PointMassRobot:
    """The default robot: a point mass whose acceleration is the rule's ``u`` (eq. ``ad``)."""

    @staticmethod
    def mujoco(n_agents: int, dim: int, options: object, dt_s: float, **scene_kwargs):
        """:func:`robots_nash.physics.mujoco_plant.make_mujoco_plant`."""
        from .mujoco_plant import make_mujoco_plant

        return make_mujoco_plant(n_agents, dim, options, dt_s=dt_s, **scene_kwargs)


#: Floats per robot per record that a wheeled plant keeps itself (heading, two wheel speeds:
#: :class:`robots_nash.physics.wheel_step.BodyRecord`), for the scenario loader's memory check.
@ROBOTS.register("diff_drive", recorded_floats=3)
class DiffDriveRobot:
    """A differential-drive robot steered at its look-ahead point (:mod:`robots_nash.physics.diff_drive`)."""

    @staticmethod
    def mujoco(n_agents: int, dim: int, options: object, dt_s: float, **scene_kwargs):
        """:func:`robots_nash.physics.diff_drive.make_diff_drive_plant`."""
        from .diff_drive import make_diff_drive_plant

        return make_diff_drive_plant(n_agents, dim, options, dt_s=dt_s, **scene_kwargs)

    @staticmethod
    def ideal(n_agents: int, dim: int, options: object, dt_s: float):
        """The ideal twin, :class:`robots_nash.physics.unicycle_twin.UnicycleTwin` (no MuJoCo)."""
        from .unicycle_twin import UnicycleTwin

        return UnicycleTwin.from_scenario(n_agents, dim, options, dt_s)


@PLANTS.register("mujoco", scaled=True, scene=True, viewer=True, max_dim=2,
                 max_dim_reason="the MuJoCo scene is 1-D or planar")
class MuJoCoPlantKind:
    """The MuJoCo plant's registry entry: builds :class:`robots_nash.physics.mujoco_plant.MuJoCoPlant`
    (or the robot ``plant.robot`` names).

    Facts: ``scaled`` (positions are ``plant.scale * x + plant.offset`` metres), ``scene`` (it builds
    the scene the video and the walls read), ``viewer`` (``robots-nash watch`` shows it), ``max_dim``
    (strategies of at most 2 coordinates).
    """

    @staticmethod
    def from_scenario(n_agents: int, dim: int, options: object, dt_s: float, **scene_kwargs):
        """The ``mujoco`` factory of ``ROBOTS[options.robot]`` (default the point mass:
        :func:`robots_nash.physics.mujoco_plant.make_mujoco_plant`), MuJoCo imported now.

        Raises
        ------
        PlantUnavailable
            ``import mujoco`` failed (e.g. a broken ``MUJOCO_GL``).
        """
        robot = ROBOTS[getattr(options, "robot", None) or "point_mass"].cls
        try:
            from . import mujoco_plant  # noqa: F401 (imports MuJoCo)
        except Exception as exc:  # a broken MUJOCO_GL makes `import mujoco` itself fail
            raise PlantUnavailable("a MuJoCo that imports", "import mujoco failed") from exc
        return robot.mujoco(n_agents, dim, options, dt_s, **scene_kwargs)
