"""Topology and form-finding of the class-1 N-bar prism.

Topology (DESIGN.md): rod i joins nodes 2i (left polygon) and 2i+1 (right polygon); active cables are
the two rings (2i, 2i+2) and (2i+1, 2i+3); passive cables are the cross cables (2i, 2i+3), indices
mod 2N.

Form-finding uses the regular-prism closed form and then checks it with the force-density method.
With left node i at angle 2*pi*i/N and right node i at that angle plus a twist phi, equilibrium of a
left node gives, with force densities q (force / length; > 0 tension, < 0 compression):

* axial balance: q_rod = -q_cross;
* tangential balance: sin(phi + 2*pi/N) = sin(phi), i.e. phi = -(pi/2 + pi/N) on the branch where
  the rings are in tension (the other root puts them in compression);
* radial balance: q_ring = q_cross / (2 sin(pi/N)).

The lateral width (distance between the ring planes) and the rod length then fix the ring size,
and the chosen cross-cable tension fixes the scale of every force. The result is verified by the
nodal force residual and by the force-density matrix being positive semi-definite with nullity 4
(super-stability, Connelly 1982).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from tensegrity_bench.generator.spec import PrismSpec, SpecError

ROD, PASSIVE, ACTIVE = "rod", "passive", "active"


@dataclass(frozen=True)
class Member:
    """One rod or cable between end caps ``a`` < ``b`` (node ids)."""

    a: int
    b: int
    kind: str

    @property
    def cable_name(self) -> str:
        """MJCF tendon name for a cable (``cable_{a}_{b}``)."""
        return f"cable_{self.a}_{self.b}"

    @property
    def motor_name(self) -> str:
        """MJCF actuator name for an active cable (``motor_{a}_{b}``)."""
        return f"motor_{self.a}_{self.b}"


def prism_members(bars: int) -> list[Member]:
    """Rods, then passive cross cables, then active rings (left ring first), each with a < b."""
    n2 = 2 * bars

    def member(i: int, j: int, kind: str) -> Member:
        i, j = i % n2, j % n2
        return Member(min(i, j), max(i, j), kind)

    rods = [member(2 * i, 2 * i + 1, ROD) for i in range(bars)]
    passive = [member(2 * i, 2 * i + 3, PASSIVE) for i in range(bars)]
    left = [member(2 * i, 2 * i + 2, ACTIVE) for i in range(bars)]
    right = [member(2 * i + 1, 2 * i + 3, ACTIVE) for i in range(bars)]
    return rods + passive + left + right


@dataclass(frozen=True)
class FormFound:
    """A self-equilibrium of the prism in its own frame (lateral axis +x, centroid at the origin).

    Attributes:
        nodes: (2N, 3) end-cap centres, m.
        members: rods, passive, active (see :func:`prism_members`).
        lengths: (M,) member lengths in the rest shape, m.
        force_density: (M,) q = force / length, N/m; > 0 tension, < 0 compression.
        twist: right polygon's rotation against the left one, rad.
        residual: largest nodal force imbalance, N.
        fd_nullity: nullity of the force-density matrix (4 for a super-stable 3-D tensegrity).
        fd_min_eig: smallest non-zero eigenvalue of the force-density matrix (> 0: PSD).
    """

    nodes: np.ndarray
    members: list[Member]
    lengths: np.ndarray
    force_density: np.ndarray
    twist: float
    residual: float
    fd_nullity: int
    fd_min_eig: float

    @property
    def forces(self) -> np.ndarray:
        """Member axial forces, N (> 0 tension, < 0 compression)."""
        return self.force_density * self.lengths


def form_find(spec: PrismSpec) -> FormFound:
    """Closed-form regular prism for ``spec``, checked by the force-density method.

    Raises:
        SpecError: the rings come out too small for the end caps to pass each other.
    """
    n = spec.bars
    phi = -(math.pi / 2 + math.pi / n)
    width = spec.lateral_width
    radius = math.sqrt((spec.rod_length**2 - width**2) / (2 * (1 - math.cos(phi))))
    ring = 2 * radius * math.sin(math.pi / n)
    if ring <= 3 * spec.cap_radius:
        raise SpecError(
            f"ring cables of {ring:.4f} m leave no room between end caps (need > 3 x cap_radius); "
            f"lower lateral_width (got {width}) or use fewer bars"
        )
    nodes = np.zeros((2 * n, 3))
    for i in range(n):
        theta = 2 * math.pi * i / n
        nodes[2 * i] = (-width / 2, radius * math.cos(theta), radius * math.sin(theta))
        nodes[2 * i + 1] = (width / 2, radius * math.cos(theta + phi), radius * math.sin(theta + phi))

    members = prism_members(n)
    lengths = np.array([np.linalg.norm(nodes[m.b] - nodes[m.a]) for m in members])
    cross_length = lengths[n]
    q_cross = spec.prestress / cross_length
    q_of = {ROD: -q_cross, PASSIVE: q_cross, ACTIVE: q_cross / (2 * math.sin(math.pi / n))}
    q = np.array([q_of[m.kind] for m in members])

    # Force-density matrix D (2N x 2N): equilibrium is D @ nodes = 0 with no external load.
    d = np.zeros((2 * n, 2 * n))
    for m, qm in zip(members, q, strict=True):
        d[m.a, m.a] += qm
        d[m.b, m.b] += qm
        d[m.a, m.b] -= qm
        d[m.b, m.a] -= qm
    residual = float(np.abs(d @ nodes).max())
    eig = np.linalg.eigvalsh(d)
    tol = 1e-9 * np.abs(eig).max()
    nullity = int(np.sum(np.abs(eig) < tol))
    min_eig = float(eig[np.abs(eig) >= tol].min())
    return FormFound(nodes, members, lengths, q, phi, residual, nullity, min_eig)


def mirrored(form: FormFound) -> FormFound:
    """The mirror image of ``form`` (y -> -y): the prism of the other handedness, same members and forces.

    A twisted prism is chiral; its mirror image is an equilibrium with the same force densities and
    lengths, the twist reversed.
    """
    return replace(form, nodes=form.nodes * np.array([1.0, -1.0, 1.0]), twist=-form.twist)


def segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> float:
    """Shortest distance between segments p0-p1 and q0-q1, m (Ericson, Real-Time Collision Detection 5.1.9)."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f, c, b = d1 @ d1, d2 @ d2, d2 @ r, d1 @ r, d1 @ d2
    den = a * e - b * b
    s = float(np.clip((b * f - c * e) / den, 0.0, 1.0)) if den > 1e-12 else 0.0
    t = (b * s + f) / e
    if t < 0.0:
        t, s = 0.0, float(np.clip(-c / a, 0.0, 1.0))
    elif t > 1.0:
        t, s = 1.0, float(np.clip((b - c) / a, 0.0, 1.0))
    return float(np.linalg.norm(p0 + s * d1 - (q0 + t * d2)))


