"""Closed-form kinematics of the bias-extension test, to check runs against (numpy only).

Units: inch; angles in degrees (half fiber angle θ: between a tow and the load axis x;
full fiber angle: between the two tow families, 2θ).

Pin-jointed bias extension (no sliding, no jamming)
----------------------------------------------------
A bias specimen of length L (along the load axis, between the clamps) and width W, tows at
±θ0, splits into three zones (thesis §3.2, BRIEF §4):

* zone I: the two triangles at the clamps whose tows end on the clamp at both ends. They
  cannot deform. Each is bounded by the clamp (base W) and two tows at ±θ0, so its height
  along the axis is (W/2)·cot θ0;
* zone III: the central zone whose tows end on the two free edges; pure scissoring;
* zone II: the four triangles in between (one tow family ends on a clamp), sheared half as
  much as zone III.

The load axis y = W/2 crosses only zones I, III, I, so zone III spans the axial length

    D = L − W cot θ0            (= L − W at θ0 = 45°, BRIEF §4)

and, zone I being rigid, takes the whole end-to-end extension d. A tow segment of zone III
of length ℓ projects onto the axis as ℓ cos θ: ℓ cos θ0 = D before, ℓ cos θ = D + d after,
with ℓ fixed (inextensible tows, pin joints). Hence

    cos θ = cos θ0 · (D + d) / D,     d = elongation · L.

At θ0 = 45° this is (D + d) / (√2 D), the BRIEF's formula (cos 45° = 1/√2). The net locks
when the zone III tows are straight along the axis, cos θ = 1:

    d_lock = D (1/cos θ0 − 1),   elongation_lock = d_lock / L

(16 × 8 in at 45°: d_lock = 8 in · (√2 − 1) = 3.314 in = 20.7 % of 16 in). The BRIEF's
check values 31.9° at 10 % and 23.2° at 15 % (16 × 8 in, 45°) follow.

Zones from the shear angle
--------------------------
With the shear angle γ = 2θ0 − (full fiber angle) (90° minus the full angle for a ±45°
fabric), the ideal kinematics give γ_I = 0, γ_II = γ_III / 2 and γ_III at the centre.
:func:`zone_of_shear` labels each crossing by the nearest of (0, ½, 1)·γ_III.
"""

from __future__ import annotations

import math

import numpy as np

from ..checks import in_open_interval, positive
from ..exceptions import InputError

__all__ = [
    "box_stretches",
    "central_zone_length",
    "diagonal_tow_drawin",
    "pin_jointed_half_angle",
    "pin_jointed_lock_elongation",
    "pin_jointed_net_on_sphere",
    "shear_angle",
    "zone_of_shear",
]

# cos θ may exceed 1 by round-off when the elongation is exactly the lock elongation.
_COS_TOL = 1e-12


def central_zone_length(
    length: float = 16.0, width: float = 8.0, initial_half_angle: float = 45.0
) -> float:
    """Axial length D = L − W cot θ0 (in) of zone III on the load axis (L − W at 45°).

    Raises :class:`~dolfinx_preform.exceptions.InputError` if the specimen is too short to
    have a central zone (D <= 0: the two clamp triangles meet).
    """
    L = positive("length", length, "in")
    W = positive("width", width, "in")
    t0 = math.radians(in_open_interval("initial_half_angle", initial_half_angle, 0.0, 90.0, "deg"))
    D = L - W / math.tan(t0)
    if D <= 0.0:
        raise InputError(
            "length",
            f"{L:g} in leaves no central zone for width {W:g} in at ±{initial_half_angle:g}°: "
            f"must be > W cot θ0 = {W / math.tan(t0):.6g} in",
        )
    return D


def pin_jointed_half_angle(
    elongation,
    length: float = 16.0,
    width: float = 8.0,
    initial_half_angle: float = 45.0,
):
    """Half fiber angle θ (deg) of zone III in a pin-jointed bias-extension test.

    cos θ = cos θ0 · (D + d) / D with D = L − W cot θ0 and d = elongation · L (module
    docstring); at θ0 = 45° this is the BRIEF's cos θ = (D + d) / (√2 D).

    Args:
        elongation: end-to-end elongation d / L (fraction, not %); scalar or array.
        length, width: specimen L (between the clamps) and W (in).
        initial_half_angle: θ0 (deg), in (0, 90).

    Returns:
        θ (deg), same shape as ``elongation``; NaN past the lock (cos θ > 1), below
        d = −D (cos θ < 0) and where ``elongation`` is NaN.
    """
    D = central_zone_length(length, width, initial_half_angle)
    c0 = math.cos(math.radians(initial_half_angle))
    e = np.asarray(elongation, dtype=float)
    with np.errstate(invalid="ignore"):
        c = c0 * (D + e * length) / D
        valid = (c >= 0.0) & (c <= 1.0 + _COS_TOL)
        theta = np.where(valid, np.degrees(np.arccos(np.clip(c, 0.0, 1.0))), np.nan)
    return theta[()]


