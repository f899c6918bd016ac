"""Top-down rendering of the simulator (matplotlib Agg + pillow; headless; never on the step path).

:func:`render_frame` draws one :meth:`OccludedIntersectionEnv.snapshot` as an RGB array:
roads, stop line, conflict zones, occluders (orange), their shadows and the sensor range (the
visible region is everything inside the dotted circle not shaded grey), each lane's ghost (dashed
outline at ``visible_until``), vehicles (blue: tracked by the shield, light blue: seen but no longer
relevant, grey: hidden; yellow edge: yielding), the ego (red) and the shield's verdict (which
jerks are PSA). :func:`save_png` and :func:`save_gif` write files; :func:`record_episode` runs a
policy and writes the episode as a GIF.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon, Rectangle

from .geometry import Box, Geometry

XLIM = (-50.0, 50.0)
YLIM = (-46.0, 22.0)
ROAD, MARK, OCC = "#d9d9d9", "#ffffff", "#f28e2b"


def _shadow_polygon(sx: float, sy: float, box: Box, far: float = 400.0) -> list[tuple[float, float]] | None:
    """Polygon [m] of the region ``box`` hides from the sensor (box silhouette extended ``far``)."""
    cx, cy = 0.5 * (box.x0 + box.x1), 0.5 * (box.y0 + box.y1)
    base = math.atan2(cy - sy, cx - sx)
    corners = [(box.x0, box.y0), (box.x1, box.y0), (box.x1, box.y1), (box.x0, box.y1)]
    if box.x0 <= sx <= box.x1 and box.y0 <= sy <= box.y1:
        return None
    def rel(p: tuple[float, float]) -> float:
        a = math.atan2(p[1] - sy, p[0] - sx) - base
        return (a + math.pi) % (2 * math.pi) - math.pi
    lo = min(corners, key=rel)
    hi = max(corners, key=rel)
    def ext(p: tuple[float, float]) -> tuple[float, float]:
        dx, dy = p[0] - sx, p[1] - sy
        n = math.hypot(dx, dy) or 1.0
        return p[0] + far * dx / n, p[1] + far * dy / n
    return [lo, ext(lo), ext(hi), hi]


def _draw_roads(ax: Any, geo: Geometry) -> None:
    w = geo.lane_width
    ax.add_patch(Rectangle((XLIM[0] - 5, -w), XLIM[1] - XLIM[0] + 10, 2 * w, color=ROAD, zorder=0))
    ax.add_patch(Rectangle((-w, YLIM[0] - 5), 2 * w, YLIM[1] - YLIM[0] + 10, color=ROAD, zorder=0))
    ax.plot(XLIM, (0, 0), color=MARK, lw=1, ls=(0, (4, 4)), zorder=1)
    ax.plot((0, 0), (YLIM[0], -w), color=MARK, lw=1, ls=(0, (4, 4)), zorder=1)
    ax.plot((0, 0), (w, YLIM[1]), color=MARK, lw=1, ls=(0, (4, 4)), zorder=1)
    y_stl = geo.path.y_stl
    ax.plot((0.0, w), (y_stl, y_stl), color="k", lw=2, zorder=1)
    s = np.linspace(-45.0, geo.s_goal, 200)
    px, py = geo.path.points(s)
    ax.plot(px, py, color="#b22222", lw=0.8, ls=":", zorder=1)


def _lane_rect(lane: Any, u_front: float, length: float, width: float) -> Rectangle:
    x_front = lane.u_to_x(u_front)
    x_rear = lane.u_to_x(u_front - length)
    x0 = min(x_front, x_rear)
    return Rectangle((x0, lane.y - 0.5 * width), abs(x_front - x_rear), width)


def render_frame(snap: dict[str, Any], dpi: int = 100, size: tuple[float, float] = (7.0, 4.8)) -> np.ndarray:
    """One RGB frame (``uint8``, shape ``(H, W, 3)``) of an env snapshot."""
    geo: Geometry = snap["geometry"]
    fig = Figure(figsize=size, dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.0, 0.0, 1.0, 0.9))
    ax.set_xlim(*XLIM)
    ax.set_ylim(*YLIM)
    ax.set_aspect("equal")
    ax.axis("off")
    _draw_roads(ax, geo)
    sx, sy = geo.path.point(snap["s"])
    # shadows and sensor range: the visible region is the disc minus the grey wedges
    for box in geo.occluders:
        poly = _shadow_polygon(sx, sy, box)
        if poly is not None:
            ax.add_patch(Polygon(poly, closed=True, color="k", alpha=0.18, lw=0, zorder=2))
    ax.add_patch(Circle((sx, sy), snap["sensor_range"], fill=False, ls=":", lw=0.8, color="#2e7d32",
                        zorder=2))
    for box in geo.occluders:
        ax.add_patch(Rectangle((box.x0, box.y0), box.x1 - box.x0, box.y1 - box.y0, color=OCC, zorder=3))
    # conflict zones and ghosts (only for zones the ego has not cleared)
    scene = snap["scene"]
    vis = {lane.id: lane.visible_until for lane in scene.lanes}
    for lane in geo.lanes:
        if lane.id not in vis:
            continue
        ax.add_patch(_lane_rect(lane, lane.u_in + lane.zone_len, lane.zone_len, geo.vehicle_width))
        ax.patches[-1].set(color="#e15759", alpha=0.25, lw=0, zorder=2)
        vu = vis[lane.id]
        u_ghost = lane.u_in - max(vu, 0.0)
        if abs(u_ghost) < 200:
            g = _lane_rect(lane, u_ghost, 4.5, geo.vehicle_width)
            g.set(fill=False, ls="--", lw=1.0, ec="#555555", zorder=4)
            ax.add_patch(g)
    # vehicles
    lanes = geo.lanes
    for vh in snap["vehicles"]:
        lane = lanes[vh["lane"]]
        r = _lane_rect(lane, vh["u"], vh["length"], geo.vehicle_width)
        color = "#4e79a7" if vh["tracked"] else ("#a0cbe8" if vh["seen"] else "#9d9d9d")
        r.set(color=color, zorder=5, ec="#edc948" if vh["yielding"] else color, lw=1.5)
        ax.add_patch(r)
    # ego
    ax.add_patch(Polygon(geo.path.body_polygon(snap["s"], geo.ego_length, geo.ego_width), closed=True,
                         color="#d62728", zorder=6))
    ax.plot([sx], [sy], marker="o", ms=2, color="k", zorder=7)
    # verdict
    mask, actions = snap["safe_actions"], snap["actions"]
    psa = "  ".join(f"{a:+.1f}:{'ok' if m else 'X'}" for a, m in zip(actions, mask, strict=True))
    ep = snap["params"]
    fig.text(0.01, 0.955, f"t={snap['time']:5.1f}s  v={snap['v']:4.1f}m/s  a={snap['a']:+4.1f}m/s2   "
             f"PSA[{psa}]", fontsize=8, family="monospace")
    fig.text(0.01, 0.915, f"{ep.scenario}  p_new={ep.p_new} mu={ep.mu} sigma={ep.sigma} "
             f"p_coop={ep.p_coop} sigma_d={ep.sigma_d} sigma_v={ep.sigma_v}", fontsize=7, family="monospace")
    canvas.draw()  # type: ignore[no-untyped-call]
    buf = np.asarray(canvas.buffer_rgba())  # type: ignore[no-untyped-call]
    return buf[:, :, :3].copy()


def save_png(frame: np.ndarray, path: str | Path) -> Path:
    """Write one frame as PNG; returns the path."""
    from PIL import Image

    path = Path(path)
    Image.fromarray(frame).save(path)
    return path


def save_gif(frames: Sequence[np.ndarray], path: str | Path, fps: float = 10.0) -> Path:
    """Write frames as an animated GIF (loops forever); returns the path."""
    from PIL import Image

    if not frames:
        raise ValueError("no frames")
    path = Path(path)
    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return path


def record_episode(env: Any, policy: Callable[[dict[str, np.ndarray], dict[str, Any]], Any],
                   path: str | Path, seed: int | None = None, max_steps: int = 400,
                   every: int = 1) -> tuple[Path, dict[str, Any]]:
    """Run ``policy(obs, info) -> action`` for one episode of ``env`` (its ``unwrapped`` must be
    an :class:`OccludedIntersectionEnv`), drawing every ``every``-th step; write a GIF. Returns the
    path and the last ``info``."""
    base = env.unwrapped
    obs, info = env.reset(seed=seed)
    frames = [render_frame(base.snapshot())]
    for k in range(max_steps):
        obs, _, term, trunc, info = env.step(policy(obs, info))
        if (k + 1) % every == 0 or term or trunc:
            frames.append(render_frame(base.snapshot()))
        if term or trunc:
            break
    fps = 1.0 / (base.params.dt * every)
    return save_gif(frames, path, fps=fps), info
