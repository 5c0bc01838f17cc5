"""One cell description for the simulated and the real cell: the simulated layout is made from the cell file, field
by field; what the simulation cannot build is refused naming the file's field."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from robot.cell_file import CellDescription, Pose, default_cell, dump_cell, load_cell, parse_cell
from robot.robotiq import ROBOTIQ_2F_85, ROBOTIQ_2F_140
from robot.sim_camera import looking_down
from robot.sim_layout import SimCellLayout, sim_layout
from robot.sim_model import MM, build_mjcf

BUNDLED = Path(__file__).resolve().parents[2] / "robot" / "cells" / "paper.toml"


def test_the_default_layout_is_the_paper_cell_file() -> None:
    assert SimCellLayout.from_cell(default_cell()) == SimCellLayout()
    assert sim_layout(load_cell(BUNDLED)) == SimCellLayout()  # the hand-written file, too


def test_every_simulated_field_comes_from_the_description() -> None:
    desc, lay = default_cell(), SimCellLayout()
    # the numbers whose reach and home joints tests/robot/test_sim_arms.py checks
    assert lay.ur5_base_xyz_mm == (0.0, 670.0, 100.0) and lay.ur5_base_yaw_deg == -90.0
    assert lay.ur3_base_xyz_mm == (0.0, -330.0, 100.0) and lay.ur3_base_yaw_deg == 90.0
    assert lay.gripper_tcp_mm == 145.0 and lay.suction_tcp_mm == 120.0 and lay.table_top_z_mm == -8.0
    np.testing.assert_allclose(lay.T_world_ur5_base, desc.arms["ur5"].T_world_base, atol=1e-12)
    np.testing.assert_allclose(lay.T_world_ur3_base, desc.arms["ur3"].T_world_base, atol=1e-12)
    assert lay.ur5_home_joints == desc.arms["ur5"].home_rad and lay.ur3_home_joints == desc.arms["ur3"].home_rad
    np.testing.assert_allclose(lay.T_flange_gripper, desc.tools.gripper.tcp.T, atol=1e-12)
    np.testing.assert_allclose(lay.T_flange_cup, desc.tools.suction.tcp.T, atol=1e-12)
    np.testing.assert_allclose(lay.T_flange_wrist_cam, desc.arms["ur5"].hand_eye.T, atol=1e-12)  # type: ignore[union-attr]
    from capture.cell import DEFAULT_T_FLANGE_CAM

    np.testing.assert_allclose(lay.T_flange_wrist_cam, DEFAULT_T_FLANGE_CAM, atol=1e-12)  # capture's nominal one
    assert lay.cup_radius_mm == desc.tools.suction.cup_radius_mm and lay.gripper is ROBOTIQ_2F_140
    for tote, spec in (
        (lay.cluttered_tote, desc.totes["cluttered"]),
        (lay.uncluttered_tote, desc.totes["uncluttered"]),
    ):
        np.testing.assert_allclose(tote.T_world_tote, spec.pose.T, atol=1e-12)
        assert (tote.inner_mm, tote.wall_mm) == (spec.inner_mm, spec.wall_mm)
    # the simulated shelf's bins are the file's bins
    sim_bins, file_bins = lay.shelf.T_world_bins(), desc.shelf.bins
    assert len(sim_bins) == len(file_bins) == 6
    for T, b in zip(sim_bins, file_bins, strict=True):
        np.testing.assert_allclose(T, b.pose.T, atol=1e-9, err_msg=b.name)
    x, y, z = lay.fixed_camera_mm
    np.testing.assert_allclose(looking_down((x, y, 0.0), z), desc.camera.T_world_cam, atol=1e-12)
    assert lay.camera_intrinsics == desc.camera.intrinsics.as_dict()


def _geom_pos_mm(model: mujoco.MjModel, name: str) -> np.ndarray:
    pos: np.ndarray = np.asarray(model.geom(name).pos) * MM
    return pos


def test_a_tote_moved_in_the_cell_file_moves_in_the_simulation(tmp_path: Path) -> None:
    desc = default_cell()
    moved_tote = dataclasses.replace(desc.totes["uncluttered"], pose=Pose((400.0, 60.0, 0.0), (0.0, 0.0, 30.0)))
    moved_shelf = dataclasses.replace(desc.shelf, pose=Pose((-420.0, 640.0, -8.0), (0.0, 0.0, 10.0)))
    moved = dataclasses.replace(desc, totes={**desc.totes, "uncluttered": moved_tote}, shelf=moved_shelf)
    path = tmp_path / "moved.toml"
    path.write_text(dump_cell(moved))
    before = mujoco.MjModel.from_xml_string(build_mjcf(SimCellLayout(), []))
    after = mujoco.MjModel.from_xml_string(build_mjcf(SimCellLayout.from_cell(load_cell(path)), []))
    # the tote's floor board: centred under its floor's centre, turned 30° about z
    np.testing.assert_allclose(_geom_pos_mm(before, "uncluttered_tote_0"), [330.0, 0.0, -4.0], atol=1e-6)
    np.testing.assert_allclose(_geom_pos_mm(after, "uncluttered_tote_0"), [400.0, 60.0, -4.0], atol=1e-6)
    quat = np.asarray(after.geom("uncluttered_tote_0").quat)
    assert math.degrees(2 * math.atan2(quat[3], quat[0])) == pytest.approx(30.0)
    # the walls went with it: each wall's centre kept its place in the tote's frame (the MJCF has 6 digits: 1 µm)
    T_tote = moved_tote.pose.T
    for i in range(1, 5):
        local = np.linalg.inv(desc.totes["uncluttered"].pose.T) @ np.append(
            _geom_pos_mm(before, f"uncluttered_tote_{i}"), 1
        )
        np.testing.assert_allclose(_geom_pos_mm(after, f"uncluttered_tote_{i}"), (T_tote @ local)[:3], atol=1e-2)
    # the shelf moved; the cluttered tote stayed
    assert np.linalg.norm(_geom_pos_mm(after, "shelf_0") - _geom_pos_mm(before, "shelf_0")) > 30.0
    for i in range(5):
        np.testing.assert_allclose(
            _geom_pos_mm(after, f"cluttered_tote_{i}"), _geom_pos_mm(before, f"cluttered_tote_{i}"), atol=1e-9
        )


def test_the_gripper_model_of_the_cell_file_is_the_simulated_one() -> None:
    doc = tomllib.loads(dump_cell(default_cell()))
    doc["tools"]["gripper"]["model"] = "2f-85"
    lay = SimCellLayout.from_cell(parse_cell(doc))
    assert lay.gripper is ROBOTIQ_2F_85
    for layout, model in ((SimCellLayout(), ROBOTIQ_2F_140), (lay, ROBOTIQ_2F_85)):
        m = mujoco.MjModel.from_xml_string(build_mjcf(layout, []))
        np.testing.assert_allclose(m.joint("left_slide").range, [0.0, model.stroke_mm / 2 / MM])
        np.testing.assert_allclose(m.actuator("fingers").forcerange, [-model.force_n[1], model.force_n[1]])
        np.testing.assert_allclose(np.asarray(m.geom("left_pad").size) * 2 * MM, model.pad_mm, atol=1e-9)


def _changed(**changes: Any) -> CellDescription:
    """The default cell with one arm, tote, camera or tool replaced (``role=record``)."""
    desc = default_cell()
    arms, totes, tools = dict(desc.arms), dict(desc.totes), desc.tools
    for key, value in changes.items():
        if key in arms:
            arms[key] = value
        elif key in totes:
            totes[key] = value
        elif key in ("gripper", "suction"):
            tools = dataclasses.replace(tools, **{key: value})
        else:
            desc = dataclasses.replace(desc, **{key: value})
    return dataclasses.replace(desc, arms=arms, totes=totes, tools=tools)


_D = default_cell()
REFUSED = [
    (
        _changed(ur5=dataclasses.replace(_D.arms["ur5"], base=Pose((0.0, 670.0, 100.0), (5.0, 0.0, -90.0)))),
        r"^arms\.ur5\.base: the simulated cell stands it level on the table \(rpy = \[0, 0, yaw\]\), got rpy \[5\.0",
    ),
    (
        _changed(ur3=dataclasses.replace(_D.arms["ur3"], base=Pose((0.0, -330.0, -20.0), (0.0, 0.0, 90.0)))),
        r"^arms\.ur3\.base\.xyz\[2\]: the base stands on a riser above the table top \(table_top_z_mm = -8\), got -20",
    ),
    (
        _changed(ur5=dataclasses.replace(_D.arms["ur5"], model="ur3")),
        r"^arms\.ur5\.model: the simulated cell has a UR5",
    ),
    (_changed(ur5=dataclasses.replace(_D.arms["ur5"], hand_eye=None)), r"^arms\.ur5\.hand_eye: missing"),
    (
        _changed(ur3=dataclasses.replace(_D.arms["ur3"], hand_eye=Pose((0.0, 0.0, 40.0)))),
        r"^arms\.ur3\.hand_eye: the simulated cell has no camera on the UR3",
    ),
    (
        _changed(cluttered=dataclasses.replace(_D.totes["cluttered"], pose=Pose(rpy_deg=(0.0, 3.0, 0.0)))),
        r"^totes\.cluttered\.pose: the simulated cell stands it level",
    ),
    (
        _changed(shelf=dataclasses.replace(_D.shelf, pose=Pose((-380.0, 670.0, -8.0), (0.0, -10.0, 0.0)))),
        r"^shelf\.pose: the simulated cell stands it level",
    ),
    (
        _changed(camera=dataclasses.replace(_D.camera, pose=Pose((0.0, 0.0, 700.0), (150.0, 0.0, 0.0)))),
        r"^camera\.pose: the simulated fixed camera looks straight down .*got rpy \[150\.0, 0\.0, 0\.0\]",
    ),
    (
        _changed(camera=dataclasses.replace(_D.camera, pose=Pose((0.0, 0.0, 700.0), (180.0, 0.0, 90.0)))),
        r"^camera\.pose: the simulated fixed camera looks straight down with the image x along world x",
    ),
    (
        _changed(gripper=dataclasses.replace(_D.tools.gripper, tcp=Pose((0.0, 10.0, 145.0)))),
        r"^tools\.gripper\.tcp: the simulated tools sit on the flange's axis, .*got xyz \[0\.0, 10\.0, 145\.0\]",
    ),
    (
        _changed(suction=dataclasses.replace(_D.tools.suction, tcp=Pose((0.0, 0.0, 120.0), (0.0, 0.0, 45.0)))),
        r"^tools\.suction\.tcp: the simulated tools sit on the flange's axis",
    ),
    (
        _changed(suction=dataclasses.replace(_D.tools.suction, arm="ur5")),
        r"^tools\.suction\.arm: the simulated cell carries the suction on the ur3, got 'ur5'",
    ),
]


@pytest.mark.parametrize(("desc", "message"), REFUSED, ids=[m.split(":")[0].strip("^\\") for _, m in REFUSED])
def test_what_the_simulation_cannot_build_is_refused_by_the_files_field(desc: CellDescription, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        SimCellLayout.from_cell(desc)


def test_the_layout_itself_checks_its_fields() -> None:
    with pytest.raises(ValueError, match=r"^gripper_tcp_mm: the pads' centre is at least 94 mm out"):
        SimCellLayout(gripper_tcp_mm=90.0)
    with pytest.raises(ValueError, match=r"^ur5_home_joints: expected 6 joint angles"):
        SimCellLayout(ur5_home_joints=(0.0,) * 5)
    with pytest.raises(ValueError, match=r"^ur3_base_xyz_mm: above the table top"):
        SimCellLayout(ur3_base_xyz_mm=(0.0, -330.0, -50.0))