def pin_jointed_lock_elongation(
    length: float = 16.0, width: float = 8.0, initial_half_angle: float = 45.0
) -> float:
    """Elongation (fraction) at which the pin-jointed net locks (θ = 0 in zone III).

    elongation_lock = D (1/cos θ0 − 1) / L; 0.2071 for 16 × 8 in at 45° (BRIEF §4).
    """
    D = central_zone_length(length, width, initial_half_angle)
    return D * (1.0 / math.cos(math.radians(initial_half_angle)) - 1.0) / length


def box_stretches(half_angle, initial_half_angle: float = 45.0):
    """Stretches of the checkerboard box scissored from θ0 to θ (BRIEF §2), vectorised.

    Returns ``(L/L0, W/W0) = (cos θ / cos θ0, sin θ / sin θ0)``, each shaped like
    ``half_angle`` (deg); NaN in gives NaN out. (The scalar, validated version with log and
    engineering strains is :func:`dolfinx_preform.geometry.box_strains`.)
    """
    t0 = math.radians(in_open_interval("initial_half_angle", initial_half_angle, 0.0, 90.0, "deg"))
    t = np.radians(np.asarray(half_angle, dtype=float))
    return (np.cos(t) / math.cos(t0))[()], (np.sin(t) / math.sin(t0))[()]


def shear_angle(full_fiber_angle, initial_half_angle: float = 45.0):
    """Shear angle γ = 2θ0 − full fiber angle (deg), vectorised; 90° − angle at ±45°."""
    return (2.0 * initial_half_angle - np.asarray(full_fiber_angle, dtype=float))[()]


def zone_of_shear(shear_angle, central_shear_angle: float):
    """Bias-extension zone (1, 2, 3) of each crossing from its shear angle γ (deg).

    Ideal kinematics: γ_I = 0 (rigid clamp triangles), γ_II = γ_III / 2, γ_III at the
    centre. With r = γ / γ_III each crossing goes to the nearest of (0, ½, 1):

    * r < ¼       → 1 (zone I; negative r, i.e. shear the other way, included),
    * ¼ <= r < ¾  → 2 (zone II),
    * r >= ¾      → 3 (zone III; r > 1 included),
    * γ NaN       → 0 ("no crossing": plain shells carry no fiber angle).

    Args:
        shear_angle: γ per crossing (deg), scalar or array, e.g. :func:`shear_angle` of
            the full fiber angle field.
        central_shear_angle: γ_III (deg), e.g. the run's centre value; must be finite and
            > 0 (an undeformed specimen has no zones).

    Returns:
        Integer array shaped like ``shear_angle`` with values in {0, 1, 2, 3}.
    """
    g3 = positive("central_shear_angle", central_shear_angle, "deg")
    g = np.asarray(shear_angle, dtype=float)
    r = g / g3
    zone = np.where(r < 0.25, 1, np.where(r < 0.75, 2, 3))
    zone = np.where(np.isnan(g), 0, zone).astype(np.int64)
    return zone[()]


def pin_jointed_net_on_sphere(radius: float, spacing: float, n: int):
    """The pin-jointed net (Mack & Taylor's "fishnet") draped on a sphere.

    Two inextensible tows cross at the pole at 90° and follow great circles (the
    generators); every other crossing (i, j) is the point of the sphere at distance
    ``spacing`` (in, chord) from crossings (i−1, j) and (i, j−1), away from (i−1, j−1).
    The net is built over |i|, |j| ≤ n in all four quadrants, as far as it stays on the
    upper hemisphere.

    Returns ``(ij, P, shear)``: the integer crossing indices (m, 2), their positions
    (m, 3, centre of the sphere at the origin, pole at +z) and the shear angle there
    (deg, |90° − the angle between the tows| from central differences along both
    tows, NaN where a neighbour is missing). In the
    undeformed ±45° blank, crossing (i, j) sits at spacing · (i e₊ + j e₋) from the pole,
    e± the tow directions, so i = −j is the blank's x axis (the most sheared line) and
    j = 0 a generator (no shear). Units: in, degrees.
    """
    R, a = float(radius), float(spacing)
    if not 0 < a < R:
        raise ValueError("spacing must be in (0, radius)")
    pts: dict[tuple[int, int], np.ndarray] = {(0, 0): np.array([0.0, 0.0, R])}
    e = (np.array([1.0, 1.0, 0.0]) / np.sqrt(2), np.array([-1.0, 1.0, 0.0]) / np.sqrt(2))
    phi = 2 * np.arcsin(a / (2 * R))  # the angle a chord of length a subtends
    for k in range(1, n + 1):
        for sgn in (1, -1):
            ang = k * phi
            if ang > np.pi / 2:
                break
            for fam in (0, 1):
                p = R * (np.cos(ang) * np.array([0, 0, 1.0]) + np.sin(ang) * sgn * e[fam])
                pts[(sgn * k, 0) if fam == 0 else (0, sgn * k)] = p
    for si in (1, -1):
        for sj in (1, -1):
            for i in range(1, n + 1):
                for j in range(1, n + 1):
                    a1 = pts.get((si * (i - 1), sj * j))
                    a2 = pts.get((si * i, sj * (j - 1)))
                    a0 = pts.get((si * (i - 1), sj * (j - 1)))
                    if a1 is None or a2 is None or a0 is None:
                        continue
                    p = _third_node(a1, a2, a0, R, a)
                    if p is not None and p[2] > 0:
                        pts[(si * i, sj * j)] = p
    ij = np.array(sorted(pts), dtype=int)
    P = np.array([pts[tuple(k)] for k in ij])
    shear = np.full(len(ij), np.nan)
    for m, (i, j) in enumerate(ij):  # central differences along both tows
        nb = [pts.get(k) for k in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1))]
        if any(p is None for p in nb):
            continue
        d1, d2 = nb[0] - nb[1], nb[2] - nb[3]
        c = d1 @ d2 / (np.linalg.norm(d1) * np.linalg.norm(d2))
        shear[m] = abs(90.0 - np.degrees(np.arccos(np.clip(c, -1, 1))))
    return ij, P, shear


