"""Rigid forming tools as analytic surfaces: signed gap, its gradient and Hessian.

A tool is a rigid solid moved by the load parameter λ (for the drape: the punch
penetration, in). For points ``x`` (n × 3 array, in) :meth:`Tool.gap` returns

* ``g``   (n,)       the signed distance to the tool's surface, > 0 outside the solid;
* ``n``   (n, 3)     ∇g, the outward unit normal of the nearest surface point;
* ``H``   (n, 3, 3)  ∇²g, the surface curvature seen from x (for the consistent tangent).

:meth:`Tool.distance` returns ``g`` alone, for callers that need no normal (the step
limiter at every Newton iteration, the explicit solver at every time step).

Every tool is exact where the contact acts (g ≤ 0 and a neighbourhood); a new shape is one
small class with ``gap`` (see :class:`Plane` for the smallest one). Units: inch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .checks import positive
from .exceptions import InputError

__all__ = ["HolderPlate", "Plane", "Sphere", "Tool"]

_EYE = np.eye(3)


class Tool:
    """A rigid tool: ``gap(x, load) -> (g, n, H)``; ``name`` for reports."""

    name = "tool"

    def gap(self, x: np.ndarray, load: float):  # pragma: no cover - interface
        raise NotImplementedError

    def distance(self, x: np.ndarray, load: float) -> np.ndarray:
        """The signed gap g alone (``gap``'s first value); a shape may override it with
        a cheaper formula."""
        return self.gap(x, load)[0]


def _distance_to_point(x: np.ndarray, c: np.ndarray):
    # a diverging Newton iterate may carry huge positions: their inf/nan gaps make the
    # residual non-finite, which fails the step (solver/newton.py), without a warning here
    with np.errstate(over="ignore", invalid="ignore"):
        d = x - c
        r = np.linalg.norm(d, axis=1)
        r = np.maximum(r, 1e-300)
        n = d / r[:, None]
        H = (_EYE[None] - n[:, :, None] * n[:, None, :]) / r[:, None, None]
    return r, n, H


@dataclass(frozen=True)
class Sphere(Tool):
    """A rigid sphere of ``radius`` (in), centre ``center + load · direction``."""

    radius: float
    center: tuple[float, float, float]
    direction: tuple[float, float, float] = (0.0, 0.0, 1.0)
    name: str = "punch"

    def __post_init__(self):
        positive(f"tools.{self.name}.radius", self.radius, "in")

    def center_at(self, load: float) -> np.ndarray:
        return np.asarray(self.center, float) + load * np.asarray(self.direction, float)

    def gap(self, x, load):
        r, n, H = _distance_to_point(np.asarray(x, float), self.center_at(load))
        return r - self.radius, n, H

    def distance(self, x, load):
        with np.errstate(over="ignore", invalid="ignore"):
            return np.linalg.norm(np.asarray(x, float) - self.center_at(load), axis=1) - self.radius


@dataclass(frozen=True)
class Plane(Tool):
    """The half-space below the plane through ``point`` with outward normal ``normal``,
    moved by ``load · direction``."""

    point: tuple[float, float, float]
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    direction: tuple[float, float, float] = (0.0, 0.0, 0.0)
    name: str = "plane"

    def gap(self, x, load):
        nrm = np.asarray(self.normal, float)
        nrm = nrm / np.linalg.norm(nrm)
        p = np.asarray(self.point, float) + load * np.asarray(self.direction, float)
        x = np.asarray(x, float)
        g = (x - p) @ nrm
        return g, np.broadcast_to(nrm, x.shape).copy(), np.zeros((len(x), 3, 3))


@dataclass(frozen=True)
class HolderPlate(Tool):
    """One blank-holder plate: a slab outside a square opening, with a rounded entry edge.

    The plate occupies, for ``side = +1`` (the upper plate), the points above the plane
    z = ``z0`` outside the square opening |x − cx|, |y − cy| ≤ ``half_opening``, its
    inner edge rounded with ``edge_radius`` ρ (a quarter circle from (s = ρ, z0) to
    (s = 0, z0 + ρ), s the plan distance outside the opening); ``side = −1`` is the lower
    plate, the mirror image in z = z0. Formally the plate is C ⊕ B(ρ) with
    C = {s ≥ ρ, ±(z − z0) ≥ ρ}, so g = dist(x, C) − ρ, exact and C¹ wherever g < ρ.
    The plate's outer edge (``half_size``) must lie outside the blank; it does not act.
    The plates do not move (``load`` is ignored). Units: inch.
    """

    half_opening: float
    half_size: float
    side: int = 1
    z0: float = 0.0
    edge_radius: float = 0.1
    center: tuple[float, float] = (0.0, 0.0)
    name: str = "holder"

    def __post_init__(self):
        positive("tools.holder.half_opening", self.half_opening, "in")
        positive("tools.holder.edge_radius", self.edge_radius, "in")
        if self.half_size <= self.half_opening:
            raise InputError(
                "tools.holder.size",
                f"{2 * self.half_size:g} in: must exceed the opening {2 * self.half_opening:g} in",
            )
        if self.side not in (1, -1):
            raise InputError("tools.holder.side", f"{self.side}: must be +1 or -1")

    def _plan(self, x):
        """The plan signed distance s to the opening's square and what it is made of."""
        a = self.half_opening
        px = np.abs(x[:, 0] - self.center[0]) - a
        py = np.abs(x[:, 1] - self.center[1]) - a
        ox, oy = np.maximum(px, 0.0), np.maximum(py, 0.0)
        outside = (px > 0.0) | (py > 0.0)
        s_out = np.hypot(ox, oy)
        return px, py, ox, oy, outside, s_out, np.where(outside, s_out, np.maximum(px, py))

    def distance(self, x, load):
        x = np.asarray(x, float)
        rho = self.edge_radius
        s = self._plan(x)[-1]
        dA = np.maximum(rho - s, 0.0)
        hz = self.side * (x[:, 2] - self.z0)
        dist = np.hypot(dA, np.maximum(rho - hz, 0.0))
        # inside C = {s ≥ ρ} × {side·(z − z0) ≥ ρ}: minus the depth below its boundary
        return np.where(dist > 0.0, dist, -np.minimum(s - rho, hz - rho)) - rho

    def gap(self, x, load):
        x = np.asarray(x, float)
        rho = self.edge_radius
        s = self._plan(x)[-1]
        hz = self.side * (x[:, 2] - self.z0)
        flat = (s >= rho) & (hz < rho)
        if not flat.any():
            return self._gap_near_rim(x)
        # over the plate's flat face (plan beyond the rounded rim, not inside the plate):
        # dist(x, C) is ρ − side·(z − z0), the normal −side e_z, no curvature. These are
        # the values :meth:`_gap_near_rim` gives there to the bit, at every finite point
        # (hypot(0, d) = d, d·(∓1)/d = ∓1, e_z e_zᵀ/d − e_z e_zᵀ/d = 0; at z = ±inf it
        # would give NaN normals), at a fraction of its cost: on the drape most nodes in
        # contact are clamped between the plates.
        g = np.empty(len(x))
        grad = np.zeros((len(x), 3))
        H = np.zeros((len(x), 3, 3))
        g[flat] = (rho - hz[flat]) - rho
        grad[flat, 2] = -float(self.side)
        rest = ~flat
        if rest.any():
            g[rest], grad[rest], H[rest] = self._gap_near_rim(x[rest])
        return g, grad, H

    def _gap_near_rim(self, x):
        """:meth:`gap` by the general formula (valid at every point)."""
        rho = self.edge_radius
        sx = np.sign(x[:, 0] - self.center[0])
        sy = np.sign(x[:, 1] - self.center[1])
        # plan signed distance s to the opening's square and its gradient/Hessian (xy)
        px, py, ox, oy, outside, s_out, s = self._plan(x)
        gs = np.zeros((len(x), 3))
        Hs = np.zeros((len(x), 3, 3))
        so = np.maximum(s_out, 1e-300)
        gx = np.where(outside, ox / so, (px >= py).astype(float)) * sx
        gy = np.where(outside, oy / so, (py > px).astype(float)) * sy
        gs[:, 0], gs[:, 1] = gx, gy
        corner = (px > 0.0) & (py > 0.0)
        if corner.any():  # Euclidean distance to the opening's corner: curvature 1/s
            nxy = gs[corner][:, :2]
            Hc = (np.eye(2)[None] - nxy[:, :, None] * nxy[:, None, :]) / so[corner][:, None, None]
            Hs[np.ix_(corner, [0, 1], [0, 1])] = Hc
        # distance to C = {s ≥ ρ} × {side·(z − z0) ≥ ρ}
        dA = np.maximum(rho - s, 0.0)
        hz = self.side * (x[:, 2] - self.z0)
        dB = np.maximum(rho - hz, 0.0)
        gz = np.zeros((len(x), 3))
        gz[:, 2] = -float(self.side)
        actA = (dA > 0.0)[:, None]
        actB = (dB > 0.0)[:, None]
        QA = np.where(actA, -gs, 0.0)  # ∇dA
        QB = np.where(actB, gz, 0.0)  # ∇dB
        dist = np.hypot(dA, dB)
        far = dist > 0.0
        dd = np.where(far, dist, 1.0)
        grad = (dA[:, None] * QA + dB[:, None] * QB) / dd[:, None]
        outer = lambda a_, b_: a_[:, :, None] * b_[:, None, :]  # noqa: E731
        hA = np.where(actA[:, :, None], -Hs, 0.0)  # ∇²dA
        H = (outer(QA, QA) + outer(QB, QB) + dA[:, None, None] * hA) / dd[:, None, None]
        H -= outer(grad, grad) / dd[:, None, None]
        # inside C (deep in the plate; never reached by a converged state): depth below
        inside = ~far
        if inside.any():
            depth = np.minimum(s - rho, hz - rho)
            dist = np.where(inside, -depth, dist)
            use_s = (s - rho) <= (hz - rho)
            grad[inside] = np.where(use_s[inside, None], -gs[inside], gz[inside])
            H[inside] = 0.0
        g = dist - rho
        return g, grad, H
