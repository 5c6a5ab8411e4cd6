"""`gateway robot probe` end to end (subprocess-free: main() with captured stdout)."""

from __future__ import annotations

import json
import math

import pytest

from gateway.cli.main import main
from gateway.cli.robot import at960_noise_sigma_mm, parse_approach
from gateway.robot.latch import DEFAULT_LATCH_UNCERTAINTY_MM

#: Bound of the measured tip-centre error: 4 sigma of the touch latch along the approach (its standard
#: uncertainty once the mean offset is taken off, 0.0146 mm) and of the 3D tracker noise (AT960 MPE
#: U = 15 um + 6 um/m at 2.5 m as 2 sigma per axis, a fast stationary result 1.6x noisier, and
#: 0.01 deg orientation MPE over the 130 mm T-Mac -> tip lever).
SIGMA_AXIS = math.hypot(1.6 * at960_noise_sigma_mm(2500.0), 1.6 * math.radians(0.01) / 2 * 130.0)
TIP_TOLERANCE = 4 * math.sqrt(DEFAULT_LATCH_UNCERTAINTY_MM**2 + 3 * SIGMA_AXIS**2)
SURFACE_TOLERANCE = 4 * math.hypot(DEFAULT_LATCH_UNCERTAINTY_MM, SIGMA_AXIS)


@pytest.mark.parametrize("io", ["modbus", "canopen"])
def test_probe_prints_measured_tip_next_to_ground_truth(io, capsys):
    code = main(["robot", "probe", "--x", "100", "--y", "-100", "--z", "0", "--approach=-z", "--io", io,
                 "--time-scale", "10"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0 and doc["touched"] and doc["ground_truth"]["surface"] == "table"
    # measured tip centre = true centre at the touch + the latch's residual error + tracker noise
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


def test_probe_surface_offset_is_unbiased_over_30_probes(capsys):
    """The reported tip centre is the ball centre at the touch (the overtravel from the touch TCP, the
    latch less its mean offset, taken off as the cycles do): over 30 probes (30 seeds, 30 table points
    on a 230 mm circle, clear of the part and the bores) the mean signed surface offset lies within
    three standard errors of zero. The resting centre (before the correction: the robot stops where
    it latched) sits past the surface: its mean is biased by the 0.031 mm latch offset."""
    offsets, resting = [], []
    for k in range(30):
        angle = 2 * math.pi * k / 30
        code = main(["robot", "probe", "--x", f"{230 * math.cos(angle):.3f}", "--y", f"{230 * math.sin(angle):.3f}",
                     "--z", "0", "--approach=-z", "--io", "virtual", "--tracker-mode", "standard", "--seed", str(k)])
        doc = json.loads(capsys.readouterr().out)
        assert code == 0 and doc["touched"] and doc["ground_truth"]["surface"] == "table"
        offsets.append(doc["measured_surface_offset_mm"])
        # the same probe without the correction: the resting centre's height above the table plane
        resting.append(doc["measured_surface_offset_mm"] + doc["measured"]["overtravel_robot_mm"][2])
    mean = sum(offsets) / len(offsets)
    std = math.sqrt(sum((o - mean) ** 2 for o in offsets) / (len(offsets) - 1))
    standard_error = std / math.sqrt(len(offsets))
    resting_mean = sum(resting) / len(resting)
    print(f"30 probes: surface offset mean {mean:+.4f} mm, standard error {standard_error:.4f} mm, "
          f"t = {mean / standard_error:+.2f}; resting centres {resting_mean:+.4f} mm")
    assert abs(mean) < 3 * standard_error, (mean, standard_error)
    resting_mean = sum(resting) / len(resting)
    assert resting_mean < -3 * standard_error  # the uncorrected centres are biased into the surface
