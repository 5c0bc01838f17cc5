"""A placement trial on the real cell: the simulated cell's chains (:class:`robot.sim_placement.SimPlacementCell`,
the same perception, planning, suction pick, presentation, grasp and place code) over the real hardware
(:class:`robot.real_cell.RealCell`), judged by the tools' signals (:class:`robot.real_cell.SignalEvidence`) and the
operator, who confirms each place (:mod:`robot.operator`).

Units: millimetres, seconds (wall clock); ``T_world_*`` in the cell's world frame.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from capture.hardware import ArmError
from robot.cell_spec import CellDescription
from robot.grasps import ProductGeometry
from robot.hardware import ToolError
from robot.operator import Operator, PlaceQuestion
from robot.perception import Perceiver, Perception
from robot.real_cell import CellCameras, RealCell, SignalEvidence
from robot.shelf_bins import BinContents
from robot.sim_placement import SimPlacementCell

log = logging.getLogger(__name__)


class RealPlacementCell(SimPlacementCell):
    """One trial's :class:`robot.placement_fsm.PlacementCell` on ``cell``: object ``question.instance`` to bin
    ``question.bin_name``, seen by ``cameras`` through ``perceiver``; ``operator`` confirms the place."""

    def __init__(
        self,
        cell: RealCell,
        cameras: CellCameras,
        perceiver: Perceiver,
        catalog: Mapping[str, ProductGeometry],
        description: CellDescription,
        question: PlaceQuestion,
        operator: Operator,
        keyframes: bool = True,
        bins: BinContents | None = None,
    ) -> None:
        self.real_cell, self.cameras = cell, cameras
        self.operator, self.question = operator, question
        self.confirmed: bool | None = None  # the operator's answer, once asked
        evidence = SignalEvidence(cell, cameras, question.instance, keyframes)
        cell.ur5.mark()
        cell.ur3.mark()
        super().__init__(
            cell,
            cameras,
            perceiver,
            catalog,
            description,
            question.instance,
            question.bin_name,
            evidence=evidence,
            bins=bins,
        )

    def uncluttered_view(self) -> NDArray[np.float64]:
        """The cell file's ``[uncluttered_camera]`` (the second of :attr:`cameras`' views)."""
        if len(self.cameras.views) < 2:
            raise ToolError(
                "this cell has no camera over the uncluttered tote (the cell file's [uncluttered_camera]): the "
                "active method cannot see an object it set down there"
            )
        return self.cameras.views[1][1].copy()

    def _object_pixel(self, perception: Perception) -> tuple[int, int]:
        """Where the trial's object is in the image: a real cell does not track its objects, so in the clear tote
        the largest object mask's centre, in the clutter the centre of the product's brand-name mask nearest where
        the operator laid the object (the benchmark's stored pose, projected: right for the first pick of a scene,
        a guess after others moved it), else that place itself. Nearest, not best scored: a brand-name FCN names
        products, not instances, and of two copies side by side the better seen may be the other one."""
        laid = self._pixel_of(self.instance)
        if self.where == "uncluttered":  # set down alone in the clear tote: the largest object there is it
            masks = sorted((o.mask for o in perception.objects), key=lambda m: -int(np.count_nonzero(m)))
            centres = [c for c in map(_centre, masks) if c is not None]
        else:
            found = [c for c in (_centre(b.mask) for b in self._brands(perception)) if c is not None]
            centres = sorted(found, key=lambda c: (c[0] - laid[0]) ** 2 + (c[1] - laid[1]) ** 2)
        return centres[0] if centres else laid

    def place_confirmed(self) -> bool:
        """The operator's word: in the designated bin, brand name out."""
        self.confirmed = self.operator.confirm_place(self.question)
        return self.confirmed

    def tidy(self) -> None:
        """After a trial the machine ended: the vacuum off, the gripper open where it still holds something (the
        object is where the trial left it, as in the simulation), both arms home by checked moves — an arm the
        planner will not send straight home goes back the way it came until it can
        (:meth:`robot.real_arm.CheckedArm.go_home`); :class:`capture.hardware.ArmError` where even that gives
        out, for the operator: a real arm is not put anywhere."""
        cell = self.real_cell
        if cell.suction.vacuum:
            cell.suction.vacuum_off()
            self.evidence.stop("first_pick")
            cell.wait(0.5)
        with contextlib.suppress(ToolError):
            if cell.gripper.object_detected:
                cell.gripper.open()
        cell.after_moves(None)
        for arm, home in ((cell.ur3, cell.layout.ur3_home_joints), (cell.ur5, cell.layout.ur5_home_joints)):
            target = np.asarray(home, np.float64)
            if not np.allclose(arm.actual_joints(), target, atol=1e-3):
                try:
                    arm.go_home(target)
                except ArmError as e:
                    raise ArmError(f"{e}: jog it clear, then run the same command again") from e


def _centre(mask: NDArray[np.bool_]) -> tuple[int, int] | None:
    """The mean pixel (column, row) of ``mask``; None for an empty one."""
    rows, cols = np.nonzero(mask)
    return (round(float(cols.mean())), round(float(rows.mean()))) if len(rows) else None
