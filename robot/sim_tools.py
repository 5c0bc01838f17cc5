"""The simulated cell's tools: a Robotiq 2F two-finger gripper (the layout's model, a 2F-140 by default) and a vacuum
suction cup, both acting through MuJoCo physics (see :mod:`robot.sim_model` for their bodies).

Units: millimetres, newtons, seconds at the interfaces; MuJoCo's metres inside. Time passes only while the cell steps
physics: a gripper command steps it until the fingers stop; the suction cup is updated on every step of the cell.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

import mujoco
import numpy as np

from robot.hardware import GripperError, ToolError
from robot.robotiq import GripperModel, gripper_model
from robot.sim_model import MM, PRODUCT_GROUP
from robot.suction_signal import SuctionSignal, SuctionThresholds


class Physics(Protocol):
    """What a tool needs of the cell: the model and data, and stepping (every step runs the cell's hooks)."""

    model: mujoco.MjModel
    data: mujoco.MjData

    def step(self, steps: int = 1) -> None: ...


def _fraction(name: str, value: float) -> float:
    if not (math.isfinite(value) and 0.0 <= value <= 1.0):
        raise GripperError(f"{name}: a fraction in [0, 1] expected, got {value}")
    return float(value)


def model_gripper(model: mujoco.MjModel) -> GripperModel:
    """The Robotiq model a cell's MJCF was built with (its custom text ``gripper_model``, see
    :func:`robot.sim_model.build_mjcf`)."""
    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXT, "gripper_model")
    if i < 0:
        raise GripperError("the model names no gripper (custom text 'gripper_model'): build it with build_mjcf")
    adr, size = int(model.text_adr[i]), int(model.text_size[i])
    return gripper_model(bytes(model.text_data[adr : adr + size]).rstrip(b"\0").decode())


