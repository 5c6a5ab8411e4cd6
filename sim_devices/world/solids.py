"""The table and the test part (SPEC 6.1, 6.2) as solids, built from the world configuration."""

from __future__ import annotations

import math

import numpy as np

from protocol.rotation import rot_x, rot_z
from protocol.transforms import make_transform
from sim_devices.world.config import WorldConfig
from sim_devices.world.geometry import Annulus, Bore, Solid


def table_solids(config: WorldConfig) -> list[Solid]:
    """The table plate (top surface at table z = 0) with the bores c1 and c2 (frame: table)."""
    t = config.table
    bores = tuple(Bore(c.x, c.y, c.diameter / 2, -c.depth) for c in (t.c1, t.c2))
    return [Solid("table", Annulus(0.0, t.radius, -t.thickness, 0.0), np.eye(4), bores)]


def part_solids(config: WorldConfig) -> list[Solid]:
    """Pad, base ring (with its four holes and optional thinner segment) and cylinder (frame: part)."""
    p = config.part
    pad = Solid("pad", Annulus(0.0, p.pad_radius, 0.0, p.pad_thickness), np.eye(4))
    ring_top = p.pad_thickness + p.ring_thickness
    hole_r = p.hole_circle_diameter / 2
    holes = tuple(
        Bore(hole_r * math.cos(math.radians(a)), hole_r * math.sin(math.radians(a)), p.hole_diameter / 2)
        for a in (45.0, 135.0, 225.0, 315.0)
    )
    ring = Solid(
        "ring",
        Annulus(p.ring_inner_diameter / 2, p.ring_outer_diameter / 2, p.pad_thickness, ring_top,
                p.thin_from_deg, p.thin_to_deg, p.thinning),
        np.eye(4),
        holes,
    )
    # The cylinder stands on the ring; a tilt turns its axis about a horizontal axis through
    # the centre of its base, at azimuth cylinder_tilt_axis_deg.
    az = math.radians(p.cylinder_tilt_axis_deg)
    R = rot_z(az) @ rot_x(math.radians(p.cylinder_tilt_deg)) @ rot_z(-az)
    T_part_cylinder = make_transform(R, (0.0, 0.0, ring_top))
    r_in = p.cylinder_inner_diameter / 2
    # The tilted cylinder reaches slightly into the ring; the union hides it.
    cylinder = Solid("cylinder", Annulus(r_in, r_in + p.cylinder_wall, -1.0, p.cylinder_height), T_part_cylinder)
    return [pad, ring, cylinder]
