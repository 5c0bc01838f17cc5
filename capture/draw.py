"""A picture of a view plan: the tote, a camera frustum per view (unreachable ones in red), the arm's base.

Units: millimetres in the base frame. matplotlib is imported when a picture is drawn (Agg, no display).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from capture.plan import ViewPlan

FRUSTUM_MM = 60.0  # how far from the camera the frustum's far rectangle is drawn
REACHABLE, UNREACHABLE, TOTE, BASE = "#1f77b4", "#d62728", "#6b4f2a", "#333333"


def _tote_edges(plan: ViewPlan) -> list[NDArray[np.float64]]:
    (x, y, z), (length, width, height) = plan.cell.tote_mm, plan.cell.tote_size_mm
    xs, ys, zs = (x - length / 2, x + length / 2), (y - width / 2, y + width / 2), (z, z + height)
    corners = np.array([[a, b, c] for a in xs for b in ys for c in zs])
    edges = []
    for i in range(8):
        for j in range(i + 1, 8):
            if int(np.sum(corners[i] != corners[j])) == 1:  # differ along one axis only
                edges.append(corners[[i, j]])
    return edges


def _frustum(T_base_cam: NDArray[np.float64], intrinsics: dict[str, float]) -> list[NDArray[np.float64]]:
    """Line segments of the camera's viewing pyramid to ``FRUSTUM_MM`` along its optical axis."""
    fx, fy, cx, cy = intrinsics["fx"], intrinsics["fy"], intrinsics["cx"], intrinsics["cy"]
    w, h = intrinsics["width"], intrinsics["height"]
    rays = np.array([[(u - cx) / fx, (v - cy) / fy, 1.0] for u, v in ((0, 0), (w, 0), (w, h), (0, h))])
    far = (rays * FRUSTUM_MM) @ T_base_cam[:3, :3].T + T_base_cam[:3, 3]
    eye = T_base_cam[:3, 3]
    lines = [np.stack([eye, p]) for p in far]
    lines += [np.stack([far[i], far[(i + 1) % 4]]) for i in range(4)]
    # a tick out of the far rectangle's top edge shows which way is up in the image (the roll)
    top = (far[0] + far[1]) / 2
    lines.append(np.stack([top, top + 0.3 * (top - (far[2] + far[3]) / 2)]))
    return lines


def draw_plan(plan: ViewPlan, out: Path, size_px: tuple[int, int] = (1200, 900)) -> None:
    """Write the plan as a PNG of ``size_px`` (width, height) to ``out`` (through a temporary file)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    dpi = 100
    fig = plt.figure(figsize=(size_px[0] / dpi, size_px[1] / dpi), dpi=dpi)
    try:
        ax = fig.add_subplot(projection="3d")
        for edge in _tote_edges(plan):
            ax.plot(*edge.T, color=TOTE, linewidth=2.0)
        points = [e for edge in _tote_edges(plan) for e in edge]
        for v in plan.views:
            colour = REACHABLE if v.reachable else UNREACHABLE
            for line in _frustum(v.T_base_cam, plan.cell.intrinsics):
                ax.plot(*line.T, color=colour, linewidth=0.8)
                points.extend(line)
            eye = v.T_base_cam[:3, 3]
            ax.scatter(*eye, color=colour, s=10)
            label = eye + 30.0 * (eye - plan.cell.target_mm) / plan.radius_mm
            ax.text(*label, str(v.index), color=colour, fontsize=8, ha="center", va="center")
        if plan.reachable:  # the tour, camera to camera
            path = np.array([v.T_base_cam[:3, 3] for v in plan.reachable])
            ax.plot(*path.T, color="#999999", linewidth=0.6, linestyle=":")
        target = plan.cell.target_mm
        ax.scatter(*target, color=TOTE, marker="x", s=40)
        # the robot base: its column up to the shoulder and a marker at the origin
        ax.plot([0, 0], [0, 0], [0, 89.2], color=BASE, linewidth=6.0, solid_capstyle="butt")
        ax.scatter([0], [0], [0], color=BASE, marker="s", s=80)
        ax.text(0, 0, -40, "UR5 base", color=BASE, fontsize=9, ha="center")
        points += [np.zeros(3), np.array([0, 0, 89.2])]
        P = np.array(points)
        lo, hi = P.min(axis=0) - 40.0, P.max(axis=0) + 40.0
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(tuple(hi - lo))  # true proportions: a millimetre is as long along every axis
        ax.set_xlabel("base x (mm)")
        ax.set_ylabel("base y (mm)")
        ax.set_zlabel("base z (mm)")
        ax.view_init(elev=32, azim=-125)
        reachable = len(plan.reachable)
        ax.set_title(
            f"view plan: {reachable}/{len(plan.views)} views reachable, stand-off {plan.radius_mm:g} mm, "
            f"tote at {', '.join(f'{c:g}' for c in plan.cell.tote_mm)} mm"
        )
        handles = [Line2D([], [], color=REACHABLE, label="reachable view (number = capture order)")]
        if reachable < len(plan.views):  # the legend names only what the picture shows
            handles.append(Line2D([], [], color=UNREACHABLE, label="unreachable view"))
        handles += [
            Line2D([], [], color=TOTE, linewidth=2, label="tote"),
            Line2D([], [], color=BASE, marker="s", linestyle="", label="robot base"),
        ]
        ax.legend(handles=handles, loc="upper left")
        fig.subplots_adjust(left=0.0, right=1.0, bottom=0.02, top=0.95)
        tmp = out.with_name(out.name + ".part")
        try:
            fig.savefig(tmp, dpi=dpi, format="png")
            tmp.replace(out)
        except BaseException:
            tmp.unlink(missing_ok=True)  # no half-written picture left beside ``out``
            raise
    finally:
        plt.close(fig)
