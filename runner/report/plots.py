"""Draw the report's figures as inline SVG with matplotlib (Agg-free SVG canvas, no pyplot).

Input: the plot data of :mod:`isoplan.runner.report.figures`; output: an ``<svg>`` element
as text, without XML prologue, ready to be embedded in the HTML. matplotlib is imported
inside :func:`render_svg` only (it is not on the CLI's import path). SVG ids are salted
with a fixed string, so the same data gives the same bytes.
"""

from __future__ import annotations

import io
import math
import os
import re
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from isoplan.runner.report.data import Figure

MM = 1000.0
LABELLED_FEATURES = 8
"""Maps with more features than this list the feature errors in a table instead (html.py)."""
COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2")
"""Colours of the series (matplotlib's tab10 start); obstacles grey, contacts red."""


def render_svg(figure: Figure) -> str:
    """The ``<svg>`` text of one figure.

    Raises:
        StoreError: an unknown figure kind (e.g. in a report.json from a newer isoplan),
            naming the known ones.
    """
    if figure.kind not in _DRAWERS:
        from isoplan.spec.errors import StoreError

        raise StoreError(
            f"unknown figure kind {figure.kind!r} in figure {figure.title!r}; "
            f"known kinds: {', '.join(sorted(_DRAWERS))}"
        )
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure as MplFigure

    draw = _DRAWERS[figure.kind]
    params = {"svg.fonttype": "none", "svg.hashsalt": "isoplan", "font.size": 8}
    with matplotlib.rc_context(params):
        fig = MplFigure(figsize=(7.2, 3.4 * _rows(figure)), layout="constrained")
        draw(fig, figure.data)
        fig.suptitle(figure.title, fontsize=9)
        buf = io.StringIO()
        fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": None})
    text = buf.getvalue()
    text = text[text.index("<svg") :]
    text = re.sub(r"<metadata>.*?</metadata>", "", text, flags=re.S)  # RDF licence block
    return re.sub(r"<!--.*?-->", "", text, flags=re.S)


def render_all(figures: Sequence[Figure]) -> list[str]:
    """The ``<svg>`` text of each figure, in order, drawn on every core the process may use.

    Each figure is drawn independently with the same salt, so the bytes are the same as
    :func:`render_svg` one by one; a single core, a single figure or a platform without
    ``fork`` draws in-process.
    """
    import multiprocessing

    cores = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else range(os.cpu_count() or 1)  # fmt: skip
    workers = min(len(cores), len(figures))
    if workers < 2 or "fork" not in multiprocessing.get_all_start_methods():
        return [render_svg(f) for f in figures]
    from concurrent.futures import ProcessPoolExecutor

    import matplotlib  # noqa: F401 - imported once here, inherited by the forked workers

    context = multiprocessing.get_context("fork")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        return list(pool.map(render_svg, figures))


def _rows(figure: Figure) -> int:
    """Rows of panels: pose clusters are drawn three per row."""
    if figure.kind == "pose_cluster":
        return max(1, math.ceil(len(figure.data["poses"]) / 3))
    return 1


def _patches(ax: Any, objects: list[Mapping[str, Any]]) -> None:
    """Draw facility solids: grey footprints, overhangs (z_min > 0) hatched."""
    from matplotlib.patches import Circle, Rectangle
    from matplotlib.transforms import Affine2D

    for o in objects:
        over = o.get("z_min", 0.0) > 0.0
        style = {
            "facecolor": "#bbbbbb" if o["role"] != "wall" else "#777777",
            "edgecolor": "#444444",
            "hatch": "//" if over else None,
            "alpha": 0.8,
            "linewidth": 0.6,
        }
        if o["kind"] == "cylinder":
            patch = Circle((o["x"], o["y"]), o["length"] / 2.0, **style)
        else:
            patch = Rectangle(
                (-o["length"] / 2.0, -o["width"] / 2.0), o["length"], o["width"], **style
            )
            patch.set_transform(
                Affine2D().rotate_deg(o["theta_deg"]).translate(o["x"], o["y"]) + ax.transData
            )
        ax.add_patch(patch)
        if o["role"] == "obstacle":
            ax.annotate(o["id"], (o["x"], o["y"]), fontsize=7, ha="center", va="center")


def _gain(target: float, largest: float) -> float:
    """A round exaggeration factor (1, 2, 5, 10, ...) that draws ``largest`` near ``target``."""
    if largest <= 0 or largest >= target:
        return 1.0
    raw = target / largest
    base = 10 ** math.floor(math.log10(raw))
    return float(max(m * base for m in (1, 2, 5) if m * base <= raw))


def _xy(ax: Any) -> None:
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, linewidth=0.3)


