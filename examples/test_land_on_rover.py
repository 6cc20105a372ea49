"""Landing on the moving rover, as a user's mission test (the `sitl` fixture of the
ehgo-sitl package: a seeded stack of its own, torn down afterwards)."""
import pytest


@pytest.mark.sitl(seed=1)
def test_lands_on_the_moving_rover(sitl):
    sitl.rover_path("figure8", speed_mps=0.3, size_m=1.2)
    hover = sitl.takeoff(1.5)
    assert abs(hover.altitude_m - 1.5) < 0.03
    sitl.goto(0.5, 0.5, -1.5)
    touchdown = sitl.land_on_rover(timeout_s=120)        # vehicle time
    assert touchdown.horizontal_m < 0.05, touchdown.text
    sitl.wait_until(disarmed=True, timeout_s=10)


@pytest.mark.sitl(seed=1)
def test_the_shipped_mission_file_passes(sitl):
    result = sitl.run_mission("land_on_rover")           # configs/missions/land_on_rover.toml
    assert result.passed and result.touchdown_error_m is not None, result
