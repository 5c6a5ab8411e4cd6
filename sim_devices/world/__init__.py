"""The simulated cell's world: geometry, ground truth, contact detection, and the cell factory."""

from sim_devices.world.config import WorldConfig, load_world
from sim_devices.world.world import Contact, World

__all__ = ["Contact", "World", "WorldConfig", "load_world"]
