"""What a simulated trial's record says, read from the physics apart from what the state machine believes: per pick
stage a :class:`robot.place_check.HoldMonitor` sampled every ``WATCH_S`` of simulated time from the lift until the
release, the tools' sensor traces, and key frames rendered at the moments that show the trial.

Units: millimetres, seconds (simulated).
"""

from __future__ import annotations

import io
from collections.abc import Callable

import mujoco
import numpy as np
from numpy.typing import NDArray

from robot.place_check import HoldMonitor, StageWatches
from robot.sim_cell import SimCell
from robot.sim_model import MM

WATCH_S = 0.02  # how often the evidence is sampled (s of simulated time)
DROP_MM = 15.0  # the object moved this far in the tool since it last held it: it was dropped (or slid out)
STAGE_TOOL = {"pick": "gripper", "first_pick": "suction"}
TOOL_BODIES = {"gripper": "ur5_tool", "suction": "ur3_tool"}
KEYFRAME_PX = (320, 240)
KEYFRAME_CAMERAS = {"perceive": "overview", "grasp": "overview", "lift": "overview", "place": "shelf"}

Keyframer = Callable[[SimCell, str], bytes]  # the cell, the moment → PNG bytes


def png_keyframe(cell: SimCell, moment: str) -> bytes:
    """A PNG of the cell at ``moment`` (:data:`KEYFRAME_PX`, MuJoCo's offscreen renderer): the whole cell, and the
    shelf close up for the place."""
    from PIL import Image

    from robot.cell_picture import cell_picture

    buffer = io.BytesIO()
    camera = KEYFRAME_CAMERAS.get(moment, "overview")
    Image.fromarray(cell_picture(cell, *KEYFRAME_PX, camera=camera)).save(buffer, format="PNG", optimize=True)
    return buffer.getvalue()


class TrialEvidence(StageWatches):
    """The evidence of one trial on object ``instance`` in ``cell`` (watched from construction on); ``keyframer``
    (None: no pictures) renders the moments asked for. :attr:`instance` follows the object the trial is about (a
    copy of the same product may be the one a tool took)."""

    def __init__(self, cell: SimCell, instance: int, keyframer: Keyframer | None = None) -> None:
        self.cell = cell
        self.instance = instance
        self.keyframer = keyframer
        self.keyframes: dict[str, bytes] = {}
        super().__init__()
        self._held_at: dict[str, NDArray[np.float64]] = {}
        m = cell.model
        self._tool_bodies = {
            tool: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body) for tool, body in TOOL_BODIES.items()
        }
        cell.watch(WATCH_S, self._sample)

    def in_tool(self, tool: str) -> NDArray[np.float64]:
        """The object's centre in the tool body's frame now (mm): the physical tool, not the arm's joints."""
        d, body = self.cell.data, self._tool_bodies[tool]
        R, p = d.xmat[body].reshape(3, 3), d.xpos[body] * MM
        return np.asarray(R.T @ (d.xpos[self.cell.body_of(self.instance)] * MM - p))

    def start(self, stage: str) -> None:
        """A stage's watch begins (its lift): the object's place in the tool is the reference."""
        self.monitors[stage] = HoldMonitor()
        self.monitors[stage].start(self.cell.time_s)
        self._held_at[stage] = self.in_tool(STAGE_TOOL[stage])

    def stop(self, stage: str) -> None:
        """A stage's watch ends (the release), unless it never began or has already ended."""
        if self.watching(stage):
            self.monitors[stage].stop(self.cell.time_s)

    def held(self, stage: str, touching: frozenset[int]) -> bool:
        """Held: the tool touches the object as holding it (both pads / the cup with vacuum), or the object has
        not moved in the tool by more than ``DROP_MM`` since it last did (a contact that flickers for a step is no
        drop, nor is an object that turns a little in the fingers as the cup lets go of it at a hand-over and is
        held again: "without dropping it")."""
        if self.instance in touching:
            self._held_at[stage] = self.in_tool(STAGE_TOOL[stage])
            return True
        ref = self._held_at.get(stage)
        return ref is not None and float(np.linalg.norm(self.in_tool(STAGE_TOOL[stage]) - ref)) < DROP_MM

    def _sample(self) -> None:
        t = self.cell.time_s
        grip = self.cell.held_by("gripper")
        cup = self.cell.held_by("suction")
        for stage, touching in (("pick", grip), ("first_pick", cup)):
            if self.watching(stage):
                self.monitors[stage].sample(t, self.held(stage, touching))
        g, s = self.cell.gripper, self.cell.suction
        self.traces["gripper"].append([round(t, 3), round(g.opening_mm, 2), float(g.object_detected)])
        self.traces["suction"].append(
            [round(t, 3), float(s.vacuum), round(s.signal.fast, 4), round(s.signal.slow, 4), float(s.well_attached)]
        )

    def keyframe(self, moment: str) -> None:
        """Render ``moment`` once (the first time it comes), where pictures are wanted."""
        if self.keyframer is not None and moment not in self.keyframes:
            self.keyframes[moment] = self.keyframer(self.cell, moment)


__all__ = ["DROP_MM", "WATCH_S", "Keyframer", "TrialEvidence", "png_keyframe"]