def draw_pose_cluster(fig: Any, data: Mapping[str, Any]) -> None:
    """Clause 5: per command pose, attained positions (mm, in the command pose's frame) with
    the barycentre, the A_p offset, the R_p circle and heading-error ticks."""
    import numpy as np
    from matplotlib.patches import Circle

    poses = data["poses"]
    cols = min(3, len(poses))
    grid = fig.subplots(math.ceil(len(poses) / cols), cols, squeeze=False)
    axes = grid.ravel()
    for ax in axes[len(poses) :]:
        ax.set_visible(False)
    for ax, pose in zip(axes, poses, strict=False):
        xc, yc, oc = pose["command"]
        att = np.asarray(pose["attained"], float)
        c, s = math.cos(math.radians(oc)), math.sin(math.radians(oc))
        dx, dy = att[:, 0] - xc, att[:, 1] - yc
        u, v = (c * dx + s * dy) * MM, (-s * dx + c * dy) * MM
        z = (att[:, 2] - oc + 180.0) % 360.0 - 180.0
        extent = max(float(np.abs(np.concatenate([u, v, [1.0]])).max()), 1.0)
        gain = _gain(30.0, float(np.abs(z).max()))
        tick = 0.15 * extent
        ang = np.radians(z * gain)
        ax.plot([u, u + tick * np.cos(ang)], [v, v + tick * np.sin(ang)], color=COLOURS[0], lw=0.6)
        ax.scatter(u, v, s=9, color=COLOURS[0], label="attained", zorder=3)
        ax.plot([0], [0], marker="+", ms=12, color="black", label="command pose")
        ax.annotate("", (tick * 2, 0), (0, 0), arrowprops={"arrowstyle": "->", "lw": 0.8})
        if "barycentre" in pose:
            bx, by = pose["barycentre"]
            bu = (c * (bx - xc) + s * (by - yc)) * MM
            bv = (-s * (bx - xc) + c * (by - yc)) * MM
            ax.plot([0, bu], [0, bv], color=COLOURS[3], lw=0.8, label="A_p")
            ax.plot([bu], [bv], marker="x", ms=7, color=COLOURS[3], label="barycentre")
            ax.add_patch(
                Circle((bu, bv), pose["R_p"] * MM, fill=False, ls="--", color=COLOURS[3], lw=0.8)
            )
            ax.set_title(
                f"{pose['label']}: A_p {pose['A_p'] * MM:.1f} mm, R_p {pose['R_p'] * MM:.1f} mm\n"
                f"A_o {pose['A_o']:.2f}°, R_o {pose['R_o']:.2f}°, n = {len(att)}",
                fontsize=7,
            )
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("along command heading (mm)")
        ax.set_ylabel("lateral (mm)")
        ax.grid(True, linewidth=0.3)
        ax.text(0.02, 0.02, f"ticks: heading error ×{gain:g}", transform=ax.transAxes, fontsize=6)
    axes[0].legend(fontsize=6, loc="upper right")


def draw_path_deviation(fig: Any, data: Mapping[str, Any]) -> None:
    """Clause 8: paths in the plane, and the signed deviation band along the commanded path."""
    import numpy as np

    ax_xy, ax_dev = fig.subplots(1, 2, width_ratios=(1, 1.4))
    path = np.asarray(data["path"], float)
    for i, traj in enumerate(data["trajectories"]):
        t = np.asarray(traj, float)
        ax_xy.plot(t[:, 0], t[:, 1], lw=0.6, color=COLOURS[i % len(COLOURS)], alpha=0.7)
    ax_xy.plot(path[:, 0], path[:, 1], "k--", lw=1.0, label="commanded")
    ax_xy.plot(path[:1, 0], path[:1, 1], "ko", ms=4)
    ax_xy.legend(fontsize=6)
    _xy(ax_xy)
    s = np.asarray(data["stations"], float)
    lo = np.asarray(data["deviation_min"], float) * MM
    hi = np.asarray(data["deviation_max"], float) * MM
    mean = np.asarray(data["deviation_mean"], float) * MM
    ax_dev.fill_between(s, lo, hi, color=COLOURS[0], alpha=0.3, label="min–max over trials")
    ax_dev.plot(s, mean, color=COLOURS[0], lw=1.0, label="mean")
    ax_dev.axhline(0.0, color="black", lw=0.6)
    for corner in data.get("corners", ()):
        ax_dev.axvline(corner, color="grey", ls=":", lw=0.8)
    ax_dev.set_xlabel("distance along commanded path (m)")
    ax_dev.set_ylabel("deviation, left + (mm)")
    ax_dev.grid(True, linewidth=0.3)
    ax_dev.legend(fontsize=6)


