"""The joint servos of one trial, one class per ``sim.servo`` model.

``make_servos`` picks the model of the problem. Every model is driven the same way by the
episode loop: ``command(targets, q, qd, period)`` once per control tick, ``before_step()``
before every physics step, ``observe(states)`` with the joint states read at the end of a
tick, and ``tick_stats(states)`` for the trial's energy, power and limit metrics.

- ``position`` (idealised; the model of every problem stored before the envelope servo):
  pybullet's POSITION_CONTROL motor, its full torque at any speed up to 7 rad/s.
- ``pid``: the report's PID at the control rate, torque-limited, with a linear torque fade
  toward the top speed.
- ``envelope`` (the default of new problems): a servo with a DC motor's torque-speed
  envelope. In every physics step the torque in the joint's direction of motion is at most
  tau_stall (1 - |w|/w0), zero at and above w0; braking torque is at most tau_stall.
  It is enforced at the speed the joint ends the step with (pybullet's integrator does the
  work tau * w_end * dt), which keeps it exact where an explicit per-step torque is not:
  a leg reaches w0 in less than a physics step at full torque, so a torque computed from the
  speed at the start of the step would overshoot the envelope several times over.

How ``envelope`` works, per control tick: the position loop asks for a speed
``v_des = gain * (target - q)`` (at most w0); the motor's target speed ``v`` leads the
joint's speed by at most ``lead`` toward ``v_des``. pybullet's velocity motor reaches
``v`` in each step with a torque in ``[lo, hi]``, the envelope's bounds at ``v``
(``hi = tau_stall (1 - |v|/w0)`` in the direction of ``v``, ``lo = -tau_stall`` against it;
pybullet's motor is symmetric, so a constant torque ``(hi + lo)/2`` is added in every step
and the motor gets ``(hi - lo)/2``). If the motor reaches ``v``, the torque is within the
envelope at the end speed ``v``; if not, the joint is slower than ``v`` and the envelope
there allows more than ``hi``. The lead adapts per joint: after a tick in which the joint got
less than half the way to the target speed with the motor at its bound, it becomes half the speed change asked for (a
loaded or blocked joint: the lead shrinks and the torque tends to the envelope at the
joint's own speed, tau_stall when stalled); otherwise it doubles (a light joint accelerates
at its own pace).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from modgait.sim.defaults import DEFAULTS
from modgait.sim.episode_values import EpisodePlan
from modgait.sim.physics import engine
from modgait.sim.physics.body import BuiltRobot
from modgait.sim.robot.layout import RobotLayout

JointStates = Sequence[tuple[Any, ...]]  # per joint (angle, speed, reaction forces, motor torque)
# a joint counts as at its speed or torque limit within this share of the limit
LIMIT_SHARE = 0.98


class IdealServos:
    """``position`` and ``pid``: the servos of every problem stored before ``envelope``
    (the code of both is unchanged: a stored problem simulates bit for bit as before)."""

    needs_state: bool  # to be commanded every settle tick (the PID), with q and qd
    steps_work: bool  # before_step does something (the PID re-applies its torque)

    def __init__(self, built: BuiltRobot, layout: RobotLayout, plan: EpisodePlan) -> None:
        self.body = built.body
        self.joints = built.joint_indices
        self.torque = np.array([d.torque for d in layout.dofs]) * plan.torque_factors
        self.pid = plan.settings.servo == "pid"
        self.needs_state = self.pid
        self.steps_work = self.pid
        self.top_speed = DEFAULTS.servo_max_speed_rad_s
        n = len(self.joints)
        self._forces = self.torque.tolist()
        self._limits = self._forces  # the torque bound of the last command, per joint
        self._no_bias = [0.0] * n  # the position motor's torque is the joint's
        self._integral = np.zeros(n)
        self.hold = np.zeros(n)  # PID torque held over the control period
        if self.pid:  # switch pybullet's default velocity motors off
            engine.motors_off(self.body, self.joints)
        else:
            self._position_servos = engine.position_servos(
                self.body,
                self.joints,
                self._forces,
                DEFAULTS.servo_position_gain,
                DEFAULTS.servo_velocity_gain,
                DEFAULTS.servo_max_speed_rad_s,
            )

    def command(self, targets: np.ndarray | list[float], q: np.ndarray, qd: np.ndarray, dt: float) -> None:
        if not self.pid:
            self._position_servos(_floats(targets))
            return
        targets = np.asarray(targets)
        err = targets - q
        self._integral = np.clip(self._integral + err * dt, -1.0, 1.0)
        tau = DEFAULTS.pid_kp * err + DEFAULTS.pid_ki * self._integral - DEFAULTS.pid_kd * qd
        tau = np.clip(tau, -self.torque, self.torque)
        # DC-motor torque-speed curve: no drive torque left at the servo's top speed
        driving = tau * qd > 0.0
        fade = np.clip(1.0 - np.abs(qd) / DEFAULTS.servo_max_speed_rad_s, 0.0, 1.0)
        self.hold = np.where(driving, tau * fade, tau)
        self._limits = np.where(driving, self.torque * fade, self.torque).tolist()

    def before_step(self) -> None:
        # pybullet clears TORQUE_CONTROL after every step: re-apply the held torque
        if self.pid:
            engine.apply_torques(self.body, self.joints, self.hold.tolist())

    def observe(self, states: JointStates) -> None:
        """Nothing to learn from the joint states (the loop hands PID its q and qd)."""

    def tick_stats(self, states: JointStates) -> tuple[float, float, float, float, bool, bool]:
        if not self.pid:
            return _motor_stats(states, self._no_bias, self._limits, self.top_speed)
        # the energy rate as trials have always summed it, from pybullet's reported motor
        # torque (0 under pid's TORQUE_CONTROL): stored metrics and energy objectives unchanged
        energy = 0.0
        for st in states:
            energy += abs(st[1] * st[3])
        torques = self.hold.tolist()
        return (energy, *_stats(states, torques, torques, self._limits, self.top_speed)[1:])


class EnvelopeServos:
    """``envelope``: the torque-speed envelope of a DC servo (module docstring)."""

    needs_state = True  # commanded every settle tick with the states it observed
    steps_work = True  # the constant torque, applied before every step
    pid = False

    def __init__(self, built: BuiltRobot, layout: RobotLayout, plan: EpisodePlan) -> None:
        self.body = built.body
        self.joints = built.joint_indices
        torque = np.array([d.torque for d in layout.dofs]) * plan.torque_factors
        self.stall = torque.tolist()  # tau_stall per joint, perturbed like the other servos'
        self.top_speed = DEFAULTS.envelope_no_load_speed_rad_s
        n = len(self.joints)
        w0 = self.top_speed
        self._gain = DEFAULTS.envelope_position_gain_per_s
        self._margin = DEFAULTS.envelope_margin * w0
        self._min_lead, self._max_lead = DEFAULTS.envelope_min_lead * w0, 2.0 * w0
        self._lead = [self._min_lead] * n  # from rest, a servo starts with its stall torque
        self._start = [0.0] * n  # the joints' speeds at the last command
        self._speed = [0.0] * n  # the motors' target speeds of the last command
        self._half = list(self.stall)  # the motors' force bounds of the last command
        self._bias = [0.0] * n  # the constant torque added in every step
        self._states: JointStates = ()
        # pybullet clears TORQUE_CONTROL after every step: the constant part is applied again
        # before each one (a bound C call: this runs ~5,000 times a trial)
        self.before_step = engine.torque_applier(self.body, self.joints, self._bias)
        self._send = engine.velocity_commander(self.body, self.joints)

    def observe(self, states: JointStates) -> None:
        self._states = states

    def command(self, targets: np.ndarray | list[float], q: np.ndarray, qd: np.ndarray, dt: float) -> None:
        states = self._states or engine.joint_states(self.body, self.joints)
        w0, gain, margin = self.top_speed, self._gain, self._margin
        min_lead, max_lead = self._min_lead, self._max_lead
        lead, start, speed = self._lead, self._start, self._speed
        half, bias = self._half, self._bias
        # plain floats and branches: for a handful of joints this beats numpy's (and min/max's)
        # per-call overhead
        for j, (target, st, stall) in enumerate(zip(_floats(targets), states, self.stall, strict=True)):
            w = st[1]
            was = start[j]
            asked = speed[j] - was
            # the joint got less than half the way to the motor's target speed with the motor
            # at its bound: a loaded or blocked joint (short of it with the motor below its
            # bound is the contact solver's inexactness, no reason to ask for less)
            if (asked > 1e-9 or asked < -1e-9) and (w - was) / asked < 0.5 and abs(st[3]) >= 0.9 * half[j]:
                step = 0.5 * abs(asked)
                step = step if step > min_lead else min_lead
            else:
                step = 2.0 * lead[j]
                step = step if step < max_lead else max_lead
            lead[j] = step
            want = gain * (target - st[0])
            dv = (w0 if want > w0 else -w0 if want < -w0 else want) - w
            v = w + (step if dv > step else -step if dv < -step else dv)
            room = 1.0 - ((v if v >= 0.0 else -v) + margin) / w0
            drive = stall * room if room > 0.0 else 0.0
            start[j], speed[j] = w, v
            # half = (hi - lo) / 2 and bias = (hi + lo) / 2 of the bounds [lo, hi] (x - (-y)
            # is x + y exactly): hi = drive, lo = -stall driving forward, mirrored backward
            if v > 0.0:
                half[j], bias[j] = 0.5 * (drive + stall), 0.5 * (drive - stall)
            elif v < 0.0:
                half[j], bias[j] = 0.5 * (stall + drive), 0.5 * (stall - drive)
            else:
                half[j], bias[j] = 0.5 * (stall + stall), 0.5 * (stall - stall)
        self._send(speed, half)

    def tick_stats(self, states: JointStates) -> tuple[float, float, float, float, bool, bool]:
        # the joint's torque is the motor's plus the constant part; at its torque limit = the
        # motor at its bound (the joint's torque at hi or lo)
        return _motor_stats(states, self._bias, self._half, self.top_speed)


Servos = IdealServos | EnvelopeServos


def _floats(targets: np.ndarray | list[float]) -> list[float]:
    """The targets as plain floats (a planned run hands a list, a feedback controller numpy)."""
    return targets if isinstance(targets, list) else targets.tolist()


def make_servos(built: BuiltRobot, layout: RobotLayout, plan: EpisodePlan) -> Servos:
    """The servos of ``plan.settings.servo``; the velocity motors of ``envelope`` start
    holding the joints still (with the stall torque) until the first command."""
    if plan.settings.servo == "envelope":
        servos = EnvelopeServos(built, layout, plan)
        n = len(servos.joints)
        engine.velocity_motors(built.body, built.joint_indices, [0.0] * n, servos.stall)
        return servos
    return IdealServos(built, layout, plan)


def _motor_stats(
    states: JointStates, bias: Sequence[float], bounds: Sequence[float], top_speed: float
) -> tuple[float, float, float, float, bool, bool]:
    """``_stats`` of joints driven by pybullet's motor plus a constant torque ``bias`` (the
    joint's torque is motor + bias, the motor's part is bounded): the same sums in the same
    order, in one loop (it runs every control tick)."""
    energy, total, peak, fastest, at_speed, at_torque = 0.0, 0.0, 0.0, 0.0, False, False
    speed_bound = LIMIT_SHARE * top_speed
    for st, b, bound in zip(states, bias, bounds, strict=True):
        w, motor = st[1], st[3]
        p = w * (motor + b)
        energy += abs(p)
        if p > 0.0:
            total += p
            if p > peak:
                peak = p
        speed = abs(w)
        if speed > fastest:
            fastest = speed
        if speed >= speed_bound:
            at_speed = True
        if abs(motor) >= LIMIT_SHARE * bound:
            at_torque = True
    return energy, total, peak, fastest, at_speed, at_torque


def _stats(
    states: JointStates,
    torques: Sequence[float],
    bounded: Sequence[float],
    bounds: Sequence[float],
    top_speed: float,
) -> tuple[float, float, float, float, bool, bool]:
    """Over the joints: the sum of |tau * w| (the energy rate, summed in joint order as the
    episode always has), the sum and the max of the positive mechanical power tau * w, the
    largest |w|, whether a joint is within 2 % of the top speed, and whether a joint's
    bounded torque is within 2 % of its bound. ``torques`` are the joints' torques,
    ``bounded`` the part a bound limits. A NaN speed or torque makes the energy rate NaN."""
    energy, total, peak, fastest, at_speed, at_torque = 0.0, 0.0, 0.0, 0.0, False, False
    speed_bound = LIMIT_SHARE * top_speed
    for st, tau, part, bound in zip(states, torques, bounded, bounds, strict=True):
        w = st[1]
        p = w * tau
        energy += abs(p)
        if p > 0.0:
            total += p
            if p > peak:
                peak = p
        speed = abs(w)
        if speed > fastest:
            fastest = speed
        if speed >= speed_bound:
            at_speed = True
        if abs(part) >= LIMIT_SHARE * bound:
            at_torque = True
    return energy, total, peak, fastest, at_speed, at_torque