def _third_node(p1, p2, p0, R, a):
    """The point on the sphere |p| = R at distance a from p1 and p2, away from p0."""
    # |p|² = R², |p − p1|² = a², |p − p2|² = a²  →  p·p1 = p·p2 = R² − a²/2
    c = R * R - a * a / 2
    n = np.cross(p1, p2)
    nn = n @ n
    if nn < 1e-30:
        return None
    # p = α p1 + β p2 + γ n with p·p1 = p·p2 = c
    G = np.array([[p1 @ p1, p1 @ p2], [p1 @ p2, p2 @ p2]])
    al, be = np.linalg.solve(G, [c, c])
    q = al * p1 + be * p2
    g2 = (R * R - q @ q) / nn
    if g2 < 0:
        return None
    cands = [q + s * np.sqrt(g2) * n for s in (1, -1)]
    return max(cands, key=lambda p: np.linalg.norm(p - p0))


def diagonal_tow_drawin(
    penetration: float,
    punch_radius: float = 2.0,
    half_opening: float = 3.0,
    edge_radius: float = 0.1,
) -> float:
    """Draw-in (in) of the blank's corner at the end of an inextensible diagonal tow.

    The hemisphere drape's tows run along the blank's diagonals, and the tow through the
    pole lies in the diagonal's vertical plane (the diagonal mirror maps it onto itself).
    Taut and inextensible, it wraps the punch (radius R, its top ``penetration`` d above
    the plates' plane z = 0, where it touched the flat blank at the start), runs straight
    along the common tangent to the upper plate's rounded entry edge (radius ρ, centre
    (s_c + ρ, ρ) in the diagonal plane: s_c = √2 · ``half_opening`` is the opening's
    corner, where :class:`~dolfinx_preform.tools.HolderPlate`'s plan distance is
    Euclidean), wraps that edge and lies flat on the plates beyond. Its corner is drawn
    in by the path's excess over the flat length s_c + ρ:

        δ = (R + ρ) φ + √(|C₂ − C₁|² − (R + ρ)²) − (s_c + ρ),

    C₁ = (0, d − R), C₂ = (s_c + ρ, ρ), φ the tangent's slope (the angle both arcs
    turn through). Valid while the blank's corner stays on the plates (the drape's
    ``holder_margin`` > 0) and the plates press with a negligible clamp p / k. The
    simulated corner must come close: measured 0.724 in against this 0.727 in at 2.5 in
    (cell 1/2 in, friction 0.3, holder pressure 0.02 psi), 0.205 against 0.202 in at
    1.307 in on the thesis mesh. Units: in.
    """
    d = positive("penetration", penetration, "in")
    R = positive("punch_radius", punch_radius, "in")
    a = positive("half_opening", half_opening, "in")
    rho = positive("edge_radius", edge_radius, "in")
    sc = math.sqrt(2.0) * a
    c1 = np.array([0.0, d - R])
    c2 = np.array([sc + rho, rho])
    D = c2 - c1
    L = float(np.linalg.norm(D))
    if L <= R + rho:
        raise InputError(
            "penetration", f"{d:g} in: the punch reaches the plates' edge (half opening {a:g} in)"
        )
    # the tangent's unit normal n (pointing up): n · (C₂ − C₁) = R + ρ
    psi = math.atan2(D[1], D[0]) + math.acos((R + rho) / L)
    phi = math.acos(min(1.0, math.sin(psi)))  # angle between n and the vertical
    return (R + rho) * phi + math.sqrt(L * L - (R + rho) ** 2) - (sc + rho)