def draw_trajectories(fig: Any, data: Mapping[str, Any]) -> None:
    """Clauses 6 and 7: obstacles, commanded path, trajectories, reaction and contact points,
    and the robot's footprint where each trial ended (the stopping clearance of clause 6)."""
    import numpy as np
    from matplotlib.patches import Rectangle
    from matplotlib.transforms import Affine2D

    ax = fig.subplots()
    _patches(ax, data["objects"])
    path = np.asarray(data["path"], float)
    ax.plot(path[:, 0], path[:, 1], "k--", lw=0.8, label="commanded")
    for i, traj in enumerate(data["trajectories"]):
        t = np.asarray(traj, float)
        ax.plot(t[:, 0], t[:, 1], lw=0.7, color=COLOURS[i % len(COLOURS)], alpha=0.7)
    length, width = data["footprint"]
    for i, (x, y, theta) in enumerate(data.get("final_poses", ())):
        outline = Rectangle((-length / 2, -width / 2), length, width, fill=False, lw=0.5,
                            ls="--", color=COLOURS[i % len(COLOURS)], alpha=0.6,
                            label="footprint at the end" if i == 0 else None)  # fmt: skip
        outline.set_transform(Affine2D().rotate_deg(theta).translate(x, y) + ax.transData)
        ax.add_patch(outline)
    if data["reactions"]:
        r = np.asarray(data["reactions"], float)
        ax.scatter(r[:, 0], r[:, 1], s=14, color=COLOURS[1], zorder=4, label="reaction")
    if data["contacts"]:
        c = np.asarray(data["contacts"], float)
        ax.scatter(c[:, 0], c[:, 1], s=30, marker="x", color="red", zorder=5, label="contact")
    ax.legend(fontsize=6, loc="upper left")
    _xy(ax)


def draw_passage_success(fig: Any, data: Mapping[str, Any]) -> None:
    """Clause 9: success rate per passage width with its confidence interval."""
    import numpy as np

    ax = fig.subplots()
    loads = sorted({r["load"] for r in data["widths"]})
    step = 0.8 / max(len(loads), 1)
    labels: dict[float, str] = {}
    for j, load in enumerate(loads):
        rows = [r for r in data["widths"] if r["load"] == load]
        x = np.arange(len(rows)) + j * step
        y = np.array([r["success"] for r in rows])
        lo = np.array([r["ci_low"] if r["ci_low"] is not None else r["success"] for r in rows])
        hi = np.array([r["ci_high"] if r["ci_high"] is not None else r["success"] for r in rows])
        ax.bar(x, y, width=step * 0.9, color=COLOURS[j % len(COLOURS)], label=f"load: {load}")
        ax.errorbar(x, y, yerr=[y - lo, hi - y], fmt="none", ecolor="black", lw=0.8, capsize=2)
        for k, r in enumerate(rows):
            labels.setdefault(float(k), f"{r['width'] * MM:.0f} mm\n(c={r['clearance'] * MM:.0f})")
            passed = round(r["success"] * r["n"])
            ax.annotate(f"{passed}/{r['n']}", (x[k], r["success"]), ha="center", fontsize=7,
                        xytext=(0, 3), textcoords="offset points")  # fmt: skip
    ax.set_xticks(list(labels), list(labels.values()), fontsize=7)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate")
    ax.set_xlabel(f"passage width W (robot width w = {data['robot_width'] * MM:.0f} mm)")
    ax.grid(True, axis="y", linewidth=0.3)
    ax.legend(fontsize=6)


def draw_map_overlay(fig: Any, data: Mapping[str, Any]) -> None:
    """Clause 10: occupied map cells over the true walls and features, with feature errors."""
    import numpy as np

    ax = fig.subplots()
    _patches(ax, data["objects"])
    cells = np.asarray(data["cells"], float).reshape(-1, 2)
    ax.scatter(cells[:, 0], cells[:, 1], s=0.6, color="black", label="occupied cells", zorder=3)
    feats = data["features"]
    if feats:
        true = np.array([[f["x"], f["y"]] for f in feats], float)
        ax.scatter(true[:, 0], true[:, 1], s=24, facecolors="none", edgecolors=COLOURS[2],
                   label="surveyed feature", zorder=4)  # fmt: skip
        mapped = [(f, f["mapped"]) for f in feats if f.get("mapped") is not None]
        errors = [math.hypot(mx - f["x"], my - f["y"]) for f, (mx, my) in mapped]
        span = max(float(np.ptp(true[:, 0])), float(np.ptp(true[:, 1])), 1.0)
        gain = _gain(0.08 * span, max(errors, default=0.0))
        for (f, (mx, my)), err in zip(mapped, errors, strict=True):
            ax.annotate("", (f["x"] + gain * (mx - f["x"]), f["y"] + gain * (my - f["y"])),
                        (f["x"], f["y"]), arrowprops={"arrowstyle": "->", "color": COLOURS[3],
                                                      "lw": 1.0})  # fmt: skip
            if len(feats) <= LABELLED_FEATURES:
                ax.annotate(f"{f['id']} {err * MM:.0f} mm", (f["x"], f["y"]), fontsize=6,
                            color=COLOURS[3], xytext=(4, 4), textcoords="offset points")  # fmt: skip
        if mapped:
            ax.plot([], [], color=COLOURS[3], label=f"feature error ×{gain:g}")
    ax.legend(fontsize=6, loc="upper right")
    _xy(ax)


_DRAWERS: dict[str, Callable[[Any, Mapping[str, Any]], None]] = {
    "pose_cluster": draw_pose_cluster,
    "path_deviation": draw_path_deviation,
    "trajectories": draw_trajectories,
    "passage_success": draw_passage_success,
    "map_overlay": draw_map_overlay,
}
