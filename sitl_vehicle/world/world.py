"""The drone's simulated world, the same for both runners: the plant at the physics
rate (plant.py, eqs. (1)-(16) with contact), the rover's platform (a scripted path, or
the rover process's truth over zenoh: rover.EXTERNAL), the motion-capture emulators
(mocap.py) and the attitude estimate and IMU acceleration that PX4's EKF would hand
the controller. Pure: a random generator in, measurements out; the caller moves them
to the flight core (directly in the lockstep runner, over zenoh and MAVLink in the
processes)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from sitl_vehicle.config import DisturbanceParams, VehicleParams
from sitl_vehicle.config import MocapFaults
from sitl_vehicle.world.mocap import MocapEmulator
from sitl_vehicle.world.plant import N_CS, N_STATE, make_plant, plant_advance
from sitl_vehicle.world.state import PlantState


@dataclass(frozen=True)
class SensorModel:
    """The attitude estimate (noise and bias, deg) and the IMU acceleration (NED,
    noise per tick and bias, m/s^2) the autopilot is given."""
    attitude_std_deg: float = 0.0
    attitude_bias_deg: tuple = (0.0, 0.0, 0.0)
    accel_std_mps2: float = 0.0
    accel_bias_mps2: tuple = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class WorldSetup:
    vehicle: VehicleParams
    disturbance: DisturbanceParams
    platform_z_m: float
    platform_half_size_m: float
    initial_position_ned_m: tuple
    initial_euler_deg: tuple
    airborne: bool
    mocap: MocapFaults
    mocap_rate_hz: float
    sensors: SensorModel
    control_hz: int
    physics_hz: int


Z_BATCH = 6 * 500          # the sensors' standard normals drawn at once (500 ticks)


@njit(cache=True)
def _sensed(x, att_bias, att_std, v_prev, dt, acc_bias, acc_std, z, j, eul, acc) -> None:
    """DroneWorld.sense's arithmetic into eul and acc: the attitude (x's Euler angles
    + bias + noise) and the acceleration ((v - v_prev) / dt + bias + noise); v_prev
    moves on to v. The noise is numpy's rng.normal(0, std, 3), 0 + std * z, of the
    standard normals z[j:j + 3] (attitude) and z[j + 3:j + 6] (acceleration). (Arrays
    made here would cost more to hand back than the sums.)"""
    for i in range(3):
        eul[i] = x[6 + i] + att_bias[i] + (0.0 + att_std * z[j + i])
        acc[i] = (x[3 + i] - v_prev[i]) / dt + acc_bias[i] + (0.0 + acc_std * z[j + 3 + i])
        v_prev[i] = x[3 + i]


@njit(cache=True)
def _all_finite(x) -> bool:
    """np.isfinite(x).all(), without the temporary."""
    for v in x:
        if not math.isfinite(v):
            return False
    return True


class DroneWorld:
    def __init__(self, setup: WorldSetup, rng: np.random.Generator,
                 mocap_rng: np.random.Generator, rover_code: int, rover_params: np.ndarray):
        self.setup = setup
        v = setup.vehicle
        self.plant = make_plant(v, setup.disturbance, setup.platform_z_m,
                                setup.platform_half_size_m)
        self.rng = rng
        self.rover_code, self.rover_params = rover_code, rover_params
        self.dt = 1.0 / setup.control_hz
        self.tpc = setup.physics_hz // setup.control_hz
        self.h = 1.0 / setup.physics_hz
        self.x = np.zeros(N_STATE)      # the plant's state, in place for its whole life
        self.state = PlantState(self.x)  # the same, read by name
        self.x[0:3] = setup.initial_position_ned_m
        self.x[6:9] = np.radians(setup.initial_euler_deg)
        self.cs = np.zeros(N_CS)
        if setup.airborne:
            self.x[12:18] = v.hover_speed_radps
        else:
            self.cs[0] = 1.0
        self._v_prev = self.x[3:6].copy()
        self.emulator = MocapEmulator(setup.mocap, mocap_rng)
        self.mocap_every = max(1, int(round(setup.control_hz / setup.mocap_rate_hz)))
        s = setup.sensors
        self._att_bias = np.radians(s.attitude_bias_deg)
        self._att_std = math.radians(s.attitude_std_deg)
        self._acc_bias = np.asarray(s.accel_bias_mps2, float)
        self._acc_std = float(s.accel_std_mps2)
        self._z, self._zi = np.empty(Z_BATCH), Z_BATCH     # sense's normals, drawn ahead
        self.battery_j = 0.0
        # the battery drained (battery_j) as the plant advances: for the telemetry of the
        # processes; the lockstep runner reads no battery and turns it off (two numpy
        # calls a tick)
        self.battery_on = True

    def sense(self) -> tuple[np.ndarray, np.ndarray]:
        """The attitude estimate now and the IMU's acceleration over the last period."""
        # the generator's only draws are these, six standard normals a tick, so they
        # are drawn Z_BATCH at a time: the same numbers, in the same order
        j = self._zi
        if j + 6 > Z_BATCH:
            self._z, j = self.rng.standard_normal(Z_BATCH), 0
        self._zi = j + 6
        eul, acc = np.empty(3), np.empty(3)
        _sensed(self.x, self._att_bias, self._att_std, self._v_prev, self.dt, self._acc_bias,
                self._acc_std, self._z, j, eul, acc)
        return eul, acc

    def capture(self, k: int, t: float) -> None:
        """Motion capture of the drone at tick k, at the emulator's rate."""
        if k % self.mocap_every == 0:
            self.emulator.capture(t, self.x[0:3], self.x[6:9])

    def advance(self, w_des: np.ndarray, t: float) -> bool:
        """The plant over one control period under the rotor commands. False (and the
        drone put back on the ground) if it diverged."""
        plant_advance(self.x, self.cs, w_des, t, self.tpc, self.h, self.plant.pp,
                      self.plant.alloc, self.plant.dist, self.plant.gusts, self.rover_code,
                      self.rover_params)
        if self.battery_on:
            # (x ** 3).sum(), as the ufuncs themselves: the same reduction, no wrapper
            self.battery_j += \
                float(np.add.reduce(np.power(self.x[12:18], 3))) * 1.2e-7 * self.dt
        if _all_finite(self.x):
            return True
        self.x[:] = 0.0
        self.cs[0] = 1.0
        return False

    def warm_up(self) -> None:
        """Load (or compile) the plant step before a clock starts."""
        x, cs = self.x.copy(), self.cs.copy()
        plant_advance(x, cs, np.zeros(6), 0.0, 1, self.h, self.plant.pp, self.plant.alloc,
                      self.plant.dist, self.plant.gusts, self.rover_code,
                      self.rover_params.copy())

    def battery(self) -> tuple[int, int, int]:
        """A 4S 5000 mAh pack drained in proportion to the rotor power C_T w^3:
        (mV, cA, percent)."""
        p_w = float(np.sum(self.x[12:18] ** 3)) * 1.2e-7
        frac = max(0.0, 1.0 - self.battery_j / (5.0 * 3600 * 14.8))
        v = 13.6 + 3.2 * frac
        return int(v * 1000), int(p_w / v * 100), int(round(100 * frac))
