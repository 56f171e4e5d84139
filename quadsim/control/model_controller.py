"""The model-based locomotion controller: balance QP in stance, eq. 9 plus PD in swing.

Built the way MIT Cheetah 3's balance controller and its successors are (docs/control.md):

- a gait clock (the gait file's period, duty factor and phase offsets) plans each leg's
  lift-off and touchdown; measured contact overrides it: a foot that touches down early starts
  its stance at once, one that is late keeps descending at ``touchdown_speed`` until it finds
  the ground;
- stance: a desired trunk wrench from PD feedback on trunk position, velocity, attitude and
  angular velocity, plus gravity and the commanded acceleration, distributed over the feet in
  stance by :class:`~quadsim.control.balance.ForceQP`; joint torques tau = -J^T f. Normal
  forces ramp in over ``force_ramp`` after touchdown and out before lift-off;
- swing: a path planned at lift-off to a Raibert foothold (neutral point + v T_st / 2 +
  k (v - v_cmd)), followed with Cartesian PD plus the paper's eq. 9 as feed-forward
  (:mod:`quadsim.control.swing`).

State comes from the simulator (the trunk's pose and twist, joint angles and rates, foot
touch sensors): estimation is outside this controller's scope.

On a terrain (:mod:`quadsim.terrain`, known exactly: perception is out of scope too) the
footholds lie on the ground under them, the swing apex clears the highest ground along the
step, the trunk's height and pitch references follow the ground where the feet last stood
(the lower foot of the front pair and of the rear pair, through a critically damped filter of
``GROUND_FILTER`` s, so a stair's step becomes a smooth ramp the height feedback can follow),
and each stance foot's friction pyramid is set on the ground normal where it lands. The
ground under the feet, not under the hips: on stairs a hip is often above the next step while
its foot still stands on the one below, and a reference from the hips would stretch that leg
to its singular straight pose.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from quadsim.control import kernels, swing
from quadsim.control.balance import REGULARISATION, SMOOTHING, ForceQP
from quadsim.control.command import SpeedCommand
from quadsim.control.config import ControlConfig
from quadsim.control.interface import Controller
from quadsim.dynamics import LegDynamics
from quadsim.errors import ConfigError
from quadsim.gait import Gait, knee_of
from quadsim.kinematics import LegGeometry, inverse_kinematics
from quadsim.model import joint_torque_limit
from quadsim.params import GRAVITY, JOINTS, LEGS
from quadsim.robot.chain import leg_geometries
from quadsim.robot.layout import composite_inertia, scene_layout

if TYPE_CHECKING:
    from quadsim.mission import Plan
    from quadsim.terrain import Terrain

STANCE, SWING, SEEK = kernels.STANCE, kernels.SWING, kernels.SEEK
"""Leg states: supporting, flying along its planned path, searching for a late ground."""

TOUCHDOWN_TOLERANCE = 0.02
"""A foot this close above its planned foothold at the end of its flight is taken to be on the
ground (its contact force builds up as the stance force ramps in) [m]."""

GROUND_FILTER = 0.15
"""Time constant of the ground reference (trunk height and pitch) [s]: with the height gain
of 400 s^-2, a 3 cm step of the reference would ask 300 N at once; filtered twice over 0.15 s
it asks at most 1.3 m/s^2, some 35 N."""
FRICTION_SPEED = 0.05
"""Joint speed over which the fed-forward dry friction reaches its full value (a tanh, so the
compensation does not chatter at rest) [rad/s]."""
PATH_SAMPLES = 16
"""Points of the straight line lift-off to foothold at which the swing apex checks the
ground [-]."""

_COLS = 21
"""Columns of a swing table row: foot position (3), velocity (3), q (3), qd (3), tau (3), and
the leg's centre of mass relative to the trunk, position in the hip frame (3) and acceleration
in the world frame (3)."""


def _yaw_rotation(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def neutral_feet(gait: Gait, geoms: dict[str, LegGeometry]) -> np.ndarray:
    """Each foot's neutral point in the trunk frame at the gait's stance height, (4, 3) [m].

    Under the hip axis, ``lateral_offset`` outward of the thigh plane: Raibert's neutral point.
    The servo gait's ``touchdown_x`` and ``step_length`` do not enter: under model control the
    stride follows from the commanded speed (a fixed touchdown point would move the stance
    behind the hip as the speed grows, to a straight rear leg at 0.8 m/s).
    """
    out = np.empty((4, 3))
    for i, leg in enumerate(LEGS):
        g = geoms[leg]
        side = math.copysign(1.0, g.offset) if g.offset != 0 else 1.0
        if g.closed_form:
            out[i] = g.hip + np.array(
                [0.0, g.offset + side * gait.lateral_offset, -gait.stance_height]
            )
        else:  # under the foot of the straight leg (an ANYmal's foot is ahead of its hip)
            nx, ny = g.neutral
            out[i] = g.hip + np.array([nx, ny + side * gait.lateral_offset, -gait.stance_height])
    return out


def crouch_height(geom: LegGeometry, knee: float) -> float:
    """Hip-to-foot distance of a leg folded to ``knee`` [m] (law of cosines)."""
    return math.sqrt(geom.thigh**2 + geom.calf**2 + 2 * geom.thigh * geom.calf * math.cos(knee))


def crouch_pose(
    model: mujoco.MjModel, gait: Gait, foot_radius: float, height: float, ground: float = 0.0
) -> np.ndarray:
    """Generalised positions folded: hips ``height`` above the foot centres, feet under them."""
    return stand_pose(model, replace(gait, stance_height=height), foot_radius, ground)


def stand_pose(
    model: mujoco.MjModel, gait: Gait, foot_radius: float, ground: float = 0.0
) -> np.ndarray:
    """Generalised positions standing level, every foot at its neutral point on flat ground.

    Args:
      model: A quadsim scene.
      gait: Gives the stance height and the neutral points.
      foot_radius: Radius of the feet [m]: the foot centres stand this high.
      ground: Height of the flat ground the robot stands on [m] (a terrain's start).

    Returns:
      qpos, shape (nq,).

    Raises:
      ReachError: The stance height is out of the legs' reach.
    """
    lay = scene_layout(model)
    geoms = leg_geometries(model, lay)
    feet = neutral_feet(gait, geoms)
    qpos = model.key("home").qpos.copy()
    # Trunk origin height that puts the foot centres at foot_radius.
    qpos[2] = ground + foot_radius - float(np.mean(feet[:, 2]))
    for i, leg in enumerate(LEGS):
        q = inverse_kinematics(geoms[leg], feet[i] - geoms[leg].hip, knee=knee_of(gait, geoms[leg]))
        qpos[model.jnt_qposadr[list(lay.leg(leg).joints)]] = q
    return qpos


class ModelController(Controller):
    """Closed-loop torque control of a gait (the 'model' control mode)."""

    def __init__(
        self,
        gait: Gait,
        config: ControlConfig | None = None,
        *,
        gain_scale: float = 1.0,
        command: SpeedCommand | None = None,
        plan: Plan | None = None,
        terrain: Terrain | None = None,
    ) -> None:
        """Set up the controller for ``gait``.

        Args:
          gait: Timing (period, duty factor, phase offsets), stance height, step height,
            neutral footholds and knee direction.
          config: Controller settings (default: the gait's ``[control]`` table).
          gain_scale: Multiplies every feedback gain [-].
          command: Forward speed profile (default: the gait's speed after its start-up).
          plan: A mission's references (speed, trunk height, when to step); it replaces
            ``command``. Default: stand, then step from the gait's start time on.
          terrain: The ground the robot walks on (default: the flat floor).
        """
        super().__init__()
        self.gait = gait
        self.config = config if config is not None else gait.control
        self.gains = self.config.gains.scaled(gain_scale)
        self.plan = plan
        self.terrain = terrain if terrain is not None and terrain.spec.kind != "flat" else None
        if plan is not None:
            command = plan.command
        self.command = command if command is not None else SpeedCommand.for_gait(gait)
        self.rate_hz = self.config.rate_hz
        self.flight = gait.swing_time - self.config.force_ramp
        if self.flight <= 0.02:
            raise ConfigError(
                f"control.force_ramp = {self.config.force_ramp} s leaves a "
                f"{self.flight * 1000:.0f} ms flight of the {gait.swing_time:g} s swing; valid "
                f"range [0, {gait.swing_time - 0.02:g}) s for gait {gait.name!r}"
            )

    # -- setup ----------------------------------------------------------------------------

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Read the robot from the model and plan from the state in ``data``."""
        gait, cfg, k = self.gait, self.config, self.gains
        self.model = model
        self.dt = 1.0 / self.rate_hz
        lay = scene_layout(model)
        self.trunk = lay.base
        self.sites = [leg.foot_site for leg in lay.legs]
        self._site_ids = np.array(self.sites, dtype=np.int64)
        self.touch = np.array([model.sensor(f"{leg}_foot_force").adr[0] for leg in LEGS])
        self.dof = model.jnt_dofadr[lay.joints].copy()
        self.qadr = model.jnt_qposadr[lay.joints].copy()
        acts = [model.actuator(j).id for j in JOINTS]
        self.limit = joint_torque_limit(model, np.array(acts))
        # The drives' rotors (joint armature of the torque-driven model): eq. 9 is the rigid
        # leg's, the swing feed-forward adds their J qdd.
        self.armature = model.dof_armature[self.dof].copy()
        # The joints' own damping and dry friction (an imported robot's drive model): fed
        # forward, so the force and swing loops do not fight them.
        self.damping = model.dof_damping[self.dof].copy()
        self.friction = model.dof_frictionloss[self.dof].copy()
        self.compensate = bool(np.any(self.damping) or np.any(self.friction))
        self.geoms = leg_geometries(model, lay)
        self.dynamics = {leg: LegDynamics.from_model(model, leg) for leg in LEGS}
        self.hips = np.array([self.geoms[leg].hip for leg in LEGS])
        self.neutral = neutral_feet(gait, self.geoms)
        self.foot_radius = lay.legs[0].foot_radius
        self.mass = float(model.body_subtreemass[self.trunk])
        self.leg_mass = float(self.dynamics[LEGS[0]].links.mass.sum())
        self.v_avg = np.zeros(3)
        self.v_alpha = 1.0 - math.exp(-self.dt / (gait.period / 2))
        self.inertia = composite_inertia(model, data.qpos, self.trunk)
        self.z_ref = self.foot_radius - float(np.mean(self.neutral[:, 2]))
        self.p_ref = np.array([data.qpos[0], data.qpos[1], self.z_ref])
        self.v_ref = np.zeros(3)
        # The least friction of the grounds the feet may stand on.
        grounds = [g for g in range(model.ngeom) if model.geom_bodyid[g] == 0]
        mu = float(model.geom_friction[grounds, 0].min()) * cfg.friction_margin
        self.qp = ForceQP(mu, cfg.force_min, cfg.force_max)
        self.qp_failures = 0
        """Ticks on which the stance-force QP failed and the last forces were reused [-]."""
        self.first_qp_failure: float | None = None
        """Time of the first such tick [s]."""
        self.r_des = np.eye(3)
        """Desired trunk orientation: heading along x, pitched with the ground."""
        self.ground = np.zeros(4)
        """Ground height where each foot last stood [m]."""
        self.level = np.zeros(3)
        """Ground level the trunk height follows, its rate and acceleration [m, m/s, m/s^2]."""
        self.tilt = np.zeros(2)
        """Ground pitch the trunk follows and its rate [rad, rad/s]."""
        self.edge_side = np.zeros(4)
        """Side of a stair's edge each foothold keeps during its flight (Terrain.safe_x)."""
        self._was_stance = np.ones(4, dtype=bool)
        front = self.hips[:, 0] > 0
        self._front, self._rear = front, ~front
        self._span = float(self.hips[front, 0].mean() - self.hips[~front, 0].mean())
        self.kp_p, self.kd_p = np.array(k.trunk_kp), np.array(k.trunk_kd)
        self.kp_r, self.kd_r = np.array(k.attitude_kp), np.array(k.attitude_kd)
        self._gains = np.stack([self.kp_p, self.kd_p, self.kp_r, self.kd_r])
        self._cmd = np.zeros(4)
        """(v_cmd [m/s], a_cmd [m/s^2], vz_ref [m/s], az_ref [m/s^2]) of the tick."""
        self.kp_s = np.tile(k.swing_kp, 4)
        self.kd_s = np.tile(k.swing_kd, 4)
        self.offsets = gait.phase_offsets.as_array()
        # Per-leg schedule (kernels.schedule advances it).
        t0, period, duty = gait.start_time, gait.period, gait.duty_factor
        self.state = np.full(4, STANCE, dtype=np.int64)
        self.t_contact = np.full(4, -1e9)
        self.t_lift = t0 + ((duty - self.offsets) % 1.0) * period
        self.t_lo = np.zeros(4)
        self.t_seek = np.zeros(4)
        self.table = np.zeros((4, swing.FEEDFORWARD_SAMPLES + 1, _COLS))
        self.p1 = np.zeros((4, 3))
        self.stance_half = (gait.stance_time + cfg.force_ramp) / 2
        # Buffers of the tick, allocated once.
        self.jac = np.zeros((12, model.nv))
        # Each foot's dof ancestor chain, for kernels.site_jacobians (mj_jac's walk).
        chains = []
        for site in self.sites:
            body = model.body_weldid[model.site_bodyid[site]]
            chain = []
            d = model.body_dofadr[body] + model.body_dofnum[body] - 1
            while model.body_dofnum[body] and d >= 0:
                chain.append(d)
                d = model.dof_parentid[d]
            chains.append(chain)
        self._jac_len = np.array([len(c) for c in chains], dtype=np.int64)
        self._jac_chains = np.zeros((4, max(1, int(self._jac_len.max()))), dtype=np.int64)
        for i, c in enumerate(chains):
            self._jac_chains[i, : len(c)] = c
        self._jac_roots = np.array(
            [model.body_rootid[model.site_bodyid[site]] for site in self.sites], dtype=np.int64
        )
        self.pf = np.zeros((4, 3))
        self._touch = np.zeros(4)
        self._lifting = np.zeros(4, dtype=np.int64)
        self.ref = np.zeros((4, _COLS))
        self.footholds = np.zeros((4, 3))
        self.shift = np.zeros((4, 3))
        self.scale = np.ones(4)
        self.wrench = np.zeros(6)
        self.stance = np.ones(4, dtype=bool)
        self.foot_ref = np.zeros((4, 3))
        self.signs = np.array(
            [[1.0 if leg[0] == "F" else -1.0, 1.0 if leg[1] == "L" else -1.0] for leg in LEGS]
        )
        self.mid_swing = (1.0 + gait.duty_factor) / 2
        self.sway_state = np.zeros((3, 3))
        """Body sway: offset, velocity, acceleration of the trunk reference (rows), world."""
        self._rates = np.zeros(2)
        """The height reference's rate and acceleration from the ground [m/s, m/s^2]."""
        if self.terrain is not None:
            self._tp, self._field = self.terrain.kernel_params()
            self.footholds[:] = data.site_xpos[self.sites]
            self.ground[:] = self.footholds[:, 2] - self.foot_radius
            self.level[0], self.tilt[0] = self._ground_targets(data)
            kernels.pitch_rotation(self.tilt[0], self.r_des)
            self.qp.set_normals(self._normals(data))

    # -- the tick -------------------------------------------------------------------------

    def compute(self, t: float, data: mujoco.MjData) -> np.ndarray:
        """Joint torques for the next tick (see :class:`Controller`)."""
        cfg = self.config
        cmd = self._cmd
        cmd[0], cmd[1] = self.command.at(t)
        if self.plan is not None:
            stepping = self.plan.steps_at(t)
            self.p_ref[2], cmd[2], cmd[3] = self.plan.height_at(t)
        else:
            stepping, cmd[2], cmd[3] = t >= self.gait.start_time, 0.0, 0.0
        if self.terrain is not None:
            np.take(data.site_xpos, self.sites, axis=0, out=self.pf)
            if self.plan is None:
                self.p_ref[2] = self.z_ref
            rate, accel = self._follow_ground(data)
            cmd[2] += rate
            cmd[3] += accel
        # The footholds' speed feedback reads the trunk velocity averaged over about half a
        # cycle: within a stride it swings periodically, and its value at a given phase
        # would bias every foothold by k times that swing (a gain-dependent stance).
        gait = self.gait
        lifting = kernels.tick_front(
            t, data.sensordata, self.touch, data.site_xpos, self._site_ids, data.qvel,
            self.v_avg, self.v_alpha, self.pf, self._touch, self.state, self.t_lift,
            self.t_lo, self.t_contact, self.t_seek, self.p1, self.flight, gait.period,
            cfg.force_ramp, cfg.contact_force, TOUCHDOWN_TOLERANCE, self.stance, self.scale,
            self._lifting, stepping, gait.start_time, self.offsets, self.phase,
        )  # fmt: skip
        if lifting or cfg.sway > 0:
            rot = data.xmat[self.trunk].reshape(3, 3)
            if lifting:
                self._plan(self._lifting[:lifting].tolist(), t, rot, data.qpos[0:3], cmd[0])
            if cfg.sway > 0 and t >= gait.start_time:
                self._sway(rot)
        # Stance: the swing references, the trunk wrench (with the swinging legs' own
        # acceleration) and its distribution over the feet.
        qp = self.qp
        kernels.tick_middle(
            t, self.table, self.t_lo, self.flight, self.state, self.t_seek, self.p1,
            cfg.touchdown_speed, self.ref, data.qpos, data.qvel, data.xmat, data.subtree_com,
            self.trunk, self.r_des, self.p_ref, cmd, self.dt, cfg.position_error_max,
            self.sway_state, self._gains, self.mass, GRAVITY, self.inertia, self.stance,
            self.hips, self.leg_mass, self.wrench, self.pf, qp.weight, REGULARISATION,
            SMOOTHING, qp.f, self.scale, qp.force_min, qp.force_max, qp.a, qp.h, qp.g,
            qp.upper, qp.lower, qp.sense,
        )  # fmt: skip
        f = qp.solve_prepared()
        if qp.failures != self.qp_failures:
            if self.qp_failures == 0:
                self.first_qp_failure = t
            self.qp_failures = qp.failures
        # Swing: the planned path with its end moved to the current foothold, Cartesian PD,
        # eq. 9 feed-forward.
        flat = self.terrain is None
        if not flat:
            rot = data.xmat[self.trunk].reshape(3, 3)
            yaw = math.atan2(rot[1, 0], rot[0, 0])
            self._footholds(data.qpos[0:3], yaw, cmd[0], t, self.footholds)
        kernels.tick_back(
            t, flat, data.qpos, data.xmat, self.trunk, self.v_avg, cmd[0], self.t_lo,
            self.flight, self.stance_half, self.neutral, self.gains.foothold_k,
            cfg.foothold_max, self.foot_radius, self.footholds, self.p1, flat, self.shift,
            self.jac, data.qvel, self.pf, self.ref, self.kp_s, self.kd_s, self.stance, f,
            self.dof, self.limit, self.tau, self.foot_ref, self.compensate, self.damping,
            self.friction, FRICTION_SPEED, data.cdof, data.subtree_com, data.site_xpos,
            self._site_ids, self._jac_roots, self._jac_chains, self._jac_len,
        )  # fmt: skip
        return self.tau

    def _footholds(
        self, pos: np.ndarray, yaw: float, v_cmd: float, t: float, out: np.ndarray
    ) -> None:
        """Every leg's foothold for a flight ending at its planned touchdown, into ``out``.

        On a terrain the footholds are put on the ground (:meth:`_on_ground`).
        """
        kernels.footholds(
            pos,
            yaw,
            self.v_avg,
            v_cmd,
            t,
            self.t_lo,
            self.flight,
            self.stance_half,
            self.neutral,
            self.gains.foothold_k,
            self.config.foothold_max,
            self.foot_radius,
            out,
        )
        if self.terrain is not None:
            self._on_ground(out, self.edge_side)

    # -- the terrain ----------------------------------------------------------------------

    @property
    def pitch_des(self) -> float:
        """Desired trunk pitch: the ground's, filtered [rad]."""
        return float(self.tilt[0])

    def _ground_targets(self, data: mujoco.MjData) -> tuple[float, float]:
        """Level and pitch of the ground the legs must reach [m, rad].

        Each leg's is the lowest of: where its foot last stood, the ground under its hip, and
        (swinging) its foothold; the lower leg of each pair sets the pair's. So no leg is
        stretched towards its singular straight pose: not the trailing leg still on the lower
        stair, nor a leg reaching down a slope ahead; a leg on higher ground bends instead.
        """
        return kernels.ground_targets(
            self._tp, self._field, data.qpos, data.xmat[self.trunk].reshape(3, 3), self.hips,
            self.ground, self.stance, self.footholds, self.foot_radius, self._front, self._span,
        )  # fmt: skip

    def _follow_ground(self, data: mujoco.MjData) -> tuple[float, float]:
        """Move the height and pitch references with the ground.

        Also turns the friction pyramids of the feet that touched down since the last tick
        onto the ground normal under them.

        Returns:
          The height reference's rate [m/s] and acceleration [m/s^2].
        """
        landed = kernels.follow_ground(
            self._tp, self._field, data.qpos, data.xmat[self.trunk].reshape(3, 3), self.hips,
            self.ground, self.stance, self._was_stance, self.pf, self.footholds,
            self.foot_radius, self._front, self._span, GROUND_FILTER, self.dt, self.level,
            self.tilt, self.p_ref, self.r_des, self._rates,
        )  # fmt: skip
        if landed:
            self.qp.set_normals(self._normals(data))
        return float(self._rates[0]), float(self._rates[1])

    def _normals(self, data: mujoco.MjData) -> np.ndarray:
        """The ground normal under each foot, (4, 3)."""
        feet = data.site_xpos[self.sites]
        return self.terrain.normals(feet[:, 0], feet[:, 1])

    def _on_ground(self, footholds: np.ndarray, side: np.ndarray) -> None:
        """Put footholds (foot centres) on the ground under them, in place.

        A foothold is first moved off a step's edge (``Terrain.safe_x``); the foot centre
        then stands its radius off the ground along the normal.
        """
        kernels.on_ground(self._tp, self._field, footholds, side, self.foot_radius)

    def _sway(self, rot: np.ndarray) -> None:
        """Trunk reference offset, velocity and acceleration of the body sway (world frame).

        Leg i contributes -sway * (fore-aft sign, side sign) * w(phase), w = (1 + cos 2 pi
        (phase - mid-swing)) / 2; the derivatives are analytic, fed forward like the command.
        """
        kernels.sway(
            self.phase, self.mid_swing, self.gait.period, self.config.sway, self.signs,
            np.ascontiguousarray(rot), self.sway_state,
        )  # fmt: skip

    def _plan(
        self, legs: list[int], t: float, rot: np.ndarray, pos: np.ndarray, v_cmd: float
    ) -> None:
        """Footholds and eq. 9 tables of the legs lifting off at ``t``.

        The footholds carry the neutral point (under the hip at the current yaw) by the
        commanded velocity to the touchdown and half the coming stance, plus the Raibert
        feedback k (v - v_cmd): a foot landing further along a motion faster than commanded
        decelerates it. The commanded, not the measured, velocity carries the neutral point:
        a walk's or a pace's sway makes the measured one swing by +-0.3 m/s, which over a
        0.7 s lead would spread the feet by 0.2 m (docs/control.md). Each tick moves the
        path's end to the foothold computed the same way from the state of that tick.
        """
        gait, cfg = self.gait, self.config
        yaw = math.atan2(rot[1, 0], rot[0, 0])
        rz = _yaw_rotation(yaw)
        v_cmd_w = rz @ np.array([v_cmd, 0.0, 0.0])
        footholds = np.empty((4, 3))
        if self.terrain is not None:
            self.edge_side[legs] = 0.0  # a new flight chooses its side of an edge afresh
        self._footholds(pos, yaw, v_cmd, t, footholds)
        if self.terrain is not None:
            # The trunk as the plan expects it is pitched with the ground.
            rz = rz @ self.r_des
        n = swing.FEEDFORWARD_SAMPLES
        u = np.linspace(0.0, 1.0, n + 1)
        times = u * self.flight
        # The trunk as the plan expects it: level, at its reference height, at the command.
        trunk = np.array([pos[0], pos[1], self.p_ref[2]]) + np.outer(times, v_cmd_w)
        if self.terrain is not None:
            trunk[:, 2] += times * v_cmd * math.tan(self.pitch_des)
        for i in legs:
            p1 = footholds[i].copy()
            p0 = self.pf[i].copy()
            self.p1[i] = p1
            apex = max(p0[2], p1[2]) + gait.step_height
            if self.terrain is not None:
                # Clear the highest ground along the step (a stair's edge).
                line = p0[None, :2] + np.linspace(0, 1, PATH_SAMPLES)[:, None] * (p1 - p0)[:2]
                top = float(self.terrain.height(line[:, 0], line[:, 1]).max())
                apex = max(apex, top + self.foot_radius + gait.step_height)
            path, path_v = swing.swing_path(
                p0[None], p1[None], np.array([apex]), self.flight, cfg.touchdown_speed, u
            )
            hip_targets = (path - trunk) @ rz - self.hips[i]
            leg = LEGS[i]
            q, qd, tau, com, acc = swing.joint_plan(
                self.geoms[leg],
                self.dynamics[leg],
                hip_targets,
                self.flight / n,
                knee_of(gait, self.geoms[leg]),
                rotor=self.armature[3 * i : 3 * i + 3],
            )
            tab = self.table[i]
            tab[:, 0:3], tab[:, 3:6] = path, path_v
            tab[:, 6:9], tab[:, 9:12], tab[:, 12:15] = q, qd, tau
            # The leg's CoM (eq. 8's r_0,i weighted by the link masses) and its acceleration
            # relative to the trunk: what the stance feet must push for the swing.
            tab[:, 15:18], tab[:, 18:21] = com, acc @ rz.T