def min_rod_clearance(nodes: np.ndarray, bars: int) -> float:
    """Smallest axis-to-axis distance between two different rods (m)."""
    best = math.inf
    for i in range(bars):
        for j in range(i + 1, bars):
            dist = segment_distance(nodes[2 * i], nodes[2 * i + 1], nodes[2 * j], nodes[2 * j + 1])
            best = min(best, dist)
    return best


def cable_site(spec: PrismSpec, nodes: np.ndarray, cap: int, other: int) -> np.ndarray:
    """Where the cable from end cap ``cap`` to end cap ``other`` attaches, in the frame of ``nodes``.

    The site lies on the circle of radius ``cable_site_offset`` about the rod axis,
    ``cable_site_inset`` in from the cap centre, at the point of that circle facing the cable's
    other end (docs/versions.md row 2: the authors' sites sit 0.0675 m off the axis, 0.668 m from the
    rod centre). With both values 0 it is the cap centre. The rule only uses the pose, so it works
    for every N and both cable types, and it commutes with any rigid motion of ``nodes``.
    """
    centre = nodes[cap]
    if spec.sites_on_axis:
        return centre.copy()
    axis = centre - nodes[cap ^ 1]  # rod i joins caps 2i and 2i + 1: the partner is cap ^ 1
    axis /= np.linalg.norm(axis)
    centre = centre - spec.cable_site_inset * axis
    toward = nodes[other] - centre
    radial = toward - (toward @ axis) * axis
    return centre + spec.cable_site_offset * radial / np.linalg.norm(radial)


def member_lengths(spec: PrismSpec, form: FormFound) -> np.ndarray:
    """Length of each member in the rest shape as MuJoCo measures it, m.

    Rods: cap centre to cap centre. Cables: site to site (:func:`cable_site`), which is what the
    tendon length, the servo command and the spring's rest length refer to.
    """
    out = form.lengths.copy()
    for idx, m in enumerate(form.members):
        if m.kind != ROD:
            a, b = cable_site(spec, form.nodes, m.a, m.b), cable_site(spec, form.nodes, m.b, m.a)
            out[idx] = float(np.linalg.norm(b - a))
    return out


def passive_rest_lengths(spec: PrismSpec, form: FormFound) -> np.ndarray:
    """Unstretched length L0 of each member (m): passive L - T/k; others their rest-shape length."""
    out = member_lengths(spec, form)
    for idx, m in enumerate(form.members):
        if m.kind == PASSIVE:
            out[idx] -= form.forces[idx] / spec.passive_stiffness
    return out


def nominal_setpoints(spec: PrismSpec, form: FormFound) -> np.ndarray:
    """Servo length command of each active cable that holds the rest shape's tension (m).

    The servo pulls with ``gain * (L - command)``, so the command sits ``T / gain`` below the
    rest-shape length L (site to site). This is v0's nominal balanced length l0.
    """
    active = [idx for idx, m in enumerate(form.members) if m.kind == ACTIVE]
    return member_lengths(spec, form)[active] - form.forces[active] / spec.servo_gain
