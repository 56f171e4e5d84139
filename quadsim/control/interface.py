"""The controller interface: what the closed-loop simulation asks of a controller.

This is the role ADAMS/Controls plays: the plant (MuJoCo) and a controller exchange states and
joint torques at a fixed rate. Any object with this interface can drive the robot in
:func:`quadsim.control.loop.run`::

    class Hold(Controller):
        rate_hz = 500.0

        def reset(self, model, data):
            self.q0 = data.qpos[7:].copy()

        def compute(self, t, data):
            self.tau[:] = 300.0 * (self.q0 - data.qpos[7:]) - 10.0 * data.qvel[6:]
            return self.tau

``compute`` is called after ``mujoco.mj_step1``, so every position- and velocity-dependent
quantity of ``data`` (``xpos``, ``site_xpos``, Jacobians, position sensors) is that of the
current state; acceleration-stage sensors (foot touch, actuator torques) are those of the
previous integration step, as a real robot's sensors would be. The torques returned are held
for ``1 / rate_hz`` seconds.
"""

from __future__ import annotations

import mujoco
import numpy as np

from quadsim.params import JOINTS, LEGS


class Controller:
    """Base class of closed-loop controllers.

    Subclasses set :attr:`rate_hz` and implement :meth:`reset` and :meth:`compute`. The
    attributes :attr:`stance`, :attr:`phase`, :attr:`q_ref`, :attr:`qd_ref` and
    :attr:`foot_ref` are copied into the record after every tick; a controller that has no
    notion of them may leave the defaults (every leg in stance, phase 0, the references equal
    to the measured joint state).
    """

    rate_hz: float = 500.0
    """Control rate [Hz]."""

    def __init__(self) -> None:
        self.tau = np.zeros(len(JOINTS))
        """Joint torques of the last tick, ``JOINTS`` order [N m]."""
        self.stance = np.ones(len(LEGS), dtype=bool)
        """Legs the controller treats as supporting, ``LEGS`` order."""
        self.phase = np.zeros(len(LEGS))
        """Gait phase of each leg [-] (0 at touchdown)."""
        self.q_ref: np.ndarray | None = None
        """Joint angle references [rad], or None for 'the measured angles'."""
        self.qd_ref: np.ndarray | None = None
        """Joint velocity references [rad/s], or None for 'the measured velocities'."""
        self.foot_ref: np.ndarray | None = None
        """Desired foot positions, world frame, shape (4, 3) [m], or None. When set (and
        :attr:`q_ref` is None) the record's joint references of the legs not in stance are
        the inverse kinematics of these targets from the measured trunk pose."""

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Prepare for a run starting from the state in ``data`` (called once, before t = 0)."""

    def compute(self, t: float, data: mujoco.MjData) -> np.ndarray:
        """Joint torques for the next control period.

        Args:
          t: Simulated time [s].
          data: The simulation's data, kinematics of the current state computed.

        Returns:
          Torques, shape (12,), ``JOINTS`` order [N m]; the drives clamp them to their limits.
        """
        raise NotImplementedError
