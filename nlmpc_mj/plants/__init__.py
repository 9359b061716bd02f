"""Plants: the simulated robot the controller drives, the exact unicycle or the MuJoCo robot.

Each is built by a factory ``factory(config) -> Plant`` looked up in :data:`PLANTS` by ``plant.type``.
"""

from __future__ import annotations

from collections.abc import Callable

from nlmpc_mj.config.schema import ExperimentConfig, PlantConfig
from nlmpc_mj.plants.base import Plant
from nlmpc_mj.registry import Registry

__all__ = ["PLANTS", "Plant", "PlantFactory", "make_plant"]

PlantFactory = Callable[[ExperimentConfig], Plant]
"""``factory(config: ExperimentConfig) -> Plant``, placed at the config's initial state."""

PLANTS: Registry[PlantFactory] = Registry("plant.type", "nlmpc_mj.plants")
"""The plants a config can name."""


def _kinematic(cfg: ExperimentConfig) -> Plant:
    from nlmpc_mj.plants.kinematic import KinematicPlant

    return KinematicPlant(cfg)


def _mujoco(cfg: ExperimentConfig) -> Plant:
    from nlmpc_mj.plants.mujoco_plant import MujocoPlant

    return MujocoPlant(cfg)


# Both plants take [plant]'s keys (PlantConfig); the mismatch keys only the MuJoCo plant applies say so
# (metadata mujoco, checked by the loader).
PLANTS.register(
    "kinematic", _kinematic, "the exact unicycle with a zero-order hold", shipped=True, config_class=PlantConfig
)
PLANTS.register("mujoco", _mujoco, "the MJCF robot in MuJoCo", shipped=True, config_class=PlantConfig)


def make_plant(cfg: ExperimentConfig) -> Plant:
    """Build the plant a config names, placed at the initial state."""
    return PLANTS.entry(cfg.plant.type).factory(cfg)
