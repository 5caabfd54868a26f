import math

import numpy as np
import pytest

from helideck.kinematics import ExactKinematics
from helideck.params import load_preset


@pytest.fixture(scope="session")
def proto():
    return load_preset("prototype")


@pytest.fixture(scope="session")
def conv():
    return load_preset("conventional")


@pytest.fixture(scope="session")
def kin(proto):
    return ExactKinematics(proto)


@pytest.fixture(scope="session")
def kin_conv(conv):
    return ExactKinematics(conv)


@pytest.fixture(scope="session", params=["prototype", "conventional"])
def any_kin(request):
    return ExactKinematics(load_preset(request.param))


def random_workspace_poses(kin, n, seed=42, stroke=None):
    """Seeded (z, alpha, beta) uniformly over the box around the workspace, kept if reachable.

    Both signs of every angle are covered by construction (symmetric box).
    """
    from helideck.kinematics.workspace import heave_range, reachable

    rng = np.random.default_rng(seed)
    zlo, zhi = heave_range(kin, stroke)
    lim = kin.design.limits
    q = np.column_stack([
        rng.uniform(zlo, zhi, 3 * n),
        rng.uniform(-lim.roll_max_rad, lim.roll_max_rad, 3 * n),
        rng.uniform(-lim.pitch_max_rad, lim.pitch_max_rad, 3 * n),
    ])
    q = q[reachable(kin, q, stroke)][:n]
    assert q.shape[0] == n, "box too sparse for the requested sample"
    return q


def rad(d):
    return math.radians(d)


# Tests that measure time, run control loops or peers in real time, or drive a browser: `make test` runs
# them alone, after the rest has run on every core (pytest-xdist), so that no other test's load slows
# their clocks (docs/testing.md)
REALTIME_MODULES = {"test_runtime", "test_runtime_e2e", "test_drives", "test_mru_udp", "test_mru_serial",
                    "test_la23_ascii", "test_recorder", "test_console_browser", "test_console", "test_eventlog"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.stem in REALTIME_MODULES:
            item.add_marker(pytest.mark.realtime)
