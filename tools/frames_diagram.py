"""Draw docs/img/frames.png: launch and body frames, stations, angle of attack, gimbal angle, slosh and bending
coordinates in the pitch plane, with the signs of docs/conventions.md. Run: ``python tools/frames_diagram.py``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Arc, FancyArrowPatch, Polygon, Rectangle

OUT = Path(__file__).resolve().parent.parent / "docs" / "img" / "frames.png"


def _arrow(ax, p, q, color="k", lw=1.6, **kw):
    ax.add_patch(FancyArrowPatch(tuple(p), tuple(q), arrowstyle="-|>", mutation_scale=14, color=color, lw=lw,
                                 shrinkA=0, shrinkB=0, **kw))


def _angle(ax, centre, radius, a_from, a_to, color, text, text_radius, **kw):
    """Arc from direction a_from to a_to (degrees, counter-clockwise positive) with a label at its middle."""
    lo, hi = min(a_from, a_to), max(a_from, a_to)
    ax.add_patch(Arc(centre, 2 * radius, 2 * radius, theta1=lo, theta2=hi, color=color, lw=1.2))
    mid = np.radians(0.5 * (lo + hi))
    ax.text(centre[0] + text_radius * np.cos(mid), centre[1] + text_radius * np.sin(mid), text, color=color,
            ha="center", va="center", **kw)


def _launch_panel(ax) -> None:
    ax.set_aspect("equal")
    ax.axis("off")
    _arrow(ax, (0, 0), (0, 2.2))
    _arrow(ax, (0, 0), (2.2, 0))
    ax.text(0.0, 2.45, "$x_L$ (up)", ha="center", fontsize=11)
    ax.text(2.45, -0.05, "$y_L$\n(downrange)", ha="left", va="center", fontsize=10)
    ax.text(0.12, 0.12, "$z_L$ ⊙", fontsize=9, ha="left", va="bottom")
    theta = np.radians(25.0)
    ex = np.array([np.sin(theta), np.cos(theta)])
    ey = np.array([np.cos(theta), -np.sin(theta)])
    base = np.array([0.9, 0.6])
    ax.add_patch(Polygon([base + 0.18 * ey, base + 2.6 * ex + 0.18 * ey, base + 3.1 * ex, base + 2.6 * ex - 0.18 * ey,
                          base - 0.18 * ey], closed=True, fc="0.93", ec="k", lw=1.0))
    ax.plot([base[0], base[0]], [base[1], base[1] + 3.2], color="0.5", lw=0.8, ls=":")
    _angle(ax, base, 2.0, 90 - 25, 90, "0.3", "θ", 2.25, fontsize=10)
    _arrow(ax, base + 1.5 * ex, base + 1.5 * ex + 0.9 * ex, color="k", lw=1.2)
    ax.text(*(base + 2.6 * ex + (-0.6, 0.25)), "$x_b$", fontsize=10)
    ax.text(-0.3, -0.9, "launch frame L: fixed at the pad,\ngravity g = -g0 x_L; the pitch program\n"
            "turns x_b from x_L toward y_L by θ(t);\nthe CG moves forward (toward the nose)\nas propellant drains",
            fontsize=8.5, va="top")
    ax.set_xlim(-0.6, 3.6)
    ax.set_ylim(-2.0, 4.2)


def _body_panel(ax) -> None:
    ax.set_aspect("equal")
    ax.axis("off")
    L, R = 10.0, 0.55
    # x_b to the right (forward), y_b up, z_b out of the page; tail at x = 0, nose at x = L
    ax.add_patch(Polygon([(0, R), (8.3, R), (L, 0), (8.3, -R), (0, -R)], closed=True, fc="0.94", ec="k", lw=1.2))
    # bending: first mode with a positive coordinate (nose moves +y_b)
    x = np.linspace(0, L, 80)
    u = -0.38 * np.cos(np.pi * x / L)
    ax.plot(x, u, color="C0", lw=1.4, ls="--")
    ax.text(8.9, 0.72, "elastic axis, eta.bend_y.1 > 0\n(nose displaced +y_b)", color="C0", fontsize=8.5,
            ha="center", va="bottom")
    # tank and slosh mass displaced +y_b
    ax.add_patch(Rectangle((2.2, -0.45), 2.0, 0.9, fc="#dbe9ff", ec="C0", lw=0.8))
    ax.plot(3.2, 0.25, "o", ms=8, color="C0")
    _arrow(ax, (3.2, 0.0), (3.2, 0.22), color="C0", lw=1.0)
    ax.text(2.6, -1.0, "tank: slosh mass at σ_y > 0\n(slosh.<tank>.1.y)", color="C0", fontsize=8.5, ha="center",
            va="top")
    # origin and body axes
    o = np.array([5.2, 0.0])
    ax.plot(*o, "ko", ms=4)
    _arrow(ax, o, o + (1.5, 0))
    _arrow(ax, o, o + (0, 1.4))
    ax.text(o[0] + 1.3, o[1] + 0.15, "$x_b$", fontsize=11)
    ax.text(o[0] + 0.1, o[1] + 1.5, "$y_b$", fontsize=11)
    ax.text(o[0] - 0.2, o[1] - 0.25, "$z_b$ ⊙", fontsize=9, ha="right", va="top")
    ax.text(o[0], o[1] - 0.9, "origin at s_ref\n(lift-off CG)", fontsize=8.5, ha="center", va="top")
    # CG and CP
    ax.plot(6.1, 0.0, marker="o", ms=10, mfc="w", mec="k")
    ax.plot(6.1, 0.0, marker="+", ms=10, color="k")
    ax.text(6.1, 0.7, "CG", fontsize=9, ha="center")
    ax.plot(7.6, 0.0, marker="D", ms=7, color="C3")
    ax.text(7.5, -0.95, "CP ahead of CG:\nstatically unstable", fontsize=8.5, color="C3", ha="center", va="top")
    # stations
    _arrow(ax, (L, -2.3), (6.0, -2.3), color="0.35", lw=1.0)
    ax.plot([L, L], [-2.45, -2.15], color="0.35", lw=1.0)
    ax.text(L, -2.6, "s = 0 (nose)", fontsize=8.5, color="0.3", ha="center", va="top")
    ax.text(8.0, -2.15, "station s, aft from the nose", fontsize=8.5, color="0.3", ha="center", va="bottom")
    # air-relative velocity and alpha: alpha = atan2(-v_y, v_x) > 0, the velocity below the body axis
    alpha = 14.0
    p0 = np.array([L + 0.3, 0.0])
    ev = np.array([np.cos(np.radians(-alpha)), np.sin(np.radians(-alpha))])
    _arrow(ax, p0, p0 + 2.2 * ev, color="C2")
    ax.plot([p0[0], p0[0] + 2.3], [0, 0], color="k", lw=0.8, ls=":")
    _angle(ax, p0, 1.6, -alpha, 0, "C2", "α > 0", 1.95, fontsize=9)
    ax.text(*(p0 + 2.3 * ev + (0.0, -0.35)), "V air-relative", color="C2", fontsize=9, ha="center", va="top")
    # engine and gimbal: thrust direction R_z(-delta) e_x, below the axis for delta_pitch > 0
    dp = 16.0
    et = np.array([np.cos(np.radians(-dp)), np.sin(np.radians(-dp))])
    g = np.array([0.0, 0.0])
    ax.add_patch(Polygon([(0, 0.2), (-0.7, 0.42), (-0.7, -0.42), (0, -0.2)], closed=True, fc="0.8", ec="k", lw=0.8))
    _arrow(ax, g - 2.4 * et, g - 0.75 * et, color="C1", lw=2.0)
    ax.plot([-2.6, 0], [0, 0], color="k", lw=0.8, ls=":")
    _angle(ax, g, 2.2, 180 - dp, 180, "C1", "δ_pitch > 0", 2.85, fontsize=9)
    ax.text(-1.6, -1.2, "thrust: moment +M_z\nabout the CG", color="C1", fontsize=8.5, ha="center", va="top")
    ax.set_xlim(-3.6, 13.2)
    ax.set_ylim(-3.2, 2.4)


def main() -> None:
    fig = Figure(figsize=(12.0, 4.6))
    gs = fig.add_gridspec(1, 2, width_ratios=[1.0, 3.2])
    _launch_panel(fig.add_subplot(gs[0]))
    _body_panel(fig.add_subplot(gs[1]))
    fig.suptitle("Frames and positive senses in the pitch plane (docs/conventions.md). In the yaw plane (x_b, z_b), "
                 "β > 0 and δ_yaw > 0 put V and the thrust on the +z_b side", fontsize=10)
    fig.tight_layout()
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT, dpi=110)


if __name__ == "__main__":
    main()
