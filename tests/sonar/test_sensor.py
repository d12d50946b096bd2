"""The four-transducer sensor: Table 2 row by row, exact geometry, the lower-distance rule and the
wall / edge and angle targets on simulated waveforms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from forkpilot.sonar import corridor as cw
from forkpilot.sonar import evaluate as ev
from forkpilot.sonar.config import default_config
from forkpilot.sonar.echoes import DetectedEchoes
from forkpilot.sonar.sensor import SensorProcessor, edge_cross_path, wall_cross_path
from forkpilot.vehicle.spec import default_spec

CFG = default_config()
SPEC1 = ev._single_sensor_spec(default_spec())
D = SPEC1.sensors.sonar.transducer_spacing_m
C = 343.0


def _processor():
    return SensorProcessor(D, SPEC1.sensors.sonar.beam_half_angle_rad, CFG.signal, CFG.sensor)


def _detected(world, drop=()):
    """Exact echoes of a world for one sensor at the origin, as DetectedEchoes (no waveform)."""
    arr = cw.sweep_arrivals(world, (0.0, 0.0, 0.0), SPEC1, C)
    from forkpilot.sonar.signal import code_index

    rows = [(a.channel, code_index(a.emitter, CFG.signal), a.tof_s) for a in arr if (a.emitter, a.channel) not in drop]
    rows.sort()
    ch, code, tof = (np.array(v) for v in zip(*rows)) if rows else (np.zeros(0, int),) * 3
    return DetectedEchoes(ch.astype(int), code.astype(int), tof.astype(float), np.ones(len(rows)), np.full(len(rows), 30.0), np.zeros(4))


def _edge(r, ang):
    return ev._reflector_world("edge", r, ang)


def _wall(r, ang):
    return ev._reflector_world("wall", r, ang)


@settings(max_examples=30, deadline=None)
@given(r=st.floats(0.5, 4.0), deg=st.floats(-12.0, 12.0))
def test_edge_geometry_is_exact(r, deg):
    ang = math.radians(deg)
    assume(len(cw.sweep_arrivals(_edge(r, ang), (0.0, 0.0, 0.0), SPEC1, C)) == 8)  # inside every beam
    (rd,) = _processor().readings(_detected(_edge(r, ang)), C, 1)
    assert rd.kind == "edge"
    px, py = r * math.cos(ang), r * math.sin(ang)
    for end, off in ((rd.a, D), (rd.b, -D)):  # A at +d, B at -d on the lateral axis
        assert end.range_m == pytest.approx(math.hypot(px, py - off), abs=1e-9)
        assert end.theta_rad == pytest.approx(math.atan2(py - off, px), abs=1e-9)


@settings(max_examples=30, deadline=None)
@given(r=st.floats(0.5, 4.0), deg=st.floats(-12.0, 12.0))
def test_wall_geometry_is_exact(r, deg):
    ang = math.radians(deg)
    assume(len(cw.sweep_arrivals(_wall(r, ang), (0.0, 0.0, 0.0), SPEC1, C)) == 8)
    (rd,) = _processor().readings(_detected(_wall(r, ang)), C, 1)
    assert rd.kind == "wall"
    for end, off in ((rd.a, D), (rd.b, -D)):
        # distance of the plane from the end point, and its normal (the same from A and B)
        assert end.range_m == pytest.approx(r - off * math.sin(ang), abs=1e-9)
        assert end.theta_rad == pytest.approx(ang, abs=1e-9)


def test_cross_path_predictions_closed_form():
    # an edge on the axis at 2 m: both monostatic paths 2·sqrt(4 + (1.5d)²), crossed = their mean
    l = 2 * math.hypot(2.0, 1.5 * D)
    assert edge_cross_path(l, l) == pytest.approx(l)
    # a wall at 2 m normal to the axis: image source at 4 m, crossed = sqrt((3d)² + 16)
    assert wall_cross_path(4.0, 4.0, 3 * D) == pytest.approx(math.hypot(3 * D, 4.0))


@pytest.mark.parametrize(
    "drop, has_theta_a, has_theta_b, kind",
    [
        ((), True, True, "edge"),  # Yes Yes Yes: r_A θ_A r_B θ_B and type
        (((0, 3), (3, 0)), True, True, "unknown"),  # Yes Yes No: no type
        (((0, 1), (3, 1)), False, True, "unknown"),  # R1-R2 No, R3-R4 Yes: r_A r_B θ_B
        (((3, 2), (0, 2)), True, False, "unknown"),  # R1-R2 Yes, R3-R4 No: r_A θ_A r_B
        (((0, 1), (3, 1), (3, 2), (0, 2)), False, False, "unknown"),  # No No: r_A and r_B
    ],
)
def test_table2_rows(drop, has_theta_a, has_theta_b, kind):
    r, ang = 2.0, math.radians(5.0)
    (rd,) = _processor().readings(_detected(_edge(r, ang), drop), C, 1)
    assert math.isfinite(rd.r_a_m) and math.isfinite(rd.r_b_m)
    assert (rd.a.theta_rad is not None) == has_theta_a
    assert (rd.b.theta_rad is not None) == has_theta_b
    assert rd.kind == kind
    assert rd.a.confirmed == has_theta_a and rd.b.confirmed == has_theta_b


def test_discrepancy_takes_the_lower_distance():
    """R2 hears a nearer reflector than R1 (no correspondence): the end takes the lower distance."""
    det = _detected(_edge(2.0, 0.0), drop=((0, 1),))
    # add a bistatic R1->R2 echo 10 cm nearer than R1's own (beyond the grouping tolerance)
    l11 = float(det.tof_s[(det.channel == 0) & (det.code == 0)][0]) * C
    extra = (l11 - 0.10) / C
    det2 = DetectedEchoes(np.append(det.channel, 1), np.append(det.code, 0), np.append(det.tof_s, extra), np.ones(len(det) + 1), np.full(len(det) + 1, 30.0), det.blind_s)
    (rd,) = _processor().readings(det2, C, 1)
    assert rd.a.theta_rad is None and not rd.a.confirmed
    assert rd.a.range_m == pytest.approx(0.5 * (l11 - 0.10), abs=1e-9)


def test_no_echo_means_no_reading():
    assert _processor().readings(_detected(cw.World((), ())), C, 1) == []


@pytest.mark.slow
def test_classification_and_angle_targets_on_waveforms():
    """Issue targets on synthesised waveforms (weakest echo at 20 dB): wall / edge >= 95% correct
    over 0.5-4 m and ±12°, listening-angle std <= 0.5°."""
    trials = ev.single_sensor_trials(np.random.default_rng(11), 160, 20.0)
    rate = ev.classification_rate(trials)
    assert rate["wall"]["correct"] >= 0.95 and rate["edge"]["correct"] >= 0.95
    a = ev.angle_stats(trials, D)
    assert a["n"] >= 250
    assert a["std_deg"] <= 0.5


def test_two_reflectors_give_two_readings_nearest_first():
    world = cw.World((), ((1.5, 0.1), (3.0, -0.25)))
    rds = _processor().readings(_detected(world), C, 1)
    assert [r.kind for r in rds] == ["edge", "edge"]
    for rd, (px, py) in zip(rds, ((1.5, 0.1), (3.0, -0.25))):
        assert rd.a.range_m == pytest.approx(math.hypot(px, py - D), abs=1e-9)
        assert rd.b.theta_rad == pytest.approx(math.atan2(py + D, px), abs=1e-9)
