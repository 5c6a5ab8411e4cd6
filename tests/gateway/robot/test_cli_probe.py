"""`gateway robot probe` end to end (subprocess-free: main() with captured stdout)."""

from __future__ import annotations

import json
import math

import pytest

from gateway.cli.main import main
from gateway.cli.robot import at960_noise_sigma_mm, parse_approach

#: Bound of the measured tip-centre error: one 0.05 mm probing step of overtravel plus 4 sigma of
#: the 3D tracker noise (AT960 MPE U = 15 um + 6 um/m at 2.5 m as 2 sigma per axis, a fast
#: stationary result 1.6x noisier, and 0.01 deg orientation MPE over the 130 mm T-Mac -> tip lever).
SIGMA_AXIS = math.hypot(1.6 * at960_noise_sigma_mm(2500.0), 1.6 * math.radians(0.01) / 2 * 130.0)
TIP_TOLERANCE = 0.05 + 4 * math.sqrt(3) * SIGMA_AXIS
SURFACE_TOLERANCE = 0.05 + 4 * SIGMA_AXIS


@pytest.mark.parametrize("io", ["modbus", "canopen"])
def test_probe_prints_measured_tip_next_to_ground_truth(io, capsys):
    code = main(["robot", "probe", "--x", "100", "--y", "-100", "--z", "0", "--approach=-z", "--io", io,
                 "--time-scale", "10"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0 and doc["touched"] and doc["ground_truth"]["surface"] == "table"
    # measured tip centre = true centre at the touch (<= one 0.05 mm step) + tracker noise (a few um)
    assert doc["tip_centre_error_mm"] < TIP_TOLERANCE
    assert abs(doc["measured_surface_offset_mm"]) < SURFACE_TOLERANCE
    assert abs(doc["measured_contact_in_frame"][2]) < SURFACE_TOLERANCE


def test_probe_cylinder_wall_of_deviating_part(capsys):
    code = main(["robot", "probe", "--frame", "part", "--x", "30", "--y", "0", "--z", "15", "--approach=+x",
                 "--world", "deviating", "--io", "virtual", "--time-scale", "10"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0 and doc["ground_truth"]["surface"] == "cylinder"
    # inside diameter 59.6 (not 60): the wall is met near x = 29.8 (tilt 1.2 deg moves it by ~0.1 mm here)
    assert 29.6 < doc["measured_contact_in_frame"][0] < 30.0


def test_bad_approach_is_a_clear_one_line_error(capsys):
    code = main(["robot", "probe", "--x", "0", "--y", "0", "--z", "0", "--approach", "down"])
    assert code == 2
    assert "--approach 'down'" in capsys.readouterr().err
    assert parse_approach("+y").tolist() == [0.0, 1.0, 0.0]
    assert parse_approach("1,1,0") == pytest.approx([2**-0.5, 2**-0.5, 0.0])
