"""Stance forces: the trunk wrench distributed over the feet by a small QP.

The balance controller of MIT Cheetah 3 (Bledt et al., IROS 2018, after Focchi et al., Auton.
Robots 2017): with f the ground reaction forces of the four feet (world frame, stacked (12,))
and r_i the foot positions relative to the robot's centre of mass,

    A f = [ sum_i f_i ; sum_i r_i x f_i ]  = b  (the desired wrench on the robot)

    minimise   (A f - b)^T S (A f - b) + alpha |f|^2 + beta |f - f_prev|^2
    subject to friction pyramids  |t_k . f_i| <= mu n . f_i  (k = 1, 2)
               f_min s_i <= n . f_i <= f_max s_i   (s_i in [0, 1], the leg's force ramp)
               f_i = 0 for a swinging leg.

Solved by DAQP (a dual active-set solver; docs/control.md gives the measured comparison with
quadprog). The problem keeps its 12 variables whatever the contacts, so every buffer is
allocated once.
"""

from __future__ import annotations

import daqp
import numpy as np

from quadsim.control import kernels
from quadsim.errors import SimulationError

FORCE_WEIGHT = 1.0
"""S for the force rows [1/N^2]."""
TORQUE_WEIGHT = 25.0
"""S for the torque rows [1/(N m)^2]: with a 0.2 m lever arm, 1 N m of moment error weighs as
much as 5 N of force error."""
REGULARISATION = 1e-4
"""alpha: keeps the Hessian positive definite and picks the least-force solution [-]."""
SMOOTHING = 1e-3
"""beta: penalises the change from the previous tick's forces [-]."""
MAX_FAILURES = 50
"""Failed solves a run tolerates (the previous forces kept) before it stops [-]."""


def too_many_failures(failures: int, exitflag: int) -> SimulationError:
    """The error that ends a run whose stance QP failed more than :data:`MAX_FAILURES` times."""
    return SimulationError(
        f"the stance-force QP failed {failures} times (DAQP exit flag {exitflag}): the feet "
        "in contact cannot hold the trunk"
    )


class ForceQP:
    """The stance-force QP of the four feet, its buffers allocated once."""

    def __init__(self, mu: float, force_min: float, force_max: float) -> None:
        """Build the constant parts.

        Args:
          mu: Friction coefficient of the pyramid [-] (inscribed: |f_t| <= mu f_n / sqrt 2
            per tangent direction keeps the force inside the Coulomb cone of coefficient mu).
          force_min: Normal force floor of a foot in full stance [N].
          force_max: Normal force ceiling [N].
        """
        self.force_min, self.force_max = force_min, force_max
        self.mu = mu / np.sqrt(2.0)
        self.a = np.zeros((6, 12))
        for i in range(4):
            self.a[0:3, 3 * i : 3 * i + 3] = np.eye(3)
        self.weight = np.array([FORCE_WEIGHT] * 3 + [TORQUE_WEIGHT] * 3)
        self.h = np.empty((12, 12))
        self.g = np.empty(12)
        self.set_normals(np.tile([0.0, 0.0, 1.0], (4, 1)))
        n_c = self.constraints.shape[0]
        self.upper = np.zeros(12 + n_c)
        self.lower = np.zeros(12 + n_c)
        self.lower[12:] = -1e30
        self.sense = np.zeros(12 + n_c, dtype=np.int32)
        """Constraint kinds for DAQP: 0 inequality, 5 equality (a swinging foot's zero)."""
        self.f = np.zeros(12)
        """Forces of the last solve, world frame, legs stacked [N]."""
        self.failures = 0
        """Ticks on which the solver failed and the previous forces were kept."""

    def set_normals(self, normals: np.ndarray) -> None:
        """Orient each foot's cone and normal bounds on its ground normal, shape (4, 3).

        Rows per foot: the four faces of the pyramid (<= 0) and the normal force (bounded).
        """
        c = np.zeros((20, 12))
        for i, n in enumerate(np.asarray(normals, dtype=float)):
            n = n / np.linalg.norm(n)
            t1 = np.cross([0.0, 1.0, 0.0], n)
            t1 /= np.linalg.norm(t1)
            t2 = np.cross(n, t1)
            cols = slice(3 * i, 3 * i + 3)
            c[5 * i + 0, cols] = t1 - self.mu * n
            c[5 * i + 1, cols] = -t1 - self.mu * n
            c[5 * i + 2, cols] = t2 - self.mu * n
            c[5 * i + 3, cols] = -t2 - self.mu * n
            c[5 * i + 4, cols] = n
        self.constraints = c

    def prepare(
        self,
        feet: np.ndarray,
        com: np.ndarray,
        wrench: np.ndarray,
        scale: np.ndarray,
        stance: np.ndarray,
    ) -> None:
        """Build the QP for feet at ``feet`` (4, 3) and the CoM at ``com`` (3,), world frame."""
        kernels.qp_matrices(
            feet,
            com,
            wrench,
            self.weight,
            REGULARISATION,
            SMOOTHING,
            self.f,
            stance,
            scale,
            self.force_min,
            self.force_max,
            self.a,
            self.h,
            self.g,
            self.upper,
            self.lower,
            self.sense,
        )

    def solve_prepared(self) -> np.ndarray:
        """Solve the QP :meth:`prepare` built; the previous forces if the solver fails.

        Raises:
          SimulationError: The solver failed on more than 50 ticks of the run.
        """
        x, _, exitflag, _ = daqp.solve(
            self.h, self.g, self.constraints, self.upper, self.lower, self.sense
        )
        if exitflag < 1:
            self.failures += 1
            if self.failures > MAX_FAILURES:
                raise too_many_failures(self.failures, exitflag)
            return self.f
        self.f[:] = x
        return self.f

    def solve(
        self, r: np.ndarray, wrench: np.ndarray, scale: np.ndarray, stance: np.ndarray
    ) -> np.ndarray:
        """Forces that best produce ``wrench``.

        Args:
          r: Foot positions relative to the centre of mass, world frame, shape (12,) [m].
          wrench: Desired net force and moment about the CoM, shape (6,) [N, N m].
          scale: Force ramp of each leg in [0, 1], shape (4,) [-].
          stance: Legs allowed to push, shape (4,) bool.

        Returns:
          f, shape (12,) [N] (a view of :attr:`f`, valid until the next solve).
        """
        self.prepare(
            np.ascontiguousarray(r, dtype=float).reshape(4, 3),
            np.zeros(3),
            np.asarray(wrench, dtype=float),
            np.asarray(scale, dtype=float),
            np.asarray(stance, dtype=bool),
        )
        return self.solve_prepared()
