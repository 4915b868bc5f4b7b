"""Initial jamming angle of a plain weave (McBride & Chen), and the box strains at it.

McBride & Chen's plain-weave geometry (thesis §2.3, BRIEF §3), with ``w0`` the tow width
and ``s0`` the tow spacing, θ the *full* angle between the two tow families (90° in the
undeformed ±45° fabric):

    β0   = π w0 / (2 arccos[sin²(π w0 / (4 s0))])
    θ_IJ = arcsin[(w0 / s0) ^ (β0 / (β0 + s0 − w0))]

The exponent adds a length (β0, in inch) to the lengths s0 − w0, so the formula is not
dimensionless: it holds with w0 and s0 **in inch**, as in the thesis. For w0 = 0.21 in,
s0 = 0.25 in: θ_IJ = 59.16° full, 29.58° half.

Box strains: the checkerboard shell with the tows as its diagonals is the thesis'
"rectangular box" (its Fig. 9). Scissoring to half angle θ (tow to load axis) from θ0
gives L/L0 = cos θ / cos θ0 along the load axis and W/W0 = sin θ / sin θ0 across it.
Both the logarithmic strains ln(L/L0), ln(W/W0) (the measure the transition medium's
thresholds are read in) and the engineering strains L/L0 − 1, W/W0 − 1 are reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..checks import in_open_interval, positive
from ..exceptions import InputError

__all__ = ["JammingAngle", "box_strains", "jamming_angle"]


@dataclass(frozen=True, slots=True)
class JammingAngle:
    """Result of :func:`jamming_angle` (angles in degrees, strains dimensionless)."""

    tow_width: float  # in
    tow_spacing: float  # in
    beta0: float  # in (McBride & Chen's β0 carries a length)
    full_angle: float  # deg, θ_IJ between the two tow families
    half_angle: float  # deg, between a tow and the load axis
    initial_half_angle: float  # deg, θ0
    log_strain_length: float  # ln(L/L0) at jamming
    log_strain_width: float  # ln(W/W0) at jamming
    eng_strain_length: float  # L/L0 - 1 at jamming
    eng_strain_width: float  # W/W0 - 1 at jamming


def box_strains(half_angle: float, initial_half_angle: float = 45.0) -> dict[str, float]:
    """Box strains of a shell scissored from half angle θ0 to θ (degrees).

    Returns ``log_length``, ``log_width`` (ln L/L0, ln W/W0) and ``eng_length``,
    ``eng_width`` (L/L0 − 1, W/W0 − 1).
    """
    t = math.radians(in_open_interval("half_angle", half_angle, 0.0, 90.0, "deg"))
    t0 = math.radians(in_open_interval("initial_half_angle", initial_half_angle, 0.0, 90.0, "deg"))
    lam_l = math.cos(t) / math.cos(t0)
    lam_w = math.sin(t) / math.sin(t0)
    return {
        "log_length": math.log(lam_l),
        "log_width": math.log(lam_w),
        "eng_length": lam_l - 1.0,
        "eng_width": lam_w - 1.0,
    }


def jamming_angle(
    tow_width: float, tow_spacing: float, initial_half_angle: float = 45.0
) -> JammingAngle:
    """McBride–Chen initial jamming angle for tow width w0 and spacing s0 (both in inch).

    Allowed: 0 < w0 <= s0 (a tow wider than its spacing overlaps its neighbour). At
    w0 = s0 the tows already touch and θ_IJ = 90°: the fabric is jammed from the start.
    """
    w0 = positive("tow_width", tow_width, "in")
    s0 = positive("tow_spacing", tow_spacing, "in")
    if w0 > s0:
        raise InputError(
            "tow_width",
            f"{w0:g} in is wider than the tow spacing {s0:g} in: must be in (0, {s0:g}] in",
        )
    beta0 = math.pi * w0 / (2.0 * math.acos(math.sin(math.pi * w0 / (4.0 * s0)) ** 2))
    full = math.degrees(math.asin((w0 / s0) ** (beta0 / (beta0 + s0 - w0))))
    half = full / 2.0
    strains = box_strains(half, initial_half_angle)
    return JammingAngle(
        tow_width=w0,
        tow_spacing=s0,
        beta0=beta0,
        full_angle=full,
        half_angle=half,
        initial_half_angle=float(initial_half_angle),
        log_strain_length=strains["log_length"],
        log_strain_width=strains["log_width"],
        eng_strain_length=strains["eng_length"],
        eng_strain_width=strains["eng_width"],
    )