class SimGripper:
    """The cell's Robotiq 2F in the simulation (:attr:`model`: its stroke, force and speed ranges, from the MJCF),
    implementing :class:`robot.hardware.Gripper`.

    Speed and force are fractions of the model's ranges, as on the real gripper's registers (a 2F-140: 30–250 mm/s,
    10–125 N). A command ramps the position target of the finger actuator at the commanded speed with the commanded
    force limit and steps physics until the fingers stop: at the target (Robotiq ``OBJ`` = 3), or stalled short of it
    (``OBJ`` = 2 while closing: an object between the fingers; 1 while opening). :attr:`object_detected` is live, as
    the Robotiq's status register is: if the object slips out, the fingers close on and it turns False.
    """

    def __init__(self, physics: Physics, *, stall_mm: float = 1.0, timeout_s: float = 2.0) -> None:
        self._physics = physics
        self._stall_m = stall_mm / MM
        self._timeout_s = timeout_s
        self._active = False
        self.bind()

    def bind(self) -> None:
        """Look the gripper's model, the finger joints and the actuator up in the (new) model; the fingers stand
        fully open."""
        m, d = self._physics.model, self._physics.data
        self.model = model_gripper(m)
        self._open_m = self.model.stroke_mm / 2 / MM  # each finger's travel
        self._act = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "fingers")
        for side in ("left", "right"):
            joint = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{side}_slide")
            d.qpos[m.jnt_qposadr[joint]] = self._open_m
        joint = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "left_slide")
        self._qadr, self._vadr = int(m.jnt_qposadr[joint]), int(m.jnt_dofadr[joint])
        self.pads = frozenset(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{s}_pad") for s in ("left", "right"))
        d.ctrl[self._act] = self._target_m = self._open_m

    def activate(self) -> None:
        self._active = True

    def open(self, speed: float = 1.0, force: float = 0.5) -> None:
        self._move(self._open_m, _fraction("speed", speed), _fraction("force", force))

    def close(self, speed: float = 1.0, force: float = 0.5) -> bool:
        self._move(0.0, _fraction("speed", speed), _fraction("force", force))
        return self.object_detected

    def move_to_mm(self, opening_mm: float, speed: float = 1.0, force: float = 0.5) -> None:
        """Open or close to ``opening_mm`` between the pads (clipped to the stroke), as the Robotiq's POS register
        does: a release that opens only as far as needed keeps a finger from hitting what is beside it."""
        if not math.isfinite(opening_mm):
            raise ValueError(f"opening_mm: a finite width (mm), got {opening_mm}")
        target = min(max(opening_mm / 2 / MM, 0.0), self._open_m)
        self._move(target, _fraction("speed", speed), _fraction("force", force))

    @property
    def object_detected(self) -> bool:
        # closing and stopped short of the closed position: something is between the pads
        return self._target_m == 0.0 and self._half_m() > self._stall_m

    @property
    def opening_mm(self) -> float:
        return 2.0 * self._half_m() * MM

    def _half_m(self) -> float:
        return float(self._physics.data.qpos[self._qadr])

    def _move(self, target_m: float, speed: float, force: float) -> None:
        if not self._active:
            raise GripperError("gripper not activated: call activate() first (the Robotiq needs SET ACT 1)")
        m, d = self._physics.model, self._physics.data
        newtons = self.model.force_at(force)
        m.actuator_forcerange[self._act] = (-newtons, newtons)
        rate = self.model.speed_at(speed) / 2 / MM  # per finger, m/s
        self._target_m = target_m
        dt = float(m.opt.timestep)
        steps = int((self._open_m / rate + self._timeout_s) / dt)
        still = 0
        for _ in range(steps):
            ctrl = float(d.ctrl[self._act])
            d.ctrl[self._act] = (
                target_m if abs(target_m - ctrl) <= rate * dt else ctrl + math.copysign(rate * dt, target_m - ctrl)
            )
            self._physics.step(1)
            q, v = float(d.qpos[self._qadr]), float(d.qvel[self._vadr])
            if abs(q - target_m) < 0.2 / MM and d.ctrl[self._act] == target_m:
                return  # at the requested position
            still = still + 1 if abs(v) < 0.005 else 0
            if still >= 10 and abs(q - float(d.ctrl[self._act])) > self._stall_m:
                # stalled on something: command the end position so the force limit, not the ramp, sets the grip
                d.ctrl[self._act] = target_m
                self._physics.step(15)
                return
        raise GripperError(f"fingers did not stop within {steps * dt:.1f} s (opening {self.opening_mm:.1f} mm)")


@dataclass(frozen=True)
class SealModel:
    """How the cup seals. ``points`` lip points on the lip circle (``radius_mm``) are cast along the cup's axis from
    ``ray_back_mm`` inside the cup, every ``seal_every`` physics steps; a point seals where its ray hits the same
    product as the centre ray within ``gap_mm`` of the lip plane (the bellows give that much). The leak grows
    linearly with the unsealed fraction: at ``leak_limit`` of the lip open the pump reaches no vacuum at all.
    ``max_force_n``: the holding force at full vacuum (the cup's area times the pump's vacuum); ``vacuum_tau_s``:
    how fast the vacuum follows the seal; ``noise``: σ of the sensor's reading (vacuum level units)."""

    radius_mm: float = 15.0
    points: int = 16
    ray_back_mm: float = 5.0
    gap_mm: float = 2.5
    leak_limit: float = 0.3
    max_force_n: float = 40.0
    vacuum_tau_s: float = 0.04
    noise: float = 0.02
    seal_every: int = 5

    def level(self, seal: float) -> float:
        """The vacuum level (0 atmospheric … 1 the pump's full vacuum) a lip sealed on ``seal`` of its length holds."""
        return min(1.0, max(0.0, 1.0 - (1.0 - seal) / self.leak_limit))


class SimSuction:
    """The vacuum cup in the simulation, implementing :class:`robot.hardware.Suction`.

    On every physics step (:meth:`on_step`, called by the cell) the seal is sampled by rays from the lip circle
    (:class:`SealModel`): the vacuum follows it, the adhesion actuator's pull follows the vacuum, and the noisy raw
    reading feeds :class:`robot.suction_signal.SuctionSignal` at simulated time. A cup on a face centre seals all
    round; near an edge part of the lip hangs over nothing, and on a curved wall the lip lifts off the surface away
    from the top line: both leak, as in the paper's Fig. 7. ``thresholds``: per product slug, chosen with
    :meth:`expect`; ``default`` otherwise.
    """

    def __init__(
        self,
        physics: Physics,
        rng: np.random.Generator,
        *,
        tcp_mm: float,
        seal: SealModel | None = None,
        thresholds: Mapping[str, SuctionThresholds] | None = None,
        default: SuctionThresholds | None = None,
    ) -> None:
        self._physics = physics
        self._rng = rng
        self.seal_model = seal or SealModel()
        self._tcp_m = tcp_mm / MM
        self._thresholds = dict(thresholds or {})
        self._default = default or SuctionThresholds()
        self.signal = SuctionSignal(self._default)
        self._on = False
        self.level = 0.0  # the vacuum the cup holds now (noise-free)
        self.reading = 0.0  # what the sensor reads (with noise)
        self.last_seal = 0.0
        a = 2 * math.pi * np.arange(self.seal_model.points) / self.seal_model.points
        r = self.seal_model.radius_mm / MM
        self._lip = np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)], axis=1)  # in the cup frame
        self._group = np.zeros(6, np.uint8)
        self._group[PRODUCT_GROUP] = 1
        self._geomid = np.zeros(1, np.int32)
        self._noise: list[float] = []
        self._noise_at = 0
        self._countdown = 0
        self._goal = 0.0
        self.bind()

    def bind(self) -> None:
        """Look the cup up in the (new) model; the vacuum is off."""
        m = self._physics.model
        self._body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "ur3_tool")
        self._act = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "vacuum")
        self.cup_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "suction_cup")
        m.actuator_gainprm[self._act, 0] = self.seal_model.max_force_n
        # the first-order lag of the vacuum behind the seal, per physics step
        self._alpha = 1.0 - math.exp(-float(m.opt.timestep) / self.seal_model.vacuum_tau_s)
        self._on = False
        self.level = self.reading = self.last_seal = 0.0
        self.signal = SuctionSignal(self.signal.thresholds)
        self._physics.data.ctrl[self._act] = 0.0

    def reseed(self, rng: np.random.Generator) -> None:
        """Draw the sensor's noise from ``rng`` from now on (a scene replayed with the same seed reads the same)."""
        self._rng = rng
        self._noise = []
        self._noise_at = 0

    def set_thresholds(self, thresholds: Mapping[str, SuctionThresholds]) -> None:
        """Per-product thresholds from now on (product slug → thresholds; the defaults for any other)."""
        self._thresholds = dict(thresholds)

    def expect(self, slug: str | None) -> None:
        """Use the thresholds of product ``slug`` (the default ones for None or an unknown slug)."""
        th = self._thresholds.get(slug, self._default) if slug is not None else self._default
        self.signal.thresholds = th

    def vacuum_on(self) -> None:
        t = float(self._physics.data.time)
        if not self._on and self.level == 0.0:
            self.reading = 0.0
            self.signal.update(t, 0.0)  # vented since the last reading: the filters decay over the gap
        self._on = True
        self._countdown = 0
        self.signal.switched_on(t)

    def vacuum_off(self) -> None:
        self._on = False
        self.signal.switched_off(float(self._physics.data.time))

    @property
    def vacuum(self) -> bool:
        return self._on

    @property
    def something_on_tip(self) -> bool:
        return self.signal.something_on_tip

    @property
    def well_attached(self) -> bool:
        return self.signal.well_attached

    def seal(self) -> tuple[float, int]:
        """The fraction of the lip sealed now and the product geom it seals on (-1: none)."""
        m, d = self._physics.model, self._physics.data
        sm = self.seal_model
        R = d.xmat[self._body].reshape(3, 3)
        axis = np.ascontiguousarray(R[:, 2])
        back = sm.ray_back_mm / MM
        centre = d.xpos[self._body] + axis * (self._tcp_m - back)
        gid = self._geomid
        dist = mujoco.mj_ray(m, d, centre, axis, self._group, 0, self._body, gid)
        target = int(gid[0])
        limit = back + sm.gap_mm / MM
        if dist < 0 or dist > limit:
            return 0.0, -1
        sealed = 0
        points = centre + self._lip @ R.T
        group, body, ray = self._group, self._body, mujoco.mj_ray
        for i in range(len(points)):
            dist = ray(m, d, points[i], axis, group, 0, body, gid)
            if 0 <= dist <= limit and gid[0] == target:
                sealed += 1
        return sealed / sm.points, target

    def on_step(self) -> None:
        """Before each physics step: the seal (every ``seal_every`` steps: it changes over tens of ms, rays cost),
        the vacuum, the adhesion's pull, one sensor reading."""
        if not self._on:
            if self.level < 1e-6:
                self.level = 0.0  # off and vented: nothing changes, nothing to read until switched on again
                return
            self.last_seal = goal = 0.0
        else:
            if self._countdown <= 0:
                self.last_seal, _ = self.seal()
                self._countdown = self.seal_model.seal_every
                self._goal = self.seal_model.level(self.last_seal)
            self._countdown -= 1
            goal = self._goal
        self.level += self._alpha * (goal - self.level)
        d = self._physics.data
        d.ctrl[self._act] = self.level if self._on else 0.0
        if self._noise_at >= len(self._noise):
            self._noise = self._rng.normal(0.0, self.seal_model.noise, 1024).tolist()
            self._noise_at = 0
        self.reading = self.level + self._noise[self._noise_at]
        self._noise_at += 1
        self.signal.update(d.time, self.reading)


__all__ = ["Physics", "SealModel", "SimGripper", "SimSuction", "ToolError", "model_gripper"]
