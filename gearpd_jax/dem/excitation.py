"""Excitation: the gear's rigid-body kinematics seen by one hole.

An excitation answers one question, inside the compiled time loop: at time ``t`` (s), what is
the gear's rotation angle ``theta`` (rad), angular speed ``omega`` (rad/s), angular
acceleration ``alpha`` (rad/s²), and which extra translational acceleration ``accel`` (m/s²,
a 3-vector in the hole frame) does the hole undergo on top of the rotation?

The hole frame (used everywhere in the engine): origin at the hole centre, ``z`` along the gear
axis (and the hole axis), ``x`` radially outward from the gear axis through the hole centre,
``y = z × x`` tangential in the sense of rotation. The gear axis passes through
``(-pitch_radius, 0, ·)``.

Every excitation is an :class:`equinox.Module` (a frozen PyTree): its array fields are traced,
so speed or amplitude can be differentiated or vmapped without recompiling.
"""

from __future__ import annotations

import abc
from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp
from jax import Array


class Kinematics(NamedTuple):
    """Rigid-body kinematics of the hole frame at one instant (SI units).

    Attributes:
        theta: gear rotation angle, rad (gravity's phase in the hole frame).
        omega: gear angular speed about +z, rad/s.
        alpha: gear angular acceleration about +z, rad/s².
        accel: extra translational acceleration of the hole centre, shape (3,), m/s², in hole
            frame coordinates (a shaker, or a carrier's base motion). Particles feel ``-accel``.
    """

    theta: Array
    omega: Array
    alpha: Array
    accel: Array


class AbstractExcitation(eqx.Module):
    """Interface of all excitations. Subclasses implement :meth:`kinematics`.

    ``kinematics`` must be a pure, jit-compatible function of a scalar time; it is evaluated at
    every DEM time step inside ``lax.scan``, so it should be cheap (closed form or interpolation
    of a precomputed table).
    """

    @abc.abstractmethod
    def kinematics(self, t: Array) -> Kinematics:
        """Kinematics at time ``t`` (s)."""

    @abc.abstractmethod
    def nominal_omega(self) -> float:
        """Host-side nominal angular speed (rad/s), used to choose the time step and report."""

    def nominal_accel(self) -> float:
        """Host-side magnitude of the extra translational acceleration (m/s²), 0 by default."""
        return 0.0

    def nominal_velocity(self) -> float:
        """Host-side velocity amplitude of the extra translational motion (m/s), 0 by default."""
        return 0.0


def _zero3(like: Array) -> Array:
    return jnp.zeros((3,), dtype=jnp.result_type(like, float))


class ConstantSpeed(AbstractExcitation):
    """Rotation at constant speed, no vibration (``--excitation none``).

    Attributes:
        omega: angular speed, rad/s (array, differentiable).
        theta0: angle at t = 0, rad.
    """

    omega: Array
    theta0: Array

    def __init__(self, omega, theta0=0.0):
        self.omega = jnp.asarray(omega, dtype=float)
        self.theta0 = jnp.asarray(theta0, dtype=float)

    def kinematics(self, t: Array) -> Kinematics:
        zero = jnp.zeros_like(self.omega)
        return Kinematics(self.theta0 + self.omega * t, self.omega, zero, _zero3(self.omega))

    def nominal_omega(self) -> float:
        return float(self.omega)


class SineShaker(AbstractExcitation):
    """Constant rotation plus a tangential sinusoidal vibration of the hole, as on a shaker.

    The hole centre accelerates along the tangential direction ``y`` as
    ``a(t) = accel_amplitude · sin(2π f t)``; particles feel ``-a(t)``.

    Attributes:
        omega: angular speed, rad/s.
        accel_amplitude: acceleration amplitude, m/s².
        freq: vibration frequency, Hz.
        theta0: angle at t = 0, rad.
    """

    omega: Array
    accel_amplitude: Array
    freq: Array
    theta0: Array

    def __init__(self, omega, accel_amplitude, freq, theta0=0.0):
        self.omega = jnp.asarray(omega, dtype=float)
        self.accel_amplitude = jnp.asarray(accel_amplitude, dtype=float)
        self.freq = jnp.asarray(freq, dtype=float)
        self.theta0 = jnp.asarray(theta0, dtype=float)

    def kinematics(self, t: Array) -> Kinematics:
        zero = jnp.zeros_like(self.omega)
        a = self.accel_amplitude * jnp.sin(2.0 * jnp.pi * self.freq * t)
        accel = jnp.stack([zero, a, zero])
        return Kinematics(self.theta0 + self.omega * t, self.omega, zero, accel)

    def nominal_omega(self) -> float:
        return float(self.omega)

    def nominal_accel(self) -> float:
        return float(abs(self.accel_amplitude))

    def nominal_velocity(self) -> float:
        f = float(self.freq)
        return float(abs(self.accel_amplitude)) / (2.0 * jnp.pi * f) if f > 0 else 0.0
