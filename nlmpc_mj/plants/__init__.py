"""Plants: the simulated robot the controller drives, the exact unicycle or the MuJoCo robot."""

from __future__ import annotations

from nlmpc_mj.config.schema import ExperimentConfig
from nlmpc_mj.plants.base import Plant

__all__ = ["Plant", "make_plant"]


def make_plant(cfg: ExperimentConfig) -> Plant:
    """Build the plant a config names, placed at the initial state."""
    if cfg.plant.type == "mujoco":
        from nlmpc_mj.plants.mujoco_plant import MujocoPlant

        return MujocoPlant(cfg)
    from nlmpc_mj.plants.kinematic import KinematicPlant

    return KinematicPlant(cfg)
