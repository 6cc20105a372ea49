"""world/state.py: the plant's packed state read by name, as views into the array."""
import numpy as np
import pytest

from sitl_vehicle.world.plant import N_STATE
from sitl_vehicle.world.state import PlantState


def test_names_are_views_of_the_packed_state():
    x = np.arange(N_STATE, dtype=float)
    s = PlantState(x)
    assert s.position.tolist() == [0, 1, 2] and s.velocity.tolist() == [3, 4, 5]
    assert s.euler.tolist() == [6, 7, 8] and s.rates.tolist() == [9, 10, 11]
    assert s.rotor_speeds.tolist() == list(range(12, 18))
    assert (s.roll, s.pitch, s.yaw) == (6, 7, 8)
    for v in (s.position, s.velocity, s.euler, s.rates, s.rotor_speeds):
        assert np.shares_memory(v, x)           # no copy
    x[0:3] = -1.0                               # the plant moves the array in place
    assert s.position.tolist() == [-1, -1, -1]


def test_a_series_of_states_and_a_wrong_shape():
    xs = np.arange(4 * N_STATE, dtype=float).reshape(4, N_STATE)
    s = PlantState(xs)
    assert s.euler.shape == (4, 3) and (s.euler == xs[:, 6:9]).all()
    assert (s.yaw == xs[:, 8]).all()
    with pytest.raises(ValueError):
        PlantState(np.zeros(12))
