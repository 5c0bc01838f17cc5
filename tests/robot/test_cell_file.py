"""The cell description file: the paper's cell round-trips through TOML, every bad field is named, unknown keys are
refused by name (the simulated layout made from a file: ``test_sim_layout.py``)."""

from __future__ import annotations

import copy
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from robot.backends import open_arm, open_gripper, open_suction
from robot.cell_file import Pose, default_cell, dump_cell, load_cell, parse_cell, save_cell

BUNDLED = Path(__file__).resolve().parents[2] / "robot" / "cells" / "paper.toml"
Doc = dict[str, Any]


def _document() -> Doc:
    return tomllib.loads(dump_cell(default_cell()))


def test_the_default_cell_round_trips_and_is_the_bundled_file(tmp_path: Path) -> None:
    cell = default_cell()
    assert parse_cell(tomllib.loads(dump_cell(cell))) == cell
    assert load_cell(BUNDLED) == cell
    path = tmp_path / "cell.toml"
    save_cell(cell, path)
    assert load_cell(path) == cell
    assert [p.name for p in tmp_path.iterdir()] == ["cell.toml"]  # no temporary file left


def test_the_paper_cell_geometry() -> None:
    cell = default_cell()
    ur5, ur3 = cell.arms["ur5"], cell.arms["ur3"]
    assert (ur5.model, ur3.model) == ("ur5", "ur3") and ur5.host is None
    assert np.linalg.norm(ur5.T_world_base[:3, 3] - ur3.T_world_base[:3, 3]) == pytest.approx(1000.0)
    clutter = cell.totes["cluttered"]
    np.testing.assert_allclose(clutter.pose.T, np.eye(4))  # the world frame is its floor's centre
    assert clutter.inner_mm == (400.0, 300.0, 150.0)
    # both totes lie between the two bases (their centres project inside the segment between them)
    a, b = ur5.T_world_base[:2, 3], ur3.T_world_base[:2, 3]
    for tote in cell.totes.values():
        s = float(np.dot(tote.pose.T[:2, 3] - a, b - a) / np.dot(b - a, b - a))
        assert 0.0 < s < 1.0
    # each base's x axis (the DH base, toward the arm's home reach) points at the totes
    np.testing.assert_allclose(ur5.T_world_base[:3, 0], [0.0, -1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(ur3.T_world_base[:3, 0], [0.0, 1.0, 0.0], atol=1e-12)
    # the bases stand on risers above the table, the cluttered tote's floor board on it
    assert ur5.base.xyz_mm[2] > cell.table_top_z_mm and ur3.base.xyz_mm[2] > cell.table_top_z_mm
    assert cell.table_top_z_mm == -cell.totes["cluttered"].wall_mm
    cam = cell.camera.T_world_cam
    np.testing.assert_allclose(cam[:3, 3], [0.0, 0.0, 700.0], atol=1e-9)
    np.testing.assert_allclose(cam[:3, 2], [0.0, 0.0, -1.0], atol=1e-12)  # looking straight down
    assert cell.camera.intrinsics.as_dict() == {
        "fx": 615.0,
        "fy": 615.0,
        "cx": 320.0,
        "cy": 240.0,
        "width": 640,
        "height": 480,
    }
    bins = cell.shelf.bins
    assert [b.name for b in bins] == ["A1", "A2", "A3", "B1", "B2", "B3"]
    assert len({b.pose.xyz_mm[2] for b in bins}) == 2 and len({b.pose.xyz_mm[1] for b in bins}) == 3  # 2 rows × 3
    np.testing.assert_allclose(cell.shelf.bin("B2").opening, [1.0, 0.0, 0.0], atol=1e-12)
    # neighbouring bins one inner width (or height) and one board apart; the bottom floor above the shelf's foot
    a1, a2, b1 = cell.shelf.bin("A1"), cell.shelf.bin("A2"), cell.shelf.bin("B1")
    assert a2.pose.xyz_mm[1] - a1.pose.xyz_mm[1] == pytest.approx(200.0 + 12.0)
    assert b1.pose.xyz_mm[2] - a1.pose.xyz_mm[2] == pytest.approx(230.0 + 12.0)
    assert a1.pose.xyz_mm[2] == pytest.approx(cell.shelf.pose.xyz_mm[2] + 60.0) and a1.inner_mm == (220.0, 200.0, 230.0)
    with pytest.raises(KeyError, match="no bin 'C1'"):
        cell.shelf.bin("C1")
    gripper = cell.tools.gripper
    assert gripper.arm == "ur5" and cell.tools.suction.arm == "ur3"
    # a Robotiq 2F-140: every demo product fits across its stroke with the 10 mm margin
    assert gripper.model == "2f-140" and gripper.stroke_mm == 140.0
    assert gripper.gripper_model.force_n == (10.0, 125.0) and gripper.gripper_model.speed_mm_s == (30.0, 250.0)


def test_poses_follow_the_rpy_convention_and_come_back_from_matrices() -> None:
    T = Pose((1.0, 2.0, 3.0), (0.0, 0.0, 90.0)).T
    np.testing.assert_allclose(T[:3, 0], [0.0, 1.0, 0.0], atol=1e-12)  # yaw about z: x → y
    T = Pose(rpy_deg=(0.0, 90.0, 0.0)).T
    np.testing.assert_allclose(T[:3, 0], [0.0, 0.0, -1.0], atol=1e-12)  # pitch about y: x → -z
    rng = np.random.default_rng(3)
    for _ in range(20):
        pose = Pose(tuple(rng.uniform(-500, 500, 3)), tuple(rng.uniform([-180, -89, -180], [180, 89, 180])))
        back = Pose.from_matrix(pose.T)
        np.testing.assert_allclose(back.T, pose.T, atol=1e-9)
    gimbal = Pose(rpy_deg=(30.0, 90.0, 10.0)).T
    np.testing.assert_allclose(Pose.from_matrix(gimbal).T, gimbal, atol=1e-9)


def _set(path: str, value: Any) -> Callable[[Doc], None]:
    """A change to the document: ``value`` at a dotted path with optional ``[n]`` indices (None deletes)."""

    def change(doc: Doc) -> None:
        keys: list[Any] = []
        for part in path.split("."):
            name, _, index = part.partition("[")
            keys.append(name)
            if index:
                keys.append(int(index.rstrip("]")))
        node: Any = doc
        for key in keys[:-1]:
            node = node[key]
        if value is None:
            del node[keys[-1]]
        else:
            node[keys[-1]] = value

    return change


BAD = [
    ("arms.ur5.base.xyz", [1.0, 2.0], r"^arms\.ur5\.base\.xyz: 3 numbers \(mm\)"),
    ("arms.ur5.base.rpy[2]", float("nan"), r"^arms\.ur5\.base\.rpy\[2\]: a finite number"),
    ("arms.ur3.model", "ur10", r"^arms\.ur3\.model: one of 'ur5', 'ur3'"),
    ("arms.ur5.backend", "tcp://10.0.0.2", r"^arms\.ur5\.backend: 'sim' or a real backend \(expected ur-rtde://HOST"),
    (
        "arms.ur5.backend",
        "ur-rtde://not a host",
        r"^arms\.ur5\.backend: 'sim' or a real backend \('not a host' is no host name",
    ),
    ("arms.ur5.motion.joint_speed_rad_s", -0.5, r"^arms\.ur5\.motion\.joint_speed_rad_s: must be > 0"),
    ("arms.ur5.home_rad", [0.0] * 5, r"^arms\.ur5\.home_rad: 6 numbers \(rad\)"),
    ("arms.ur5.hand_eye", "none", r"^arms\.ur5\.hand_eye: a table"),
    ("arms.ur3", None, r"^arms: missing 'ur3'"),
    ("camera.intrinsics.width", 0, r"^camera\.intrinsics\.width: an integer in \[1, 100000\]"),
    ("camera.intrinsics.fx", "615", r"^camera\.intrinsics\.fx: a finite number, got '615'"),
    ("camera.pose", None, r"^camera\.pose: missing"),
    ("camera.depth_range_mm", [1500.0, 200.0], r"^camera\.depth_range_mm: near below far"),
    ("camera.backend", "kinect", r"^camera\.backend: 'sim' or a real backend \(expected realsense"),
    ("totes.uncluttered.inner_mm", [400.0, 0.0, 150.0], r"^totes\.uncluttered\.inner_mm\[1\]: must be > 0"),
    ("totes.cluttered.wall_mm", True, r"^totes\.cluttered\.wall_mm: a finite number, got True"),
    (
        "totes.uncluttered.pose.xyz",
        [300.0, 0.0, 0.0],
        r"^totes: cluttered and uncluttered overlap \(5,056 mm² of floor under both",  # 16 mm × 316 mm
    ),
    ("shelf.pose.xyz", [-100.0, 0.0, -8.0], r"^shelf: stands in totes\.cluttered \([\d,]+ mm² of floor under both\)"),
    ("arms.ur5.base.xyz", [0.0, 100.0, 100.0], r"^arms\.ur5\.base: stands in totes\.cluttered \("),
    ("arms.ur3.base.xyz", [0.0, 670.0, 100.0], r"^arms\.ur3\.base: stands in arms\.ur5\.base \("),
    ("shelf.pose.xyz[0]", "far", r"^shelf\.pose\.xyz\[0\]: a finite number"),
    ("shelf.pose", None, r"^shelf\.pose: missing"),
    ("shelf.rows", 0, r"^shelf\.rows: an integer in \[1, 26\]"),
    ("shelf.columns", 2.5, r"^shelf\.columns: an integer in \[1, 99\]"),
    ("shelf.bin_inner_mm[1]", 0.0, r"^shelf\.bin_inner_mm\[1\]: must be > 0"),
    ("shelf.board_mm", -12.0, r"^shelf\.board_mm: must be > 0"),
    ("shelf.floor_z_mm", -1.0, r"^shelf\.floor_z_mm: must be ≥ 0"),
    ("table_top_z_mm", "low", r"^table_top_z_mm: a finite number, got 'low'"),
    ("tools.gripper.model", "2f-200", r"^tools\.gripper\.model: one of '2f-140', '2f-85', got '2f-200'"),
    ("tools.gripper.port", 70000, r"^tools\.gripper\.port: an integer in \[1, 65535\]"),
    ("tools.gripper.arm", "ur10", r"^tools\.gripper\.arm: one of 'ur5', 'ur3'"),
    ("tools.gripper.closed_counts", 2, r"^tools\.gripper\.closed_counts: must be above open_counts \(3\)"),
    ("tools.suction.output", 8, r"^tools\.suction\.output: an integer in \[0, 7\]"),
    ("tools.suction.digital_input", 2, r"^tools\.suction: analog_input or digital_input, not both"),
    ("tools.suction.volts_full_vacuum", 1.0, r"^tools\.suction\.volts_full_vacuum: must differ"),
    ("tools.suction.cup_radius_mm", 0, r"^tools\.suction\.cup_radius_mm: must be > 0"),
    ("version", 2, r"^version: this program reads version 1, got 2"),
]


@pytest.mark.parametrize(("path", "value", "message"), BAD, ids=[f"{p}={v!r}" for p, v, _ in BAD])
def test_each_bad_field_is_named(path: str, value: Any, message: str) -> None:
    doc = copy.deepcopy(_document())
    _set(path, value)(doc)
    with pytest.raises(ValueError, match=message):
        parse_cell(doc)


UNKNOWN = [
    ("colour", r"^the file: unknown key 'colour' \(known: .*arms"),
    ("arms.ur10", r"^arms: unknown key 'ur10' \(known: ur3, ur5\)"),
    ("arms.ur5.speed", r"^arms\.ur5: unknown key 'speed'"),
    ("arms.ur5.base.z", r"^arms\.ur5\.base: unknown key 'z' \(known: rpy, xyz\)"),
    ("arms.ur3.motion.jerk", r"^arms\.ur3\.motion: unknown key 'jerk'"),
    ("camera.intrinsics.k1", r"^camera\.intrinsics: unknown key 'k1'"),
    ("shelf.label", r"^shelf: unknown key 'label'"),
    ("shelf.bins", r"^shelf: unknown key 'bins'"),
    ("tools.gripper.stroke_mm", r"^tools\.gripper: unknown key 'stroke_mm' \(known: .*model"),  # the model says it
    ("tools.suction.pressure", r"^tools\.suction: unknown key 'pressure'"),
    ("tools.camera", r"^tools: unknown key 'camera'"),
]


@pytest.mark.parametrize(("path", "message"), UNKNOWN, ids=[p for p, _ in UNKNOWN])
def test_unknown_keys_are_refused_by_name(path: str, message: str) -> None:
    doc = copy.deepcopy(_document())
    _set(path, 1)(doc)
    with pytest.raises(ValueError, match=message):
        parse_cell(doc)


def test_a_real_cell_and_a_broken_file(tmp_path: Path) -> None:
    doc = _document()
    doc["arms"]["ur5"]["backend"] = "ur-rtde://192.168.1.10"
    doc["tools"]["suction"] = {"output": 4, "digital_input": 2}  # everything else from the defaults
    cell = parse_cell(doc)
    assert cell.arms["ur5"].host == "192.168.1.10" and cell.arms["ur3"].host is None
    suction = cell.tools.suction
    assert (suction.output, suction.digital_input, suction.analog_input, suction.arm) == (4, 2, None, "ur3")
    assert parse_cell(tomllib.loads(dump_cell(cell))) == cell
    broken = tmp_path / "broken.toml"
    broken.write_text("[arms\nmodel = 1\n")
    with pytest.raises(ValueError, match=r"broken\.toml: "):
        load_cell(broken)
    bad = tmp_path / "bad.toml"
    bad.write_text(dump_cell(default_cell()).replace('model = "ur3"', 'model = "ur30"'))
    with pytest.raises(ValueError, match=r"bad\.toml: arms\.ur3\.model: one of"):
        load_cell(bad)


def test_a_simulated_cell_takes_its_tools_from_the_sim_factory() -> None:
    cell = default_cell()
    made: dict[str, Any] = {}

    def factory(what: str) -> Callable[[Any], Any]:
        def make(desc: Any) -> Any:
            assert desc is cell
            made[what] = object()  # what the simulated cell would hand out
            return made[what]

        return make

    gripper = open_gripper(cell, sim_factory=factory("gripper"))
    suction = open_suction(cell, sim_factory=factory("suction"))
    arm = open_arm(cell, "ur3", sim_factory=factory("ur3"))
    assert list(made) == ["gripper", "suction", "ur3"]
    assert (gripper, suction, arm) == (made["gripper"], made["suction"], made["ur3"])
    with pytest.raises(ValueError, match=r"^tools\.gripper: the ur5 arm's backend is 'sim': pass sim_factory"):
        open_gripper(cell)
    with pytest.raises(ValueError, match=r"^arms: no arm 'ur10'"):
        open_arm(cell, "ur10")


def _reaches(model: Any, T_world_base: Any, T_world_tcp: Any, T_flange_tcp: Any) -> bool:
    """Whether some yaw of the tool about its axis gives a flange pose the arm has an IK solution for."""
    from capture.kinematics import ik_solutions

    for yaw in range(0, 360, 30):
        T = T_world_tcp @ Pose(rpy_deg=(0.0, 0.0, float(yaw))).T @ np.linalg.inv(T_flange_tcp)
        if len(ik_solutions(np.linalg.inv(T_world_base) @ T, model=model)):
            return True
    return False


def test_the_paper_cells_arms_reach_the_totes_and_the_bins() -> None:
    from capture.kinematics import UR3, UR5

    cell = default_cell()
    down = Pose(rpy_deg=(180.0, 0.0, 0.0)).T  # tool z pointing down
    for tote in cell.totes.values():
        above = tote.pose.T @ Pose((0.0, 0.0, 60.0)).T @ down  # the top of a 60 mm product at the tote's centre
        assert _reaches(UR5, cell.arms["ur5"].T_world_base, above, cell.tools.gripper.tcp.T)
        assert _reaches(UR3, cell.arms["ur3"].T_world_base, above, cell.tools.suction.tcp.T)
    into = Pose(rpy_deg=(0.0, -90.0, 0.0)).T  # tool z along -x: through the opening into the bin
    for b in cell.shelf.bins:
        place = b.pose.T @ Pose((0.0, 0.0, 60.0)).T @ into  # a product's centre 60 mm above the bin's floor
        assert _reaches(UR5, cell.arms["ur5"].T_world_base, place, cell.tools.gripper.tcp.T), b.name


def test_home_joints_outside_the_arms_limits_are_refused_naming_the_joint(tmp_path: Path) -> None:
    text = dump_cell(default_cell()).replace(
        "home_rad = [2.69, -2.198, 1.943, -1.316, -1.571, -2.023]",
        "home_rad = [100.0, -2.198, 1.943, -1.316, -1.571, -2.023]",
    )
    assert "home_rad = [100.0" in text
    bad = tmp_path / "far.toml"
    bad.write_text(text)
    with pytest.raises(
        ValueError, match=r"arms\.ur5\.home_rad: joint\(s\) \[1\] outside the ur5's limits \(-360° … 360°\)"
    ):
        load_cell(bad)


def test_a_misspelt_table_is_named_and_a_byte_order_mark_is_read(tmp_path: Path) -> None:
    typo = tmp_path / "typo.toml"
    typo.write_text(dump_cell(default_cell()).replace("[shelf]", "[shelff]", 1))
    with pytest.raises(ValueError, match=r"typo\.toml: the file: unknown key 'shelff' \(known: arms, camera, "):
        load_cell(typo)
    bom = tmp_path / "bom.toml"
    bom.write_text("\ufeff" + dump_cell(default_cell()), encoding="utf-8")
    assert load_cell(bom) == default_cell()


def test_a_camera_over_the_uncluttered_tote_round_trips_and_its_fields_are_named() -> None:
    doc = _document()
    doc["uncluttered_camera"] = copy.deepcopy(doc["camera"]) | {"backend": "realsense:123456789012"}
    doc["uncluttered_camera"]["pose"] = {"xyz": [0.0, 420.0, 700.0], "rpy": [180.0, 0.0, 0.0]}
    cell = parse_cell(doc)
    assert cell.uncluttered_camera is not None and cell.uncluttered_camera.backend == "realsense:123456789012"
    np.testing.assert_allclose(cell.uncluttered_camera.T_world_cam[:3, 3], (0.0, 420.0, 700.0))
    assert parse_cell(tomllib.loads(dump_cell(cell))) == cell
    assert default_cell().uncluttered_camera is None and "uncluttered_camera" not in dump_cell(default_cell())
    doc["uncluttered_camera"]["intrinsics"]["fx"] = -1.0
    with pytest.raises(ValueError, match=r"^uncluttered_camera\.intrinsics\.fx: must be > 0"):
        parse_cell(doc)
