"""Parameter records, presets and the design schema."""

import dataclasses
import math

import numpy as np
import pytest

from helideck.errors import ConfigError, ParameterError
from helideck.params import Geometry, Limits, Orientation, available_presets, design_from_mapping, load_preset


def _mapping(**over):
    m = {
        "name": "t",
        "geometry": {"base_radius_m": 0.5, "platform_radius_m": 0.5, "home_height_m": 0.6, "theta_deg": 60.0,
                     "orientation": "helideck"},
        "limits": {"retracted_length_m": 0.45, "stroke_m": 0.3, "usable_stroke_m": 0.27},
    }
    for path, v in over.items():
        sec, key = path.split("__")
        m[sec][key] = v
    return m


def test_presets_values_from_thesis(proto, conv):
    assert set(available_presets()) >= {"prototype", "conventional"}
    g, lim = proto.geometry, proto.limits
    # Annex B: H = h = 0.5013 m, p = 0.6131 m, theta = 60 deg; LA23 0.30 m; 0.27 m workspace; +-15 deg
    assert (g.base_radius_m, g.platform_radius_m, g.home_height_m) == (0.5013, 0.5013, 0.6131)
    assert math.isclose(g.theta_rad, math.pi / 3)
    assert (lim.stroke_m, lim.usable_stroke_m) == (0.30, 0.27)
    assert math.isclose(lim.roll_max_rad, math.radians(15)) and math.isclose(lim.pitch_max_rad, math.radians(15))
    assert math.isclose(lim.mid_stroke_length_m, 0.6131)  # home at mid-stroke (§5.6)
    assert g.orientation is Orientation.HELIDECK and conv.geometry.orientation is Orientation.RADIAL
    assert conv.geometry.base_radius_m == g.base_radius_m


def test_joint_layout_matches_eq_4_8(proto):
    g = proto.geometry
    H, th = g.base_radius_m, g.theta_rad
    assert g.a_B[1] == pytest.approx([-H * math.cos(th), -H * math.sin(th), 0])
    assert g.a_B[2] == pytest.approx([-H * math.cos(th), H * math.sin(th), 0])
    # §4.1: axes at A2, A3 parallel to x, axis at A1 along y
    assert g.u_B == pytest.approx(np.array([[0, 1, 0], [1, 0, 0], [-1, 0, 0]]), abs=1e-15)


def test_radial_axes_are_tangent(conv):
    g = conv.geometry
    for a, u in zip(g.a_B, g.u_B):
        assert abs(a @ u) < 1e-12  # tangent to the base circle


def test_records_are_frozen(proto):
    with pytest.raises(dataclasses.FrozenInstanceError):
        proto.geometry.base_radius_m = 1.0  # type: ignore[misc]
    g2 = dataclasses.replace(proto.geometry, base_radius_m=0.6)
    assert g2.base_radius_m == 0.6 and proto.geometry.base_radius_m == 0.5013


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(base_radius_m=0.0), "base_radius_m"),
        (dict(base_radius_m=-1.0), "base_radius_m"),
        (dict(platform_radius_m=float("nan")), "platform_radius_m"),
        (dict(home_height_m=float("inf")), "home_height_m"),
        (dict(theta_rad=2.0), "theta_rad"),
    ],
)
def test_geometry_rejects(kwargs, name):
    base = dict(base_radius_m=0.5, platform_radius_m=0.5, home_height_m=0.6)
    base.update(kwargs)
    with pytest.raises(ParameterError) as e:
        Geometry(**base)
    assert name in str(e.value) and "must be" in str(e.value)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(stroke_m=-0.3), "stroke_m"),
        (dict(usable_stroke_m=0.4), "usable_stroke_m"),
        (dict(retracted_length_m=0.0), "retracted_length_m"),
        (dict(roll_max_rad=2.0), "roll_max_rad"),
    ],
)
def test_limits_rejects(kwargs, name):
    base = dict(retracted_length_m=0.45, stroke_m=0.3, usable_stroke_m=0.27)
    base.update(kwargs)
    with pytest.raises(ParameterError) as e:
        Limits(**base)
    assert name in str(e.value)


def test_schema_accepts_and_converts_degrees():
    d = design_from_mapping(_mapping(geometry__theta_deg=55.0))
    assert math.isclose(d.geometry.theta_rad, math.radians(55.0))


@pytest.mark.parametrize(
    "over, key",
    [
        ({"geometry__bogus": 1}, "geometry.bogus"),
        ({"limits__stroke_m": -0.3}, "limits.stroke_m"),
        ({"geometry__base_radius_m": 0.0}, "geometry.base_radius_m"),
        ({"geometry__orientation": "sideways"}, "geometry.orientation"),
        ({"limits__usable_stroke_m": 0.5}, "limits"),
        ({"geometry__home_height_m": "tall"}, "geometry.home_height_m"),
    ],
)
def test_schema_errors_name_the_key(over, key):
    with pytest.raises(ConfigError) as e:
        design_from_mapping(_mapping(**over))
    assert str(e.value).startswith(key)


def test_schema_missing_section():
    m = _mapping()
    del m["limits"]
    with pytest.raises(ConfigError, match="limits"):
        design_from_mapping(m)


def test_unknown_preset():
    with pytest.raises(ConfigError, match="prototype"):
        load_preset("nope")
