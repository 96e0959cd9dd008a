"""Training-set diagnostics: how many times a video's answers go round per walk-around."""

import numpy as np
from scipy.spatial.transform import Rotation

from vpdr.geometry import look_at
from vpdr.train.monitor import winding


def walkaround(azimuth_deg, elevation_deg=20.0, radius=3.0):
    """(N, 3, 3) world-to-camera rotations of cameras at these azimuths looking at the origin."""
    a, e = np.radians(azimuth_deg), np.radians(elevation_deg)
    eye = radius * np.stack([np.cos(a) * np.cos(e), np.sin(a) * np.cos(e), np.full_like(a, np.sin(e))], -1)
    return look_at(eye, np.zeros_like(eye))[0]


def test_winding_counts_turns_of_the_answers_in_any_gauge():
    rng = np.random.default_rng(0)
    az = np.linspace(0.0, 320.0, 40)  # a walk-around that does not close, as the generator's
    R = walkaround(az)
    gauge = Rotation.random(random_state=1).as_matrix()  # the network's frame is not the store's
    noise = Rotation.from_rotvec(rng.normal(0.0, np.radians(4.0), (40, 3))).as_matrix()
    once = walkaround(az) @ gauge @ noise
    twice = walkaround(2.0 * az) @ gauge @ noise  # each half answered as the whole
    mirrored = walkaround(-az) @ gauge  # the other way round: still once
    still = walkaround(np.full(40, 30.0)) @ noise  # one answer for every view
    assert winding(R, once)[0] == 1 and winding(R, once)[1] > 0.9
    assert winding(R, twice)[0] == 2
    assert winding(R, mirrored)[0] == 1
    assert winding(R, still)[0] == 0
    # 6 of 40 frames answered half a turn about the vertical off: still once round
    flipped = once.copy()
    half = Rotation.from_euler("z", 180.0, degrees=True).as_matrix()
    flipped[::7] = walkaround(az[::7] + 180.0) @ gauge
    assert winding(R, flipped)[0] == 1
    # the store's own gauge does not matter either
    assert winding(R @ half @ gauge.T, once)[0] == 1
