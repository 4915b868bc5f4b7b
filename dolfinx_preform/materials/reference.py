"""Material-point reference of the thesis' transition-medium law (LS-DYNA ``umat41``).

This module is a plain-Python (numpy only) transcription of the user subroutine listed in
Appendix A of the thesis ("Stamping Analysis of Textile Composite Preforms"), shell branch
only. It is the reference against which the DOLFINx implementation of the law is tested, so
it follows the Fortran line by line rather than being elegant.

Units: inch, lbf, s; moduli and stresses in psi (lbf/in²); strains dimensionless; angles in
degrees at the interfaces.

The law (BRIEF §3, thesis §2.5 and Appendix A), in the element's corotated local frame:

* the subroutine receives strain *increments* ``eps`` (Voigt order xx, yy, zz, xy, yz, zx,
  shears as engineering strains γ) and updates the stress hypoelastically,
  ``sig += C_stage : eps``;
* history: ``hisv(1) += eps(1)``, ``hisv(2) += eps(2)``, the accumulated local x and y
  strains (a signed sum: for a coaxial stretch it is the logarithmic strain);
* the stage is chosen from the *updated* ``hisv(2)`` (the transverse strain ``e_y``):
  stage 1 if ``e_y > -0.45``, stage 3 if ``e_y < -0.80``, else stage 2;
* normal part: isotropic plane-stress Hooke with the stage's E and ν (``sig(3) = 0``, the
  thickness increment ``eps(3)`` is solved for);
* shears xy, yz, zx: ``capa * G * γ`` with G = 60 psi for every stage.

Misprints of the printed listing, fixed here (and marked ``# listing:`` where they occur):
``q3 = 1./(q1+q2)`` in stage 1 uses an undefined ``q2`` (read ``g2``, as stages 2 and 3
do); the three pressure lines ``p = -davg*...`` of the shell branch lost their ``p``.
The brick and beam branches are not used by the model and are not transcribed.

The thesis does not model unloading. Note what the listing does on unloading: ``hisv(2)``
is a signed sum, so the stage follows the current transverse strain and drops back to a
softer stage when ``e_y`` comes back above a threshold; it is not latched.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import MutableSequence
from dataclasses import dataclass, fields

import numpy as np
import numpy.typing as npt

from ..exceptions import InputError

__all__ = [
    "STAGE1_POISSON_ASSUMED",
    "DriveRecords",
    "MaterialPoint",
    "MaterialState",
    "ParameterError",
    "TransitionMediumParameters",
    "box_log_strains",
    "closed_form_stress",
    "drive",
    "plane_stress_stiffness",
    "stage_of",
    "trilinear_uniaxial",
    "umat41_shell",
]

#: Stage-1 Poisson ratio ``cm(2)``. The thesis never gives its value: the listing reads it
#: from the material card (Appendix A: "cm(2)=poisson's ratio") and §2.5 states only the
#: moduli 10 / 20 / 190 psi and G = 60 psi. Assumed equal to stage 2's hard-coded 0.1, so that
#: reaching the initial jamming angle changes only the modulus, as §2.5 describes it.
STAGE1_POISSON_ASSUMED = 0.1

_PREFIX = "transition_medium"


class ParameterError(InputError):
    """A transition-medium parameter out of range; the message names field and range.

    ``field`` holds the parameter's name (e.g. ``"E2"``); the message is already the whole
    line (``transition_medium.E2 = -3 psi: must be > 0 and finite``). A bad input: the
    command line reports it in one line with exit code 2.
    """

    def __init__(self, field: str, message: str):
        self.field = field
        self.message = message
        Exception.__init__(self, message)


def _fail(field: str, value: object, unit: str, rule: str) -> ParameterError:
    shown = f"{value:g}" if isinstance(value, float) else repr(value)
    unit_text = f" {unit}" if unit else ""
    return ParameterError(field, f"{_PREFIX}.{field} = {shown}{unit_text}: {rule}")


def _real(field: str, value: object, unit: str) -> float:
    if isinstance(value, bool):
        raise _fail(field, value, unit, "must be a real number")
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise _fail(field, value, unit, "must be a real number") from None
    if math.isnan(x):
        raise _fail(field, x, unit, "must be a real number, not NaN")
    return x


def _check_positive(field: str, value: object, unit: str) -> float:
    x = _real(field, value, unit)
    if not (0.0 < x < math.inf):
        raise _fail(field, x, unit, "must be > 0 and finite")
    return x


def _check_poisson(field: str, value: object) -> float:
    x = _real(field, value, "")
    # The listing goes through the 3D Lamé constants, q1 = E ν / ((1 + ν)(1 - 2ν)): ν = 0.5
    # divides by zero even though plane stress alone would allow it.
    if not (-1.0 < x < 0.5):
        raise _fail(field, x, "", "must be in (-1, 0.5)")
    return x


@dataclass(frozen=True, slots=True)
class TransitionMediumParameters:
    """Parameters of the tri-linear transition-medium law (thesis §2.5, Appendix A).

    Units: psi for moduli, inch for the thickness; strains are accumulated local strain
    increments (log strains for a coaxial stretch).

    Defaults are the thesis' values: E = 10 / 20 / 190 psi (§2.5; stage 1 is ``cm(1)``,
    stages 2 and 3 are hard-coded in the listing), ν = 0.1 and 0.3 for stages 2 and 3
    (hard-coded in the listing), G = 60 psi (§2.5 and ``g = 60.0`` in the listing),
    thresholds -0.45 and -0.80 (the listing's comparisons of ``hisv(2)``). The stage-1 ν
    (``cm(2)``) is not given in the thesis; see :data:`STAGE1_POISSON_ASSUMED`.

    ``capa`` is what LS-DYNA passes to a user material as the "reduction factor for transverse
    shear": the shear correction factor ``SHRF`` of ``*SECTION_SHELL`` (1.0 when left
    blank, as we read the keyword manual, which suggests 5/6 for isotropic shells; not
    checked against the LS-DYNA version of the thesis). The thesis does not say what it used.
    LS-DYNA's own sample ``umat41`` scales only the transverse shears yz, zx by it; the
    thesis' listing applies ``gc = capa*g`` to the in-plane xy shear as well, and so does this
    reference. With the default 1.0 the two readings agree.

    Raises :class:`ParameterError` (a ``ValueError``) naming the field and the allowed range.
    """

    E1: float = 10.0  # psi, stage 1 (pre-jamming: inter-tow friction), cm(1)
    E2: float = 20.0  # psi, stage 2 (between initial and final jamming)
    E3: float = 190.0  # psi, stage 3 (post-jamming: sliding)
    nu1: float = STAGE1_POISSON_ASSUMED  # -, stage 1, cm(2): not given by the thesis
    nu2: float = 0.1  # -, stage 2
    nu3: float = 0.3  # -, stage 3
    G: float = 60.0  # psi, shear modulus on engineering shear strain, all stages
    eps_stage2: float = -0.45  # -, stage 2 once accumulated e_y <= this
    eps_stage3: float = -0.80  # -, stage 3 once accumulated e_y < this
    capa: float = 1.0  # -, LS-DYNA shear factor (SHRF), scales all three shears here
    thickness: float = 0.016  # in, shell thickness = tow thickness (Table 1)

    def __post_init__(self) -> None:
        checked: dict[str, float] = {}
        for name, unit in (("E1", "psi"), ("E2", "psi"), ("E3", "psi"), ("G", "psi")):
            checked[name] = _check_positive(name, getattr(self, name), unit)
        for name in ("nu1", "nu2", "nu3"):
            checked[name] = _check_poisson(name, getattr(self, name))
        e2 = _real("eps_stage2", self.eps_stage2, "")
        if not (-math.inf < e2 < 0.0):
            raise _fail("eps_stage2", e2, "", "must be in (-inf, 0)")
        e3 = _real("eps_stage3", self.eps_stage3, "")
        if not (-math.inf < e3 < e2):
            raise _fail("eps_stage3", e3, "", f"must be in (-inf, eps_stage2 = {e2:g})")
        checked["eps_stage2"], checked["eps_stage3"] = e2, e3
        capa = _real("capa", self.capa, "")
        if not (0.0 < capa <= 1.0):
            raise _fail("capa", capa, "", "must be in (0, 1] (a reduction factor)")
        checked["capa"] = capa
        checked["thickness"] = _check_positive("thickness", self.thickness, "in")
        for name, value in checked.items():
            object.__setattr__(self, name, value)  # frozen: store the checked floats

    @classmethod
    def from_jamming_angles(
        cls,
        half_angle_stage2_deg: float,
        half_angle_stage3_deg: float,
        initial_half_angle_deg: float = 45.0,
        **others: float,
    ) -> TransitionMediumParameters:
        """Parameters whose thresholds are the log box strains at the given half fiber angles.

        The shell is the box of the checkerboard cell with the tows as diagonals (BRIEF §2):
        scissoring at half fiber angle θ (between a tow and the local x axis) gives
        ``W / W0 = sin θ / sin θ0``, so the accumulated transverse (log) strain at θ is
        ``e_y(θ) = ln(sin θ / sin θ0)``. Stage 2 starts at the initial jamming half angle
        ``half_angle_stage2_deg``, stage 3 at the final one ``half_angle_stage3_deg``.
        With θ0 = 45°, the thesis' -0.45 and -0.80 are 26.8° and 18.5°.

        ``others`` are passed on to the constructor (moduli, ν, G, capa, thickness).
        Angles in degrees; they must satisfy 0 < stage3 < stage2 < initial <= 90.
        """
        t0 = _real("initial_half_angle_deg", initial_half_angle_deg, "deg")
        if not (0.0 < t0 <= 90.0):
            raise _fail("initial_half_angle_deg", t0, "deg", "must be in (0, 90]")
        t2 = _real("half_angle_stage2_deg", half_angle_stage2_deg, "deg")
        if not (0.0 < t2 < t0):
            raise _fail(
                "half_angle_stage2_deg",
                t2,
                "deg",
                f"must be in (0, initial_half_angle_deg = {t0:g})",
            )
        t3 = _real("half_angle_stage3_deg", half_angle_stage3_deg, "deg")
        if not (0.0 < t3 < t2):
            raise _fail(
                "half_angle_stage3_deg",
                t3,
                "deg",
                f"must be in (0, half_angle_stage2_deg = {t2:g})",
            )
        _, e2 = box_log_strains(t2, t0)
        _, e3 = box_log_strains(t3, t0)
        return cls(eps_stage2=float(e2), eps_stage3=float(e3), **others)

    def jamming_half_angles(self, initial_half_angle_deg: float = 45.0) -> tuple[float, float]:
        """Inverse of :meth:`from_jamming_angles`: (stage-2, stage-3) half angles in degrees.

        ``θ = arcsin(sin θ0 · exp(e_y))`` for each threshold ``e_y`` (< 0, so the argument
        stays below 1).
        """
        t0 = _real("initial_half_angle_deg", initial_half_angle_deg, "deg")
        if not (0.0 < t0 <= 90.0):
            raise _fail("initial_half_angle_deg", t0, "deg", "must be in (0, 90]")
        s0 = math.sin(math.radians(t0))
        return (
            math.degrees(math.asin(s0 * math.exp(self.eps_stage2))),
            math.degrees(math.asin(s0 * math.exp(self.eps_stage3))),
        )

    def moduli(self, stage: int) -> tuple[float, float]:
        """(E in psi, ν) of a stage 1, 2 or 3."""
        if stage == 1:
            return self.E1, self.nu1
        if stage == 2:
            return self.E2, self.nu2
        if stage == 3:
            return self.E3, self.nu3
        raise ValueError(f"stage = {stage!r}: must be 1, 2 or 3")

    def stiffness(self, stage: int) -> npt.NDArray[np.float64]:
        """In-plane 3x3 stiffness (psi) of a stage, Voigt [xx, yy, xy (engineering γ)]."""
        E, nu = self.moduli(stage)
        return plane_stress_stiffness(E, nu, self.G, self.capa)

    def as_dict(self) -> dict[str, float]:
        """Field name -> value."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def box_log_strains(
    half_angle_deg: npt.ArrayLike, initial_half_angle_deg: float = 45.0
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Log strains (e_x, e_y) of the tow-diagonal box at half fiber angle θ (degrees).

    ``L / L0 = cos θ / cos θ0`` and ``W / W0 = sin θ / sin θ0`` (BRIEF §2), so
    ``e_x = ln(cos θ / cos θ0)`` and ``e_y = ln(sin θ / sin θ0)``. Pure scissoring of a
    pin-jointed net: no sliding. Vectorised over ``half_angle_deg``.
    """
    t = np.radians(np.asarray(half_angle_deg, dtype=float))
    t0 = math.radians(initial_half_angle_deg)
    return np.log(np.cos(t) / math.cos(t0)), np.log(np.sin(t) / math.sin(t0))


def stage_of(
    accumulated_transverse_strain: npt.ArrayLike,
    params: TransitionMediumParameters | None = None,
) -> int | npt.NDArray[np.int_]:
    """Stage (1, 2 or 3) for an accumulated transverse strain ``e_y = hisv(2)``.

    Exactly the subroutine's comparisons: ``if (hisv(2).gt.-0.45)`` -> 1; else
    ``if (hisv(2).lt.-0.80)`` -> 3; else 2. So ``e_y = -0.45`` and ``e_y = -0.80`` are both
    stage 2 (and, as in Fortran, NaN falls through both tests to stage 2). A scalar gives an
    ``int``, an array an integer array of the same shape.
    """
    p = TransitionMediumParameters() if params is None else params
    e = np.asarray(accumulated_transverse_strain, dtype=float)
    stage = np.where(e > p.eps_stage2, 1, np.where(e < p.eps_stage3, 3, 2))
    if stage.ndim == 0:
        return int(stage)
    return stage


def plane_stress_stiffness(
    E: float, nu: float, G: float, capa: float = 1.0
) -> npt.NDArray[np.float64]:
    """In-plane stiffness (psi) implied by the subroutine's shell update, Voigt [xx, yy, xy].

    ``E``, ``G`` in psi; the xy strain is the engineering shear γ. Derivation from the
    listing (strain increments e1, e2; λ, μ the Lamé constants of E, ν)::

        g2 = E/(1+ν) = 2μ,    q1 = Eν/((1+ν)(1-2ν)) = λ,    q3 = 1/(q1+g2)
        e3 = -q1 (e1+e2) q3 = -λ/(λ+2μ) (e1+e2) = -ν/(1-ν) (e1+e2)        (σ_zz = 0)
        davg = -(e1+e2+e3)/3,   p = -davg E/(1-2ν) = K tr,   K = E/(3(1-2ν)) = λ + 2μ/3
        Δσ1 = p + g2 (e1 + davg) = λ tr + 2μ e1,   tr = e1+e2+e3 = 2μ/(λ+2μ) (e1+e2)
            = (2μ + λ*) e1 + λ* e2,   λ* = 2μλ/(λ+2μ)

    and with λ, μ in terms of E, ν: ``λ* = Eν/(1-ν²)`` and ``2μ + λ* = E/(1-ν²)``, so the
    normal block is classical plane-stress Hooke ``E/(1-ν²) [[1, ν], [ν, 1]]``. The shear
    entry is ``gc = capa·G`` (``sig(4) += gc*eps(4)``), independent of E and ν: the thesis
    notes that "the relationship between E, G and ν for isotropic materials is not
    necessarily satisfied".

    The matrix is computed here through the listing's own intermediate quantities (g2, q1,
    q3); the tests check it against the classical form.
    """
    E = _check_positive("E", E, "psi")
    nu = _check_poisson("nu", nu)
    G = _check_positive("G", G, "psi")
    capa = _real("capa", capa, "")
    if not (0.0 < capa <= 1.0):
        raise _fail("capa", capa, "", "must be in (0, 1] (a reduction factor)")
    g2 = E / (1.0 + nu)
    q1 = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    q3 = 1.0 / (q1 + g2)
    lam_star = q1 * g2 * q3
    return np.array(
        [
            [g2 + lam_star, lam_star, 0.0],
            [lam_star, g2 + lam_star, 0.0],
            [0.0, 0.0, capa * G],
        ]
    )


def umat41_shell(
    sig: MutableSequence[float],
    hisv: MutableSequence[float],
    eps: MutableSequence[float],
    params: TransitionMediumParameters,
) -> int:
    """One call of the listing's ``etype.eq.'shell'`` branch, updating its arguments in place.

    ``sig`` (6, psi), ``hisv`` (2,) and ``eps`` (6, strain increments; xy, yz, zx as
    engineering γ) are in LS-DYNA's local Voigt order xx, yy, zz, xy, yz, zx; ``eps[2]`` is
    overwritten with the thickness increment, as the Fortran does. Python lists are fastest;
    numpy arrays work too. Returns the stage (1, 2, 3) of the branch taken, an addition for
    the tests; the Fortran returns nothing.

    The card values are ``cm(1) = params.E1`` and ``cm(2) = params.nu1``; ``params`` also
    supplies the values the listing hard-codes (stage 2 and 3 E and ν, g = 60, -0.45, -0.80)
    and ``capa``. Indices are the Fortran ones minus one.
    """
    cm1 = params.E1
    cm2 = params.nu1
    capa = params.capa
    # compute shear modulus, g
    g2 = cm1 / (1.0 + cm2)
    g = params.G  # listing: g = 60.0
    # elseif (etype.eq.'shell') then
    hisv[0] = hisv[0] + eps[0]
    hisv[1] = hisv[1] + eps[1]
    if hisv[1] > params.eps_stage2:  # listing: if (hisv(2).gt.-0.45) then
        gc = capa * g
        q1 = cm1 * cm2 / ((1.0 + cm2) * (1.0 - 2.0 * cm2))
        q3 = 1.0 / (q1 + g2)  # listing: q3 = 1./(q1+q2); q2 is undefined, read g2
        eps[2] = -q1 * (eps[0] + eps[1]) * q3
        davg = (-eps[0] - eps[1] - eps[2]) / 3.0
        p = -davg * cm1 / (1.0 - 2.0 * cm2)  # listing: "=-davg*cm(1)/..." lost its "p"
        sig[0] = sig[0] + p + g2 * (eps[0] + davg)
        sig[1] = sig[1] + p + g2 * (eps[1] + davg)
        sig[2] = 0.0
        sig[3] = sig[3] + gc * eps[3]
        sig[4] = sig[4] + gc * eps[4]
        sig[5] = sig[5] + gc * eps[5]
        return 1
    if hisv[1] < params.eps_stage3:  # listing: if (hisv(2).lt.-0.80) then
        e = params.E3  # listing: e = 190.0
        enu = params.nu3  # listing: enu = 0.3
        g2 = e / (1.0 + enu)
        gc = capa * g
        q1 = e * enu / ((1.0 + enu) * (1.0 - 2.0 * enu))
        q3 = 1.0 / (q1 + g2)
        eps[2] = -q1 * (eps[0] + eps[1]) * q3
        davg = (-eps[0] - eps[1] - eps[2]) / 3.0
        p = -davg * e / (1.0 - 2.0 * enu)  # listing: "=-davg*e/..." lost its "p"
        sig[0] = sig[0] + p + g2 * (eps[0] + davg)
        sig[1] = sig[1] + p + g2 * (eps[1] + davg)
        sig[2] = 0.0
        sig[3] = sig[3] + gc * eps[3]
        sig[4] = sig[4] + gc * eps[4]
        sig[5] = sig[5] + gc * eps[5]
        return 3
    e = params.E2  # listing: e = 20.0
    enu = params.nu2  # listing: enu = 0.1
    g2 = e / (1.0 + enu)
    gc = capa * g
    q1 = e * enu / ((1.0 + enu) * (1.0 - 2.0 * enu))
    q3 = 1.0 / (q1 + g2)
    eps[2] = -q1 * (eps[0] + eps[1]) * q3
    davg = (-eps[0] - eps[1] - eps[2]) / 3.0
    p = -davg * e / (1.0 - 2.0 * enu)  # listing: "=-davg*e/..." lost its "p"
    sig[0] = sig[0] + p + g2 * (eps[0] + davg)
    sig[1] = sig[1] + p + g2 * (eps[1] + davg)
    sig[2] = 0.0
    sig[3] = sig[3] + gc * eps[3]
    sig[4] = sig[4] + gc * eps[4]
    sig[5] = sig[5] + gc * eps[5]
    return 2


def _as_increment6(deps: npt.ArrayLike) -> list[float]:
    """A (3,) [xx, yy, xy] or (6,) [xx, yy, zz, xy, yz, zx] increment as a list of 6."""
    d = np.asarray(deps, dtype=float)
    if d.shape == (3,):
        return [float(d[0]), float(d[1]), 0.0, float(d[2]), 0.0, 0.0]
    if d.shape == (6,):
        return [float(x) for x in d]
    raise ValueError(f"strain increment has shape {d.shape}: must be (3,) or (6,)")


def _readonly(a: npt.ArrayLike) -> npt.NDArray[np.float64]:
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, slots=True)
class MaterialState:
    """State of a material point (read-only arrays).

    ``stress`` (6,) psi in local Voigt order xx, yy, zz, xy, yz, zx (``stress[2]`` is 0 after
    any update); ``hisv`` (2,) the accumulated local x and y strains; ``stage`` the stage of
    the last update (for a fresh point, the stage of its ``hisv[1]``); ``thickness_strain``
    the sum of the thickness increments ``eps(3)`` (log strain: t = t0 exp of it).
    """

    stress: npt.NDArray[np.float64]
    hisv: npt.NDArray[np.float64]
    stage: int
    thickness_strain: float = 0.0

    @property
    def in_plane_stress(self) -> npt.NDArray[np.float64]:
        """[σ_xx, σ_yy, τ_xy] in psi."""
        return self.stress[[0, 1, 3]]


class MaterialPoint:
    """One integration point of the transition medium, driven by local strain increments.

    ``update(deps)`` is one call of the subroutine (history first, stage from the updated
    ``hisv(2)``, then the stress) and commits it, as LS-DYNA does. For Newton-type use,
    ``trial(deps)`` returns the state that increment would give without changing the point,
    and ``commit(state)`` (or ``commit()`` for the latest trial) makes it current.

    Increments are (3,) [xx, yy, xy] or (6,) [xx, yy, zz, xy, yz, zx], shears as
    engineering strains; a given zz increment is ignored (the subroutine overwrites it).
    Stresses in psi.
    """

    def __init__(
        self,
        params: TransitionMediumParameters | None = None,
        stress: npt.ArrayLike | None = None,
        hisv: npt.ArrayLike | None = None,
    ):
        self.params = TransitionMediumParameters() if params is None else params
        sig = np.zeros(6) if stress is None else np.asarray(stress, dtype=float)
        if sig.shape == (3,):
            sig = np.array([sig[0], sig[1], 0.0, sig[2], 0.0, 0.0])
        if sig.shape != (6,):
            raise ValueError(f"stress has shape {sig.shape}: must be (3,) or (6,)")
        h = np.zeros(2) if hisv is None else np.asarray(hisv, dtype=float)
        if h.shape != (2,):
            raise ValueError(f"hisv has shape {h.shape}: must be (2,)")
        self._state = MaterialState(
            stress=_readonly(sig),
            hisv=_readonly(h),
            stage=int(stage_of(h[1], self.params)),
        )
        self._pending: MaterialState | None = None

    @property
    def state(self) -> MaterialState:
        """The committed state."""
        return self._state

    @property
    def stress(self) -> npt.NDArray[np.float64]:
        """Committed stress (6,), psi."""
        return self._state.stress

    @property
    def in_plane_stress(self) -> npt.NDArray[np.float64]:
        """Committed [σ_xx, σ_yy, τ_xy], psi."""
        return self._state.in_plane_stress

    @property
    def hisv(self) -> npt.NDArray[np.float64]:
        """Committed history variables (2,)."""
        return self._state.hisv

    @property
    def stage(self) -> int:
        """Stage of the committed state."""
        return self._state.stage

    def trial(self, deps: npt.ArrayLike) -> MaterialState:
        """State after the increment ``deps`` from the committed state; nothing is changed."""
        sig = self._state.stress.tolist()
        hisv = self._state.hisv.tolist()
        eps = _as_increment6(deps)
        stage = umat41_shell(sig, hisv, eps, self.params)
        state = MaterialState(
            stress=_readonly(sig),
            hisv=_readonly(hisv),
            stage=stage,
            thickness_strain=self._state.thickness_strain + eps[2],
        )
        self._pending = state
        return state

    def commit(self, state: MaterialState | None = None) -> MaterialState:
        """Make ``state`` (default: the latest trial) the committed state and return it."""
        if state is None:
            if self._pending is None:
                raise RuntimeError("MaterialPoint.commit(): no trial state to commit")
            state = self._pending
        self._state = state
        self._pending = None
        return state

    def update(self, deps: npt.ArrayLike) -> MaterialState:
        """One call of the subroutine: apply ``deps`` and commit; returns the new state."""
        return self.commit(self.trial(deps))


@dataclass(frozen=True, slots=True)
class DriveRecords:
    """Per-row results of :func:`drive`, row k being the state at the end of path row k.

    ``strain`` (N, 3) total in-plane strain [e_xx, e_yy, γ_xy] reached; ``stress`` (N, 6)
    psi, local Voigt xx, yy, zz, xy, yz, zx; ``hisv`` (N, 2); ``stage`` (N,) int;
    ``thickness_strain`` (N,) accumulated ``eps(3)``; ``substeps`` (N,) int, how many
    sub-increments row k was split into.
    """

    strain: npt.NDArray[np.float64]
    stress: npt.NDArray[np.float64]
    hisv: npt.NDArray[np.float64]
    stage: npt.NDArray[np.int_]
    thickness_strain: npt.NDArray[np.float64]
    substeps: npt.NDArray[np.int_]

    @property
    def in_plane_stress(self) -> npt.NDArray[np.float64]:
        """(N, 3) [σ_xx, σ_yy, τ_xy] in psi."""
        return self.stress[:, [0, 1, 3]]


def drive(
    strain_path: npt.ArrayLike,
    params: TransitionMediumParameters | None = None,
    *,
    increments: bool = False,
    substeps: int = 1,
    max_increment: float | None = None,
) -> DriveRecords:
    """Feed a local strain path through a fresh :class:`MaterialPoint`.

    ``strain_path`` is (N, 3) [e_xx, e_yy, γ_xy] or (N, 6) [xx, yy, zz, xy, yz, zx] (zz is
    ignored); rows are total strains reached from a virgin point at zero strain, or, with
    ``increments=True``, the increments themselves. Row k's increment is split into
    ``max(substeps, ceil(max|Δ_k| / max_increment))`` equal sub-increments, each one call of
    the subroutine. Returns :class:`DriveRecords`, one row per path row.

    The stage switch happens at the first sub-increment whose *end* crosses a threshold (the
    subroutine picks the stage from the updated history), so with finite increments the
    result lags the small-increment limit :func:`closed_form_stress` by at most one
    sub-increment per threshold crossing.
    """
    path = np.asarray(strain_path, dtype=float)
    if path.ndim != 2 or path.shape[1] not in (3, 6):
        raise ValueError(f"strain_path has shape {path.shape}: must be (N, 3) or (N, 6)")
    if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
        raise ValueError(f"substeps = {substeps!r}: must be an integer >= 1")
    if max_increment is not None and not (0.0 < max_increment < math.inf):
        raise ValueError(f"max_increment = {max_increment!r}: must be > 0")
    if path.shape[1] == 3:
        full = np.zeros((path.shape[0], 6))
        full[:, [0, 1, 3]] = path
    else:
        full = path.copy()
        full[:, 2] = 0.0
    if increments:
        deltas = full
    else:
        deltas = np.diff(full, axis=0, prepend=np.zeros((1, 6)))
    n = path.shape[0]
    point = MaterialPoint(params)
    out_stress = np.empty((n, 6))
    out_hisv = np.empty((n, 2))
    out_stage = np.empty(n, dtype=int)
    out_ezz = np.empty(n)
    out_sub = np.empty(n, dtype=int)
    for k in range(n):
        m = int(substeps)
        if max_increment is not None:
            m = max(m, math.ceil(float(np.max(np.abs(deltas[k]))) / max_increment))
        sub = deltas[k] / m
        for _ in range(m):
            point.update(sub)
        out_stress[k] = point.stress
        out_hisv[k] = point.hisv
        out_stage[k] = point.stage
        out_ezz[k] = point.state.thickness_strain
        out_sub[k] = m
    return DriveRecords(
        strain=np.cumsum(deltas, axis=0)[:, [0, 1, 3]],
        stress=out_stress,
        hisv=out_hisv,
        stage=out_stage,
        thickness_strain=out_ezz,
        substeps=out_sub,
    )


def closed_form_stress(
    strain_path: npt.ArrayLike, params: TransitionMediumParameters | None = None
) -> npt.NDArray[np.float64]:
    """Small-increment limit of :func:`drive` for a piecewise-linear in-plane strain path.

    ``strain_path`` (N, 3) lists total strains [e_xx, e_yy, γ_xy] (the path's vertices),
    starting from a virgin point at zero strain and joined by straight segments. Returns
    (N, 3) [σ_xx, σ_yy, τ_xy] in psi at the vertices.

    Written independently of the incremental code: the stiffness is constant within a
    stage and the stage is a function of the accumulated transverse strain e_y alone, so each
    segment is cut where e_y crosses a threshold and ``σ = Σ_pieces C_stage(piece) Δε_piece``,
    summed over the pieces of the path. The stage of a piece is read at its midpoint, where
    the subroutine's strict and non-strict comparisons agree. Exact for any such path,
    monotone or not (unloading back over a threshold returns to the softer stage).
    """
    p = TransitionMediumParameters() if params is None else params
    path = np.asarray(strain_path, dtype=float)
    if path.ndim != 2 or path.shape[1] != 3:
        raise ValueError(f"strain_path has shape {path.shape}: must be (N, 3)")
    C = {s: p.stiffness(s) for s in (1, 2, 3)}

    def stage_at(e_y: float) -> int:
        if e_y < p.eps_stage3:
            return 3
        if e_y < p.eps_stage2:
            return 2
        return 1

    out = np.empty_like(path)
    sigma = np.zeros(3)
    start = np.zeros(3)
    for k, end in enumerate(path):
        d = end - start
        cuts = [0.0, 1.0]
        if d[1] != 0.0:
            for threshold in (p.eps_stage2, p.eps_stage3):
                t = (threshold - start[1]) / d[1]
                if 0.0 < t < 1.0:
                    cuts.append(t)
        cuts.sort()
        for a, b in itertools.pairwise(cuts):
            mid = start[1] + 0.5 * (a + b) * d[1]
            sigma = sigma + C[stage_at(mid)] @ ((b - a) * d)
        out[k] = sigma
        start = end
    return out


def trilinear_uniaxial(
    e_y: npt.ArrayLike, params: TransitionMediumParameters | None = None
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The tri-linear curve of thesis Fig. 23: uniaxial stress in y, monotone from zero.

    With σ_xx = τ_xy = 0 the slope dσ_yy/de_y of stage s is E_s and the free lateral strain
    follows de_x = -ν_s de_y. With the lengths of e_y spent in each stage (all ≤ 0 for
    compression, stage 1 takes all of a tension)::

        l1 = max(e_y, e2),   l2 = clip(e_y, e3, e2) - e2,   l3 = min(e_y, e3) - e3

    (e2, e3 the stage-2 and stage-3 thresholds)::

        σ_yy = E1 l1 + E2 l2 + E3 l3,     e_x = -(ν1 l1 + ν2 l2 + ν3 l3)

    Returns ``(sigma_yy in psi, e_x)``, vectorised over ``e_y``. It is the small-increment
    limit; the path [e_x(e_y), e_y, 0] fed to :func:`drive` reproduces it.
    """
    p = TransitionMediumParameters() if params is None else params
    e = np.asarray(e_y, dtype=float)
    l1 = np.maximum(e, p.eps_stage2)
    l2 = np.clip(e, p.eps_stage3, p.eps_stage2) - p.eps_stage2
    l3 = np.minimum(e, p.eps_stage3) - p.eps_stage3
    sigma_yy = p.E1 * l1 + p.E2 * l2 + p.E3 * l3
    e_x = -(p.nu1 * l1 + p.nu2 * l2 + p.nu3 * l3)
    return sigma_yy, e_x
