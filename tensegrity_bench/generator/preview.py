"""A deterministic PNG preview of a morphology's settled home pose (matplotlib, Agg)."""

from __future__ import annotations

import io
from typing import TYPE_CHECKING

from matplotlib.figure import Figure

from tensegrity_bench._mujoco import mujoco
from tensegrity_bench.generator.formfind import ACTIVE, PASSIVE, ROD

if TYPE_CHECKING:
    from tensegrity_bench.generator.build import Morphology

STYLE = {
    ROD: {"color": "#c77a1e", "linewidth": 5.0},
    ACTIVE: {"color": "#d62020", "linewidth": 1.6},
    PASSIVE: {"color": "#2050d6", "linewidth": 1.2, "linestyle": "--"},
}


def preview_png(morph: Morphology) -> bytes:
    """Three-quarter view of the home pose: rods, active (red) and passive (blue, dashed) cables."""
    from tensegrity_bench.generator.build import cap_positions

    model = mujoco.MjModel.from_xml_string(morph.xml)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    caps = cap_positions(model, data)

    fig = Figure(figsize=(5, 4), dpi=100)
    ax = fig.add_subplot(projection="3d")
    for m in morph.form.members:
        seg = caps[[m.a, m.b]]
        ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], **STYLE[m.kind])
    ax.scatter(caps[:, 0], caps[:, 1], caps[:, 2], color="black", s=18, depthshade=False)
    for k, p in enumerate(caps):
        ax.text(p[0], p[1], p[2] + 0.05, str(k), fontsize=7)
    span = max(float((caps.max(axis=0) - caps.min(axis=0)).max()) / 2, 0.5)
    centre = caps.mean(axis=0)
    ax.set_xlim(centre[0] - span, centre[0] + span)
    ax.set_ylim(centre[1] - span, centre[1] + span)
    ax.set_zlim(0, 2 * span)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=22, azim=-60)
    ax.set_xlabel("x (forward) [m]")
    ax.set_ylabel("y (lateral) [m]")
    ax.set_zlabel("z [m]")
    s = morph.summary
    ax.set_title(
        f"prism{morph.spec.bars}: {s['mass_kg']:.1f} kg, cross-cable tension {s['passive_tension_N']:.0f} N", fontsize=9
    )
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    return buf.getvalue()
