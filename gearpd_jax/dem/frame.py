"""Body accelerations in the gear-fixed (hole) frame.

``full`` frame, for a particle at hole-frame position x with velocity v (relative to the frame),
r = x + (pitch_radius, 0, 0) its position relative to the gear axis (in-plane part r⊥):

.. math::  a = g(θ) + ω² r_⊥ − α ẑ × r − 2 ω ẑ × v − a_{hole}

gravity g(θ) = g0 (−sin(θ+φ), −cos(θ+φ), 0) rotates with the gear angle θ and the hole's angular
position φ (at θ + φ = 0 it points along −y); a_hole is the hole's extra translational
acceleration (shaker, carrier). Spheres also feel the Euler torque −I α ẑ on their spin
(spin is measured relative to the rotating frame).

``paper`` frame: Eq. 1 of Xiao et al. (2016) exactly — constant gravity along −y and the
centrifugal term only (no Coriolis, no Euler, gravity not rotating); a_hole is still applied.
"""

from __future__ import annotations

import jax.numpy as jnp

from gearpd_jax.dem.excitation import Kinematics

FRAMES = ("full", "paper")


def body_acceleration(frame: str, kin: Kinematics, pos, vel, pitch_radius, angle, gravity, hole_accel):
    """Per-particle body acceleration (N, 3), m/s². ``hole_accel``: (3,) m/s²."""
    rx = pos[:, 0] + pitch_radius
    ry = pos[:, 1]
    w2 = kin.omega**2
    zero = jnp.zeros_like(rx)
    if frame == "paper":
        gx = zero
        gy = -gravity + zero
        ax = gx + w2 * rx
        ay = gy + w2 * ry
    elif frame == "full":
        ph = kin.theta + angle
        ax = -gravity * jnp.sin(ph) + w2 * rx + kin.alpha * ry + 2.0 * kin.omega * vel[:, 1]
        ay = -gravity * jnp.cos(ph) + w2 * ry - kin.alpha * rx - 2.0 * kin.omega * vel[:, 0]
    else:  # pragma: no cover - validated at construction
        raise ValueError(f"frame: unknown frame {frame!r}; expected one of {FRAMES}")
    a = jnp.stack([ax, ay, zero], axis=1)
    return a - hole_accel[None, :]


def euler_angular_acceleration(frame: str, kin: Kinematics, n: int, dtype):
    """Angular acceleration of a sphere's relative spin from the frame, (N, 3) rad/s²."""
    if frame != "full":
        return jnp.zeros((n, 3), dtype)
    return jnp.zeros((n, 3), dtype).at[:, 2].set(-kin.alpha)
