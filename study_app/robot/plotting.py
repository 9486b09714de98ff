"""Figures of one crossing: the top-down view with phases, and heading/speed/distance curves.

The top-down panel is drawn in the aisle's frame, turned so that the robot travels from left
to right (``s`` along the aisle, ``lateral`` positive to the robot's left), like the paper's
Fig. 8 and 9 read from left to right. matplotlib is imported inside the functions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from study_app.robot.geometry import wrap_angle
from study_app.robot.types import CrossingMetrics, TelemetrySample
from study_app.robot.world import World

PHASE_COLOURS = {
    "idle": "#9e9e9e",
    "free": "#1f77b4",
    "approach": "#17becf",
    "slow_down": "#bcbd22",
    "step": "#ff7f0e",
    "slide": "#2ca02c",
    "wait": "#d62728",
    "yield": "#e377c2",
    "pass": "#8c564b",
    "return": "#9467bd",
}


def _frame_series(samples: Sequence[TelemetrySample], world: World, aisle: str) -> dict:
    lane = world.aisle(aisle)
    first = lane.to_frame(samples[0].robot_pose.x_m, samples[0].robot_pose.y_m)[0]
    last = lane.to_frame(samples[-1].robot_pose.x_m, samples[-1].robot_pose.y_m)[0]
    sign = 1.0 if last >= first else -1.0
    travel = lane.heading_rad if sign > 0 else wrap_angle(lane.heading_rad + math.pi)
    t0 = samples[0].t_s
    out: dict = {"t": [], "rs": [], "rl": [], "yaw": [], "rv": [], "phase": [], "ps": [], "pl": []}
    out.update({"pv": [], "pturn": [], "pheading": [], "d": [], "clear": [], "sign": sign})
    out["lane"] = lane
    for s in samples:
        rs, rl = lane.to_frame(s.robot_pose.x_m, s.robot_pose.y_m)
        out["t"].append(s.t_s - t0)
        out["rs"].append(sign * rs)
        out["rl"].append(sign * rl)
        out["yaw"].append(math.degrees(wrap_angle(s.robot_pose.theta_rad - travel)))
        out["rv"].append(s.robot_velocity.speed_mps)
        out["phase"].append(s.phase)
        p = s.person_truth
        if p is None:
            for key in ("ps", "pl", "pv", "pturn", "pheading", "d", "clear"):
                out[key].append(math.nan)
            continue
        ps, pl = lane.to_frame(p.x_m, p.y_m)
        out["ps"].append(sign * ps)
        out["pl"].append(sign * pl)
        out["pv"].append(p.speed_mps)
        out["pturn"].append(math.degrees(p.shoulder_turn_rad))
        out["pheading"].append(wrap_angle(p.heading_rad - travel))
        out["d"].append(math.hypot(p.x_m - s.robot_pose.x_m, p.y_m - s.robot_pose.y_m))
        out["clear"].append(math.nan if s.clearance_person_m is None else s.clearance_person_m)
    return out


def _draw_aisle(ax, lane, sign: float, s_min: float, s_max: float) -> None:
    half = lane.width_m / 2
    for lateral in (-half, half):
        ax.plot([0, lane.length_m], [lateral, lateral], color="black", lw=2)
    ax.axhspan(half, half + 0.15, xmin=0, xmax=1, color="#d9c7a7", zorder=0)
    ax.axhspan(-half - 0.15, -half, color="#d9c7a7", zorder=0)
    ax.axhline(0.0, color="#bbbbbb", lw=0.8, ls=":")
    ax.set_xlim(s_min, s_max)
    ax.set_ylim(-half - 0.15, half + 0.15)
    ax.set_aspect("equal")
    ax.set_xlabel("along the aisle, direction of the robot's travel (m)")
    ax.set_ylabel("lateral (m, + = robot's left)")


def plot_crossing(
    samples: Sequence[TelemetrySample],
    metrics: CrossingMetrics,
    *,
    world: World,
    aisle: str,
    path: str | Path,
    robot_radius_m: float = 0.27,
    title: str | None = None,
) -> Path:
    """Save a PNG: top-down trajectories (phases in colour, heading arrows, bodies at key
    moments) and, below, heading, speed and distance against time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Ellipse, Patch

    if len(samples) < 2:
        raise ValueError("plot_crossing needs at least 2 samples")
    f = _frame_series(samples, world, aisle)
    lane = f["lane"]
    t = f["t"]
    fig = plt.figure(figsize=(13, 10.5), layout="constrained")
    grid = fig.add_gridspec(4, 1, height_ratios=[1.25, 1, 1, 1])
    ax_top = fig.add_subplot(grid[0])
    s_values = [v for v in f["rs"] + f["ps"] if not math.isnan(v)]
    s_min = max(min(s_values) - 0.3, -1.2)
    s_max = min(max(s_values) + 0.3, lane.length_m + 1.2)
    _draw_aisle(ax_top, lane, f["sign"], s_min, s_max)
    # robot path coloured by phase
    for i in range(1, len(t)):
        ax_top.plot(
            f["rs"][i - 1 : i + 1],
            f["rl"][i - 1 : i + 1],
            color=PHASE_COLOURS.get(f["phase"][i], "black"),
            lw=3,
            solid_capstyle="butt",
        )
    ax_top.plot(f["ps"], f["pl"], color="#555555", lw=1.5, ls="--", label="person")
    # heading arrows every 0.5 s
    every = max(1, round(0.5 / max(t[1] - t[0], 1e-6)))
    for i in range(0, len(t), every):
        yaw = math.radians(f["yaw"][i])
        ax_top.annotate(
            "",
            xy=(f["rs"][i] + 0.22 * math.cos(yaw), f["rl"][i] + 0.22 * math.sin(yaw)),
            xytext=(f["rs"][i], f["rl"][i]),
            arrowprops={"arrowstyle": "->", "color": "black", "lw": 0.8},
        )
    # bodies at the key moments
    events = [
        ("step", metrics.step_start_s),
        ("rotate", metrics.rotation_start_s),
        ("crossing", metrics.crossing_s),
    ]
    for label, when in events:
        if when is None:
            continue
        i = min(range(len(t)), key=lambda k: abs(t[k] - when))
        ax_top.add_patch(
            Circle((f["rs"][i], f["rl"][i]), robot_radius_m, fill=False, color="black", lw=0.8)
        )
        ax_top.text(f["rs"][i], f["rl"][i] + robot_radius_m + 0.02, label, ha="center", fontsize=8)
        person = samples[i].person_truth
        if person is not None and not math.isnan(f["ps"][i]):
            breadth_axis = math.degrees(f["pheading"][i] + math.pi / 2 + person.shoulder_turn_rad)
            ax_top.add_patch(
                Ellipse(
                    (f["ps"][i], f["pl"][i]),
                    person.breadth_m,
                    person.depth_m,
                    angle=breadth_axis,
                    fill=False,
                    color="#555555",
                    lw=0.8,
                )
            )
    phases_seen = [p for p in PHASE_COLOURS if p in set(f["phase"])]
    handles: list[Any] = [
        Patch(color=PHASE_COLOURS[p], label=p.replace("_", " ")) for p in phases_seen
    ]
    handles.append(plt.Line2D([], [], color="#555555", ls="--", label="person"))
    ax_top.legend(
        handles=handles,
        loc="lower left",
        ncol=len(handles),
        fontsize=8,
        frameon=False,
        bbox_to_anchor=(0, 1.0),  # just above the axes, below the title's pad
        borderaxespad=0.2,
    )
    ax_top.set_title(title or f"{metrics.condition.label}: crossing in the {aisle} aisle", pad=28)

    def shade(ax) -> None:
        start = 0
        for i in range(1, len(t) + 1):
            if i == len(t) or f["phase"][i] != f["phase"][start]:
                ax.axvspan(
                    t[start],
                    t[min(i, len(t) - 1)],
                    color=PHASE_COLOURS.get(f["phase"][start], "white"),
                    alpha=0.12,
                    lw=0,
                )
                start = i
        for _, when in events:
            if when is not None:
                ax.axvline(when, color="black", lw=0.8, ls=":")
        ax.grid(True, alpha=0.3)

    ax_h = fig.add_subplot(grid[1])
    ax_h.plot(t, f["yaw"], color="black", label="robot yaw vs direction of travel")
    ax_h.plot(t, f["pturn"], color="#555555", ls="--", label="person's shoulder turn")
    ax_h.set_ylabel("angle (deg)")
    ax_h.legend(loc="upper right", fontsize=8)
    shade(ax_h)
    ax_v = fig.add_subplot(grid[2], sharex=ax_h)
    ax_v.plot(t, f["rv"], color="black", label="robot speed")
    ax_v.plot(t, f["pv"], color="#555555", ls="--", label="person speed")
    ax_v.set_ylabel("speed (m/s)")
    ax_v.legend(loc="upper right", fontsize=8)
    shade(ax_v)
    ax_d = fig.add_subplot(grid[3], sharex=ax_h)
    ax_d.plot(t, f["d"], color="black", label="centre distance")
    ax_d.plot(t, f["clear"], color="#d62728", label="body clearance")
    ax_d.plot(t, f["rl"], color="#1f77b4", label="robot lateral position")
    ax_d.axhline(0.0, color="grey", lw=0.6)
    ax_d.set_ylabel("distance (m)")
    ax_d.set_xlabel("time (s)")
    ax_d.set_ylim(
        -0.3,
        min(6.0, max(v for v in f["d"] if not math.isnan(v)) + 0.2)
        if any(not math.isnan(v) for v in f["d"])
        else 1.0,
    )
    ax_d.legend(loc="upper right", fontsize=8)
    shade(ax_d)
    out = Path(path)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def animate_crossing(
    samples: Sequence[TelemetrySample],
    *,
    world: World,
    aisle: str,
    path: str | Path,
    robot_radius_m: float = 0.27,
    max_frames: int = 60,
    perception_frames: Sequence[Any] = (),
) -> Path:
    """Save the crossing as a short animation: ``.gif`` (Pillow) or ``.html`` (JavaScript).

    ``perception_frames`` (``sim.sensors.PerceptionFrame``: ``t_s``, ``scan_xy``,
    ``particles_xy``, from a lidar run) adds the scan points and the particles.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation
    from matplotlib.patches import Circle, Ellipse

    out = Path(path)
    if out.suffix.lower() not in (".gif", ".html"):
        raise ValueError(f"animation file must end in .gif or .html, got {out.name!r}")
    if len(samples) < 2:
        raise ValueError("animate_crossing needs at least 2 samples")
    f = _frame_series(samples, world, aisle)
    lane = f["lane"]
    t = f["t"]
    # only the interesting part: from a little before the step to the return to the middle
    step_i = next((i for i, p in enumerate(f["phase"]) if p in ("slow_down", "step")), 0)
    end_i = next(
        (i for i in range(step_i, len(t)) if f["phase"][i] == "free" and i > step_i + 5),
        len(t) - 1,
    )
    first = max(0, step_i - 15)
    last = min(len(t) - 1, end_i + 15)
    indices = list(range(first, last + 1))
    stride = max(1, math.ceil(len(indices) / max_frames))
    indices = indices[::stride]
    fig, ax = plt.subplots(figsize=(9, 2.6), layout="constrained")
    s_lo = min(f["rs"][first], 0.0) - 0.3
    s_hi = max(f["rs"][last], lane.length_m) + 0.3
    _draw_aisle(ax, lane, f["sign"], s_lo, s_hi)
    (trail,) = ax.plot([], [], color="#1f77b4", lw=1.5)
    robot = Circle((0, 0), robot_radius_m, color="#1f77b4", alpha=0.5)
    ax.add_patch(robot)
    (nose,) = ax.plot([], [], color="black", lw=2)
    person = Ellipse((0, 0), 0.45, 0.25, color="#555555", alpha=0.5)
    ax.add_patch(person)
    label = ax.text(s_lo + 0.05, lane.width_m / 2 + 0.03, "", fontsize=9)
    by_time = {round(fr.t_s, 3): fr for fr in perception_frames}
    scan_dots = ax.scatter([], [], s=3, color="#d62728", zorder=3)
    particle_dots = ax.scatter([], [], s=2, color="#2ca02c", alpha=0.6, zorder=3)

    def to_aisle(xy: Any) -> Any:
        import numpy as np

        ux, uy = lane.direction
        dx, dy = xy[:, 0] - lane.top[0], xy[:, 1] - lane.top[1]
        sign = f["sign"]
        return np.column_stack((sign * (dx * ux + dy * uy), sign * (-dx * uy + dy * ux)))

    def draw(k: int):
        i = indices[k]
        trail.set_data(f["rs"][first : i + 1], f["rl"][first : i + 1])
        robot.center = (f["rs"][i], f["rl"][i])
        yaw = math.radians(f["yaw"][i])
        nose.set_data(
            [f["rs"][i], f["rs"][i] + robot_radius_m * math.cos(yaw)],
            [f["rl"][i], f["rl"][i] + robot_radius_m * math.sin(yaw)],
        )
        p = samples[i].person_truth
        if p is not None and not math.isnan(f["ps"][i]):
            person.set_visible(True)
            person.center = (f["ps"][i], f["pl"][i])
            person.width = p.breadth_m
            person.height = p.depth_m
            person.angle = math.degrees(f["pheading"][i] + math.pi / 2 + p.shoulder_turn_rad)
        else:
            person.set_visible(False)
        label.set_text(f"t = {t[i]:4.1f} s   {f['phase'][i].replace('_', ' ')}")
        frame = by_time.get(round(samples[i].t_s, 3))
        if frame is not None:
            scan_dots.set_offsets(to_aisle(frame.scan_xy))
            particle_dots.set_offsets(to_aisle(frame.particles_xy))
        return trail, robot, nose, person, label, scan_dots, particle_dots

    anim = animation.FuncAnimation(
        fig, draw, frames=len(indices), interval=100 * stride, blit=False
    )
    if out.suffix.lower() == ".gif":
        anim.save(out, writer=animation.PillowWriter(fps=max(1, round(10 / stride))), dpi=70)
    else:
        out.write_text(anim.to_jshtml(fps=max(1, round(10 / stride))), encoding="utf-8")
    plt.close(fig)
    return out


# --------------------------------------------------------------------------- scenarios
PERSON_COLOURS = ("#555555", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22")
PHASE_COLOURS.update(
    {
        "let_pass": "#ffbb78",
        "wait_standing": "#ff9896",
        "yield_outside": "#c5b0d5",
        "back_out": "#000000",
        "blocked": "#7f0000",
    }
)


def _draw_map(ax, world: World) -> None:
    from matplotlib.patches import Polygon

    boundary = world.spec.boundary.points
    ax.add_patch(Polygon(boundary, closed=True, fill=False, lw=2, color="black"))
    for shelf in world.spec.shelves:
        ax.add_patch(Polygon(shelf.points, closed=True, color="#d9c7a7", ec="black"))
    x0, y0, x1, y1 = world.bounds
    ax.set_xlim(x0 - 0.1, x1 + 0.1)
    ax.set_ylim(y0 - 0.1, y1 + 0.1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def plot_scenario(
    samples: Sequence[TelemetrySample],
    metrics: CrossingMetrics,
    *,
    world: World,
    path: str | Path,
    robot_radius_m: float = 0.27,
    title: str | None = None,
) -> Path:
    """Save a PNG of a scenario: the store from above with the robot's path (phases in
    colour, safety stops as red crosses) and every person's path (dots each second), and
    against time the robot's speed and its body clearance to each person."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    if len(samples) < 2:
        raise ValueError("plot_scenario needs at least 2 samples")
    t0 = samples[0].t_s
    t = [s.t_s - t0 for s in samples]
    count = max(len(s.all_people()) for s in samples)
    fig = plt.figure(figsize=(13, 9), layout="constrained")
    grid = fig.add_gridspec(2, 2, width_ratios=[1, 1.6])
    ax_map = fig.add_subplot(grid[:, 0])
    ax_speed = fig.add_subplot(grid[0, 1])
    ax_gap = fig.add_subplot(grid[1, 1], sharex=ax_speed)
    _draw_map(ax_map, world)
    xs = [s.robot_pose.x_m for s in samples]
    ys = [s.robot_pose.y_m for s in samples]
    for i in range(1, len(samples)):
        ax_map.plot(
            xs[i - 1 : i + 1],
            ys[i - 1 : i + 1],
            color=PHASE_COLOURS.get(samples[i].phase, "black"),
            lw=3,
            solid_capstyle="butt",
        )
    stops = [i for i, s in enumerate(samples) if s.safety_reason]
    ax_map.plot([xs[i] for i in stops], [ys[i] for i in stops], "x", color="red", ms=5)
    every = max(1, round(1.0 / max(t[1] - t[0], 1e-6)))
    for k in range(count):
        colour = PERSON_COLOURS[k % len(PERSON_COLOURS)]
        px, py, clear = [], [], []
        for s in samples:
            everyone = s.all_people()
            p = everyone[k] if k < len(everyone) else None
            if p is None or p.behaviour in ("absent", "done"):
                px.append(math.nan)
                py.append(math.nan)
                clear.append(math.nan)
                continue
            px.append(p.x_m)
            py.append(p.y_m)
            angle = p.heading_rad + math.pi / 2 + p.shoulder_turn_rad
            from study_app.robot.geometry import ellipse_circle_clearance

            clear.append(
                ellipse_circle_clearance(
                    p.x_m,
                    p.y_m,
                    angle,
                    p.breadth_m / 2,
                    p.depth_m / 2,
                    s.robot_pose.x_m,
                    s.robot_pose.y_m,
                    robot_radius_m,
                )
            )
        ax_map.plot(px, py, color=colour, lw=1.2, ls="--")
        ax_map.plot(px[::every], py[::every], ".", color=colour, ms=4)
        ax_gap.plot(t, clear, color=colour, lw=1.5, label=f"person {k + 1}")
    ax_speed.plot(t, [s.robot_velocity.speed_mps for s in samples], color="#1f77b4", lw=1.8)
    for i in range(1, len(samples)):
        ax_speed.axvspan(
            t[i - 1], t[i], color=PHASE_COLOURS.get(samples[i].phase, "white"), alpha=0.15, lw=0
        )
    ax_speed.set_ylabel("robot speed (m/s)")
    ax_gap.axhline(0.0, color="black", lw=0.8)
    ax_gap.set_ylim(-0.05, 2.0)
    ax_gap.set_ylabel("body clearance robot-person (m)")
    ax_gap.set_xlabel("time (s)")
    ax_gap.legend(loc="upper right", fontsize=8)
    phases = list(dict.fromkeys(s.phase for s in samples))
    handles = [Line2D([], [], color=PHASE_COLOURS.get(p, "black"), lw=3, label=p) for p in phases]
    handles.append(Line2D([], [], color="red", marker="x", ls="", label="safety layer"))
    ax_map.legend(handles=handles, loc="center", fontsize=8, title="robot phase")
    m = metrics
    summary = (
        f"goal {'reached' if m.reached_goal else 'not reached'}"
        + (f" in {m.time_to_goal_s:.1f} s" if m.time_to_goal_s is not None else "")
        + f"; min clearance {m.min_clearance_m} m, wall {m.min_wall_clearance_m} m"
        + ("; BLOCKED: " + str(m.blocked_reason) if m.blocked else "")
        + ("; COLLISION" if m.collision else "")
    )
    fig.suptitle((title + "\n" if title else "") + summary, fontsize=11)
    out = Path(path)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def animate_scenario(
    samples: Sequence[TelemetrySample],
    *,
    world: World,
    path: str | Path,
    robot_radius_m: float = 0.27,
    max_frames: int = 80,
) -> Path:
    """Save a scenario as an animation of the store from above (``.gif`` or ``.html``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation
    from matplotlib.patches import Circle, Ellipse

    out = Path(path)
    if out.suffix.lower() not in (".gif", ".html"):
        raise ValueError(f"animation file must end in .gif or .html, got {out.name!r}")
    if len(samples) < 2:
        raise ValueError("animate_scenario needs at least 2 samples")
    count = max(len(s.all_people()) for s in samples)
    stride = max(1, math.ceil(len(samples) / max_frames))
    indices = list(range(0, len(samples), stride))
    fig, ax = plt.subplots(figsize=(4.5, 8), layout="constrained")
    _draw_map(ax, world)
    robot = Circle((0, 0), robot_radius_m, color="#1f77b4", alpha=0.6)
    ax.add_patch(robot)
    (nose,) = ax.plot([], [], color="black", lw=2)
    bodies = []
    for k in range(count):
        body = Ellipse((0, 0), 0.45, 0.25, color=PERSON_COLOURS[k % len(PERSON_COLOURS)], alpha=0.6)
        ax.add_patch(body)
        bodies.append(body)
    x0, _, _, y1 = world.bounds
    label = ax.text(x0 + 0.05, y1 - 0.3, "", fontsize=8)

    def draw(frame: int):
        s = samples[indices[frame]]
        pose = s.robot_pose
        robot.center = (pose.x_m, pose.y_m)
        nose.set_data(
            [pose.x_m, pose.x_m + robot_radius_m * math.cos(pose.theta_rad)],
            [pose.y_m, pose.y_m + robot_radius_m * math.sin(pose.theta_rad)],
        )
        everyone = s.all_people()
        for k, body in enumerate(bodies):
            p = everyone[k] if k < len(everyone) else None
            if p is None or p.behaviour in ("absent", "done"):
                body.set_visible(False)
                continue
            body.set_visible(True)
            body.center = (p.x_m, p.y_m)
            body.width = p.breadth_m
            body.height = p.depth_m
            body.angle = math.degrees(p.heading_rad + math.pi / 2 + p.shoulder_turn_rad)
        label.set_text(f"t = {s.t_s - samples[0].t_s:4.1f} s  {s.phase.replace('_', ' ')}")
        return [robot, nose, label, *bodies]

    anim = animation.FuncAnimation(fig, draw, frames=len(indices), interval=100 * stride)
    if out.suffix.lower() == ".gif":
        anim.save(out, writer=animation.PillowWriter(fps=max(1, round(10 / stride))), dpi=60)
    else:
        out.write_text(anim.to_jshtml(fps=max(1, round(10 / stride))), encoding="utf-8")
    plt.close(fig)
    return out


def plot_perception(
    samples: Sequence[TelemetrySample],
    *,
    world: World,
    path: str | Path,
    title: str | None = None,
) -> Path:
    """Save a PNG of what the robot believed next to the truth.

    Left: the true paths of the robot and the person on the store map; middle: the estimated
    ones (the localisation, and every confirmed track, one colour per track id); right: the
    localisation's position and heading errors and the tracking error against time.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    from study_app.robot.perception.evaluation import perception_accuracy

    if len(samples) < 2:
        raise ValueError("plot_perception needs at least 2 samples")
    t0 = samples[0].t_s
    fig = plt.figure(figsize=(13, 8.5), layout="constrained")
    grid = fig.add_gridspec(3, 3, width_ratios=[1, 1, 1.6])
    ax_truth = fig.add_subplot(grid[:, 0])
    ax_est = fig.add_subplot(grid[:, 1], sharex=ax_truth, sharey=ax_truth)
    x0, y0, x1, y1 = world.bounds
    for ax, name in ((ax_truth, "truth"), (ax_est, "estimate")):
        boundary, *shelves = world.polygons
        ax.add_patch(Polygon(boundary.points, closed=True, fill=False, color="black", lw=1.5))
        for shelf in shelves:
            ax.add_patch(Polygon(shelf.points, closed=True, color="#d9c7a7"))
        ax.set_xlim(x0 - 0.2, x1 + 0.2)
        ax.set_ylim(y0 - 0.2, y1 + 0.2)
        ax.set_aspect("equal")
        ax.set_title(name)
        ax.set_xlabel("x (m)")
    ax_truth.set_ylabel("y (m)")
    rx = [s.robot_pose.x_m for s in samples]
    ry = [s.robot_pose.y_m for s in samples]
    ax_truth.plot(rx, ry, color="#1f77b4", lw=2, label="robot")
    px = [s.person_truth.x_m for s in samples if s.person_truth is not None]
    py = [s.person_truth.y_m for s in samples if s.person_truth is not None]
    ax_truth.plot(px, py, color="#555555", lw=1.5, ls="--", label="person")
    ax_truth.legend(loc="lower left", fontsize=8)
    est = [s.localisation for s in samples if s.localisation is not None]
    ax_est.plot([e.x_m for e in est], [e.y_m for e in est], color="#1f77b4", lw=2, label="robot")
    tracks: dict[int, list[tuple[float, float]]] = {}
    for s in samples:
        for p in s.people:
            tracks.setdefault(p.track_id, []).append((p.x_m, p.y_m))
    colours = ["#555555", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"]
    for k, (track_id, xy) in enumerate(sorted(tracks.items())):
        ax_est.plot(
            [q[0] for q in xy],
            [q[1] for q in xy],
            color=colours[k % len(colours)],
            lw=1.5,
            ls="--",
            label=f"track {track_id}",
        )
    ax_est.legend(loc="lower left", fontsize=8)
    # errors against time
    t_loc, e_pos, e_head = [], [], []
    for s in samples:
        if s.localisation is None:
            continue
        t_loc.append(s.t_s - t0)
        e_pos.append(100 * s.localisation.distance_to(s.robot_pose))
        e_head.append(
            math.degrees(abs(wrap_angle(s.localisation.theta_rad - s.robot_pose.theta_rad)))
        )
    t_trk, e_trk, e_vel = [], [], []
    for s in samples:
        truth = s.person_truth
        if truth is None or not s.people or world.aisle_containing(truth.x_m, truth.y_m) is None:
            continue
        near = min(s.people, key=lambda p: math.hypot(p.x_m - truth.x_m, p.y_m - truth.y_m))
        d = math.hypot(near.x_m - truth.x_m, near.y_m - truth.y_m)
        if d > 1.0:
            continue
        t_trk.append(s.t_s - t0)
        e_trk.append(100 * d)
        e_vel.append(math.hypot(near.vx_mps - truth.vx_mps, near.vy_mps - truth.vy_mps))
    acc = perception_accuracy(samples, world=world)
    ax1 = fig.add_subplot(grid[0, 2])
    ax1.plot(t_loc, e_pos, color="#1f77b4")
    ax1.set_ylabel("position error (cm)")
    ax1.set_title(
        f"localisation: RMS {100 * (acc.localisation_rmse_m or 0):.1f} cm, "
        f"{acc.localisation_heading_rmse_deg or 0:.2f} deg"
    )
    ax2 = fig.add_subplot(grid[1, 2], sharex=ax1)
    ax2.plot(t_loc, e_head, color="#1f77b4")
    ax2.set_ylabel("heading error (deg)")
    ax3 = fig.add_subplot(grid[2, 2], sharex=ax1)
    ax3.plot(t_trk, e_trk, color="#555555", label="position (cm)")
    ax3.plot(t_trk, [100 * v for v in e_vel], color="#d62728", label="velocity (cm/s)")
    ax3.set_ylabel("tracking error (in the aisle)")
    ax3.set_xlabel("time (s)")
    ax3.legend(loc="upper right", fontsize=8)
    pos_rms = 100 * (acc.tracking_position_rmse_m or 0)
    vel_rms = acc.tracking_velocity_rmse_mps or 0
    ax3.set_title(f"person tracking: RMS {pos_rms:.1f} cm, {vel_rms:.3f} m/s")
    for ax in (ax1, ax2, ax3):
        ax.grid(True, alpha=0.3)
        ax.set_ylim(bottom=0)
    fig.suptitle(title or "perception: estimate vs truth")
    out = Path(path)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
