"""Case files: the schema of a run, its validation, ``--set`` overrides and TOML output.

A case is a TOML document with one table per section (``[mesh]``, ``[tows]``, ``[medium]``,
``[loading]``, ``[solver]``, ``[output]``, ``[model]``, ``[explicit]``) and a top-level
``case`` name. The schema is a set of frozen pydantic models that forbid unknown keys; the
defaults are the thesis' bias-extension test (BRIEF §3-4). Units: inch, lbf, s, psi;
angles in degrees.

Every validation failure becomes *one* :class:`~dolfinx_preform.exceptions.InputError`
whose ``field`` is the dotted path of the bad value (``loading.max_elongation``,
``loading.output_levels[2]``, ``mesh.cel`` for an unknown key) and whose message states the
value and the allowed range in one line, e.g.::

    loading.max_elongation: 1.5 must be in (0, 1] (fraction of the specimen length)
    mesh.cel: unknown key; allowed keys: cell, fiber_angle, length, width

That holds for a case read by :func:`load_case` and for a model built directly
(``LoadingConfig(max_elongation=1.5)``). Numbers are checked strictly: a TOML string
``"0.3"`` or a boolean is not a number, ``30.0`` is not an integer; an integer is a valid
real number. NaN and infinities are refused everywhere.

Resolution order of :func:`load_case`: the model defaults, then the TOML file, then each
``--set key=value`` in order; the result is validated once at the end.
"""

from __future__ import annotations

import contextvars
import itertools
import math
import os
import re
import tomllib
from collections.abc import Mapping, Sequence
from fractions import Fraction
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, get_args, get_origin

import annotated_types
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from .exceptions import InputError
from .geometry.checkerboard import CheckerboardSpec
from .materials.reference import ParameterError, TransitionMediumParameters, box_log_strains

__all__ = [
    "CASES",
    "BiasExtensionCase",
    "ExplicitConfig",
    "LoadingConfig",
    "MediumConfig",
    "MeshConfig",
    "OutputConfig",
    "SolverConfig",
    "TowConfig",
    "case_to_dict",
    "case_to_toml",
    "load_case",
    "parse_set",
    "read_toml",
]


# --- error rendering -------------------------------------------------------------------


#: Attribute of an InputError raised by a model built directly: its path inside that model.
#: A section nested in a case is validated by the section's own ``__init__`` (pydantic calls
#: an overridden ``__init__`` for nested models), so the case's renderer meets that error
#: and joins its own location with these parts rather than with the section's name.
_PARTS = "_config_parts"


def _dotted(parts: Sequence) -> str:
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += f".{p}" if out else str(p)
    return out


def _show(value: object) -> str:
    """A value as the user wrote it (TOML spelling where there is one), on one line."""
    try:
        return _toml_value(value)
    except TypeError:
        return repr(value)


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


def _bounds(annotation: object, metadata: Sequence) -> str:
    """The range text ("> 0", "in (0, 1]", ">= 1") of a field's pydantic constraints."""
    lo = hi = None
    lo_open = hi_open = True
    items = list(metadata)
    if get_origin(annotation) is Annotated:
        items += [m for m in annotation.__metadata__]
    for m in list(items):
        items += list(getattr(m, "metadata", []) or [])
    for m in items:
        if isinstance(m, annotated_types.Gt):
            lo, lo_open = m.gt, True
        elif isinstance(m, annotated_types.Ge):
            lo, lo_open = m.ge, False
        elif isinstance(m, annotated_types.Lt):
            hi, hi_open = m.lt, True
        elif isinstance(m, annotated_types.Le):
            hi, hi_open = m.le, False
    if lo is not None and hi is not None:
        return f"in {'(' if lo_open else '['}{_num(lo)}, {_num(hi)}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {_num(lo)}"
    if hi is not None:
        return f"{'<' if hi_open else '<='} {_num(hi)}"
    return ""


def _item_annotation(annotation: object) -> object:
    """The annotation of the items of a tuple field, or of the non-None arm of an Optional."""
    for arg in get_args(annotation):
        if arg is not type(None) and arg is not Ellipsis:
            return arg
    return annotation


def _walk(cls: type[BaseModel], loc: Sequence) -> tuple[type[BaseModel] | None, Any, bool]:
    """(model holding the last named key, its FieldInfo or None, whether loc ends in an item)."""
    model: type[BaseModel] | None = cls
    info = None
    item = False
    for part in loc:
        if model is not None and isinstance(part, str):
            if part not in model.model_fields:
                return model, None, False
            info = model.model_fields[part]
            ann = info.annotation
            if isinstance(ann, type) and issubclass(ann, BaseModel):
                model = ann
                info = None
            else:
                model = None
        else:
            item = True
    return model, info, item


def _allowed(model: type[BaseModel]) -> str:
    return ", ".join(sorted(model.model_fields))


_TYPE_WORDS = {
    "float_type": ("is not a number", "a finite real number"),
    "float_parsing": ("is not a number", "a finite real number"),
    "int_type": ("is not an integer", "an integer"),
    "int_from_float": ("is not an integer", "an integer"),
    "int_parsing": ("is not an integer", "an integer"),
    "bool_type": ("is not a boolean", "true or false"),
    "bool_parsing": ("is not a boolean", "true or false"),
    "string_type": ("is not a string", "a string"),
    "tuple_type": ("is not a list", "a list of numbers"),
    "list_type": ("is not a list", "a list of numbers"),
    "dict_type": ("is not a table", "a table"),
}
_RANGE_TYPES = {"greater_than", "greater_than_equal", "less_than", "less_than_equal"}


def _render(cls: type[BaseModel], error: Mapping[str, Any]) -> tuple[str, str, tuple]:
    """(dotted field, one-line message, loc parts) of one pydantic error of model ``cls``."""
    loc = tuple(error.get("loc", ()))
    kind = error.get("type", "")
    value = error.get("input")
    exc = (error.get("ctx") or {}).get("error")
    if isinstance(exc, InputError):
        parts = loc + tuple(getattr(exc, _PARTS, (exc.field,)))
        parts = tuple(p for p in parts if p != "")
        return _dotted(parts), exc.message, parts
    if kind == "extra_forbidden":
        holder, _, _ = _walk(cls, loc[:-1])
        keys = _allowed(holder) if holder is not None else ""
        return _dotted(loc), f"unknown key; allowed keys: {keys}", loc
    holder, info, item = _walk(cls, loc)
    if kind in ("model_type", "model_attributes_type", "dataclass_type") and holder is not None:
        return (
            _dotted(loc),
            f"{_show(value)} is not a table: must be a table with keys {_allowed(holder)}",
            loc,
        )
    note, rule = "", ""
    if info is not None:
        note = info.description or ""
        ann = _item_annotation(info.annotation) if item else info.annotation
        rule = _bounds(ann, [] if item else info.metadata)
        if not item and not rule and get_origin(info.annotation) is not None:
            rule = _bounds(_item_annotation(info.annotation), [])
    tail = f" ({note})" if note else ""
    shown = _show(value)
    if kind in _TYPE_WORDS:
        what, must = _TYPE_WORDS[kind]
        rule_text = f" {rule}" if rule and kind.startswith(("float", "int")) else ""
        return _dotted(loc), f"{shown} {what}: must be {must}{rule_text}{tail}", loc
    if kind == "finite_number":
        rule_text = f" {rule}" if rule else ""
        return _dotted(loc), f"{shown} must be a finite real number{rule_text}{tail}", loc
    if kind in _RANGE_TYPES:
        return _dotted(loc), f"{shown} must be {rule}{tail}", loc
    if kind == "literal_error":
        expected = (error.get("ctx") or {}).get("expected", "")
        return _dotted(loc), f"{shown} is not allowed: must be {expected}{tail}", loc
    if kind == "missing":
        return _dotted(loc), f"missing: required{tail}", loc
    return _dotted(loc), f"{shown}: {error.get('msg', kind)}{tail}", loc


def _input_error(cls: type[_Model], e: ValidationError) -> InputError:
    """The first error of ``e`` as one InputError; a section prefixes its name."""
    _, message, parts = _render(cls, e.errors(include_url=False)[0])
    error = InputError(_dotted((cls._section, *parts) if cls._section else parts), message)
    setattr(error, _PARTS, parts)
    return error


# --- the schema ------------------------------------------------------------------------


class _Model(BaseModel):
    """Frozen, no unknown keys, no NaN/inf; a validation failure is one InputError."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    #: Name of the section in a case ("" for a whole case): prefixes the dotted paths of
    #: the errors of a model built directly.
    _section: ClassVar[str] = ""

    def __init__(self, /, **data: Any) -> None:
        __tracebackhide__ = True
        try:
            super().__init__(**data)
        except ValidationError as e:
            raise _input_error(type(self), e) from None

    @classmethod
    def model_validate(cls, obj: Any, **kwargs: Any):
        """pydantic's ``model_validate``, raising one InputError."""
        __tracebackhide__ = True
        try:
            return super().model_validate(obj, **kwargs)
        except ValidationError as e:
            raise _input_error(cls, e) from None

    def _unused(self) -> set[str]:
        """Fields whose value plays no part (left out of the TOML and dict forms)."""
        return set()


def _real(default: float, description: str, **bounds: float) -> Any:
    """A strictly typed real field (an int is accepted and stored as a float)."""
    return Field(default, strict=True, description=description, **bounds)


def _integer(default: int, description: str, **bounds: int) -> Any:
    return Field(default, strict=True, description=description, **bounds)


def _flag(default: bool, description: str) -> Any:
    return Field(default, strict=True, description=description)


class MeshConfig(_Model):
    """The checkerboard specimen (BRIEF §2, §4): 16 × 8 in, cell 1/6 in, ±45°.

    The cell must divide the length and ``cell · tan(fiber_angle)`` must divide the width
    (checked by :class:`~dolfinx_preform.geometry.CheckerboardSpec`, reported as
    ``mesh.cell``).
    """

    _section: ClassVar[str] = "mesh"

    length: float = _real(16.0, "specimen length L along the load axis, in", gt=0)
    width: float = _real(8.0, "specimen width W across the load axis, in", gt=0)
    cell: float = _real(1 / 6, "cell length hx along the load axis, in", gt=0)
    fiber_angle: float = _real(
        45.0, "initial half fiber angle between a tow and the load axis, deg", gt=0, lt=90
    )

    @model_validator(mode="after")
    def _divides(self) -> MeshConfig:
        self.spec()  # raises InputError("cell", ...): the renderer prefixes "mesh."
        return self

    def spec(self) -> CheckerboardSpec:
        """The checkerboard parameters (nx, ny, hx, hy...)."""
        return CheckerboardSpec(self.length, self.width, self.cell, self.fiber_angle)


class TowConfig(_Model):
    """Tows as 2-node trusses: S-2 glass, thesis Table 1.

    The thesis gives only the tow thickness (0.016 in) and width (0.21 in), not the shape
    of the cross-section: the area is assumed elliptical by default, π/4 · w · t =
    2.639e-3 in² (``section = "ellipse"``); ``"rectangle"`` gives w · t = 3.36e-3 in².
    """

    _section: ClassVar[str] = "tows"

    E: float = _real(10.0e6, "tow Young's modulus (fiber modulus, thesis Table 1), psi", gt=0)
    width: float = _real(0.21, "tow width, in", gt=0)
    thickness: float = _real(0.016, "tow thickness, in", gt=0)
    section: Literal["ellipse", "rectangle"] = Field(
        "ellipse", description="cross-section shape assumed for the tow area"
    )

    @property
    def area(self) -> float:
        """Cross-section area (in²): π/4 · w · t for an ellipse, w · t for a rectangle."""
        if self.section == "ellipse":
            return math.pi / 4.0 * self.width * self.thickness
        return self.width * self.thickness


def _bound(x: float, up: bool) -> str:
    """``x`` to 4 significant digits, rounded towards the allowed side (up for a lower
    bound, down for an upper one), so that the bound an error prints is itself allowed."""
    if x == 0 or not math.isfinite(x):
        return f"{x:g}"
    q = 10.0 ** (math.floor(math.log10(abs(x))) - 3)
    n = math.ceil(x / q - 1e-9) if up else math.floor(x / q + 1e-9)
    while (float(f"{n * q:.4g}") < x) if up else (float(f"{n * q:.4g}") > x):
        n += 1 if up else -1
    return f"{n * q:.4g}"


#: The keys a tow that does not fit its spacing may be blamed on (:func:`_check_tows_fit`),
#: the one named first last: of two that one source changes, the width is named before
#: the cell, the cell before the angle.
TOW_FIT_KEYS = ("mesh.fiber_angle", "mesh.cell", "tows.width")


#: The drape's sizes that must nest, 2 · punch_radius < holder_opening < the blank's
#: sides < holder_size (:func:`_check_nesting`), the one named first last (as
#: :data:`TOW_FIT_KEYS`).
SIZE_KEYS = (
    "mesh.width",
    "mesh.length",
    "tools.punch_radius",
    "tools.holder_size",
    "tools.holder_opening",
)

#: The keys of :data:`TOW_FIT_KEYS` and :data:`SIZE_KEYS` the sources of the case being
#: validated changed, in order (:func:`load_case`); None for a model built directly. A
#: context variable, not pydantic's validation context: the models' own ``__init__``
#: (which turns pydantic's errors into one InputError) makes pydantic validate through
#: it, and drop that context.
_GIVEN: contextvars.ContextVar[tuple[str, ...] | None] = contextvars.ContextVar(
    "given", default=None
)


def _check_tows_fit(mesh: MeshConfig, tows: TowConfig, given: Sequence[str] | None = None) -> None:
    """A tow no wider than the perpendicular spacing of parallel tows, 2 · cell ·
    sin(fiber_angle) (:attr:`~.geometry.CheckerboardSpec.tow_spacing`; 0.236 in on the
    thesis mesh against its 0.21 in tows): a wider one would overlap its neighbours. The
    error names one of ``tows.width``, ``mesh.cell`` and ``mesh.fiber_angle`` with the
    range that fits (the cell when no angle fits the tows).

    ``given``: the dotted keys in the order a case's sources changed them (defaults,
    case files, ``--set``; :func:`load_case` tracks :data:`TOW_FIT_KEYS`, see
    :data:`_GIVEN`): the one changed last is named. Without it (a model built
    directly) the field that differs from its schema default is."""
    spec = mesh.spec()
    spacing, w = spec.tow_spacing, tows.width
    if w <= spacing * (1 + 1e-12):
        return
    what = f"the tow spacing 2 · mesh.cell · sin(mesh.fiber_angle) = {spacing:.4g} in"

    def changed(model, name):
        return getattr(model, name) != type(model).model_fields[name].default

    last = next((k for k in reversed(given or ()) if k in TOW_FIT_KEYS), None)
    if last is not None:
        set_mesh = {last.split(".")[1]} - {"width"}
    else:
        set_mesh = {n for n in ("cell", "fiber_angle") if changed(mesh, n)}
        if changed(tows, "width"):
            set_mesh = set()
    if not set_mesh:
        raise InputError(
            "tows.width",
            f"{_show(w)} in is wider than {what}: must be in (0, {_bound(spacing, False)}] in "
            "(a wider tow would overlap its neighbours)",
        )
    sin = math.sin(math.radians(mesh.fiber_angle))
    if "cell" in set_mesh or w / (2 * spec.hx) >= 1:
        raise InputError(
            "mesh.cell",
            f"{_show(mesh.cell)} in makes {what}, narrower than the tows (tows.width = "
            f"{_show(w)} in): must be >= tows.width / (2 sin(fiber_angle)) = "
            f"{_bound(w / (2 * sin), True)} in (and divide the length), or narrow tows.width",
        )
    least = math.degrees(math.asin(w / (2 * spec.hx)))
    raise InputError(
        "mesh.fiber_angle",
        f"{_show(mesh.fiber_angle)} deg makes {what}, narrower than the tows (tows.width = "
        f"{_show(w)} in): must be in [asin(tows.width / (2 · cell)) = {_bound(least, True)}, "
        "90) deg (and cell · tan(fiber_angle) divide the width), or narrow tows.width",
    )


def _check_nesting(mesh: MeshConfig, tools: ToolsConfig, given: Sequence[str] | None) -> None:
    """The drape's sizes nest: 2 · punch_radius < holder_opening (the punch passes through
    the opening) < the blank's sides (the plates hold its edge) < holder_size (the blank
    lies between the plates). A size out of place is one error naming a key of the
    inequality that fails, with the range the other keys leave it:

    * of the keys the case's sources changed (``given``, as for :func:`_check_tows_fit`),
      the one changed last whose range is not empty;
    * else, if the sources changed some of them, the one changed last, saying that no
      value fits and which other key must change too;
    * else (a model built directly) the holder's opening, its size, then the blank.

    A side named while the other side is out of place too says so."""
    r, a, b = tools.punch_radius, tools.holder_opening, tools.holder_size
    lo_side, hi_side = min(mesh.length, mesh.width), max(mesh.length, mesh.width)
    sides = {"mesh.length": mesh.length, "mesh.width": mesh.width}
    shortest = [k for k, v in sides.items() if v == lo_side]
    longest = [k for k, v in sides.items() if v == hi_side]
    square = len(shortest) == 2
    short = "the blank's side" if square else f"the blank's shorter side {shortest[0]}"
    long = "the blank's side" if square else f"the blank's longer side {longest[0]}"
    holder = ["tools.holder_opening", "tools.holder_size"]
    # key: (value, lower bound, upper bound, their names, the keys they come from)
    ranges = {
        "tools.punch_radius": (
            r,
            0.0,
            a / 2,
            "0",
            "tools.holder_opening / 2",
            ["tools.holder_opening"],
        ),
        "tools.holder_opening": (
            a,
            2 * r,
            lo_side,
            "2 · tools.punch_radius",
            short,
            ["tools.punch_radius", *shortest],
        ),
        "mesh.length": (mesh.length, a, b, *holder, holder),
        "mesh.width": (mesh.width, a, b, *holder, holder),
        "tools.holder_size": (b, hi_side, math.inf, long, "", longest),
    }
    punch = "the punch passes through the opening"
    for ok, keys, why in (
        (2 * r < a, ["tools.holder_opening", "tools.punch_radius"], punch),
        (a < lo_side, ["tools.holder_opening", *shortest], "the plates hold the blank's edge"),
        (hi_side < b, ["tools.holder_size", *longest], "the blank lies between the plates"),
    ):
        if ok:
            continue
        changed = [k for k in reversed(given or ()) if k in keys]
        fits = [k for k in (changed or keys) if ranges[k][1] < ranges[k][2]]
        key = fits[0] if fits else (changed or keys)[0]
        value, lo, hi, lo_name, hi_name, sources = ranges[key]
        lo_text = lo_name if lo == 0 else f"{lo_name} = {_bound(lo, True)}"
        if not fits:
            others = " or ".join(k for k in sources if k != key)
            raise InputError(
                key,
                f"{_show(value)} in: no value fits, {lo_name} = {_num(lo)} is not below "
                f"{hi_name} = {_num(hi)} in ({why}): change {others} too",
            )
        if hi == math.inf:
            bound = f"> {lo_text} in"
        else:
            bound = f"in ({lo_text}, {hi_name} = {_bound(hi, False)}) in"
        both = [k for k in keys if k in sides and k != key]
        also = f"; {both[0]} = {_show(sides[both[0]])} in too" if key in sides and both else ""
        raise InputError(key, f"{_show(value)} in: must be {bound} ({why}{also})")


_MEDIUM_NAMES = ("E1", "E2", "E3", "nu1", "nu2", "nu3", "G", "capa", "thickness")


class MediumConfig(_Model):
    """The transition medium (thesis §2.5 and Appendix A), see
    :class:`~dolfinx_preform.materials.TransitionMediumParameters`.

    The ranges are those of the reference parameters (moduli > 0, ν in (-1, 0.5),
    eps_stage3 < eps_stage2 < 0, capa in (0, 1], thickness > 0) and are checked by them.

    The thresholds may be given instead as jamming half angles (deg, between a tow and the
    load axis): ``stage2_half_angle`` sets ``eps_stage2``, ``stage3_half_angle`` sets
    ``eps_stage3``, as the log box strain ``ln(sin θ / sin θ0)`` from the initial half angle
    θ0 = ``mesh.fiber_angle`` (so :meth:`parameters` takes θ0; a case passes its own, see
    :meth:`BiasExtensionCase.medium_parameters`). Giving an angle together with its eps is a
    bad input.
    """

    _section: ClassVar[str] = "medium"

    E1: float = _real(10.0, "stage-1 modulus (pre-jamming), psi, > 0")
    E2: float = _real(20.0, "stage-2 modulus (between the jamming angles), psi, > 0")
    E3: float = _real(190.0, "stage-3 modulus (post-jamming), psi, > 0")
    nu1: float = _real(0.1, "stage-1 Poisson ratio (not given by the thesis), in (-1, 0.5)")
    nu2: float = _real(0.1, "stage-2 Poisson ratio, in (-1, 0.5)")
    nu3: float = _real(0.3, "stage-3 Poisson ratio, in (-1, 0.5)")
    G: float = _real(60.0, "shear modulus of every stage, psi, > 0")
    eps_stage2: float = _real(-0.45, "accumulated transverse strain where stage 2 starts, < 0")
    eps_stage3: float = _real(
        -0.80, "accumulated transverse strain below which stage 3 starts, < eps_stage2"
    )
    capa: float = _real(1.0, "LS-DYNA shear factor, in (0, 1]")
    thickness: float = _real(0.016, "shell thickness (= tow thickness), in, > 0")
    stage2_half_angle: Annotated[float, Field(strict=True, gt=0, lt=90)] | None = Field(
        None, description="initial jamming half angle, deg; sets eps_stage2"
    )
    stage3_half_angle: Annotated[float, Field(strict=True, gt=0, lt=90)] | None = Field(
        None, description="final jamming half angle, deg; sets eps_stage3"
    )

    @model_validator(mode="after")
    def _consistent(self) -> MediumConfig:
        for n in ("2", "3"):
            if getattr(self, f"stage{n}_half_angle") is not None and (
                f"eps_stage{n}" in self.model_fields_set
            ):
                raise InputError(
                    f"eps_stage{n}",
                    f"{_show(getattr(self, f'eps_stage{n}'))} given together with "
                    f"stage{n}_half_angle = {_show(getattr(self, f'stage{n}_half_angle'))} deg: "
                    f"give one of them (the angle sets eps_stage{n})",
                )
        t2, t3 = self.stage2_half_angle, self.stage3_half_angle
        if t2 is not None and t3 is not None and not t3 < t2:
            raise InputError(
                "stage3_half_angle",
                f"{_show(t3)} must be in (0, stage2_half_angle = {_show(t2)}) deg "
                "(final jamming comes at a smaller half angle)",
            )
        if t2 is None and t3 is None:
            self._build(45.0)  # θ0 plays no part
        else:  # the thresholds depend on θ0: checked by the case; the rest here
            self._build(None)
        return self

    def _others(self) -> dict[str, float]:
        return {name: getattr(self, name) for name in _MEDIUM_NAMES}

    def _build(self, initial_half_angle: float | None) -> TransitionMediumParameters:
        """Parameters; errors name the field relative to the section."""
        try:
            if initial_half_angle is None:
                return TransitionMediumParameters(**self._others())
            return self._with_thresholds(initial_half_angle)
        except ParameterError as e:
            raise InputError(e.field, _reference_message(e)) from None

    def _with_thresholds(self, t0: float) -> TransitionMediumParameters:
        t2, t3 = self.stage2_half_angle, self.stage3_half_angle
        for name, t in (("stage2_half_angle", t2), ("stage3_half_angle", t3)):
            if t is not None and not 0.0 < t < t0:
                raise InputError(
                    name,
                    f"{_show(t)} must be in (0, mesh.fiber_angle = {_num(t0)}) deg "
                    "(jamming closes the fiber angle)",
                )
        if t2 is not None and t3 is not None:
            return TransitionMediumParameters.from_jamming_angles(t2, t3, t0, **self._others())
        e2, e3 = self.eps_stage2, self.eps_stage3
        if t2 is not None:
            e2 = float(box_log_strains(t2, t0)[1])
        if t3 is not None:
            e3 = float(box_log_strains(t3, t0)[1])
        try:
            return TransitionMediumParameters(eps_stage2=e2, eps_stage3=e3, **self._others())
        except ParameterError as e:
            source = ""
            if e.field in ("eps_stage2", "eps_stage3") and t2 is not None:
                source = f" (eps_stage2 from stage2_half_angle = {_show(t2)} deg)"
            elif e.field in ("eps_stage2", "eps_stage3") and t3 is not None:
                source = f" (eps_stage3 from stage3_half_angle = {_show(t3)} deg)"
            raise InputError(e.field, _reference_message(e) + source) from None

    def parameters(self, initial_half_angle: float = 45.0) -> TransitionMediumParameters:
        """The law's parameters; thresholds from the angles, if given, relative to θ0 (deg).

        Raises InputError naming ``medium.<field>``.
        """
        try:
            return self._build(initial_half_angle)
        except InputError as e:
            raise InputError(f"medium.{e.field}", e.message) from None

    def _unused(self) -> set[str]:
        return {
            f"eps_stage{n}" for n in ("2", "3") if getattr(self, f"stage{n}_half_angle") is not None
        }


def _reference_message(e: ParameterError) -> str:
    """``transition_medium.E2 = -3 psi: must be > 0`` -> ``-3 psi must be > 0``."""
    prefix = f"transition_medium.{e.field} = "
    if e.message.startswith(prefix):
        return e.message[len(prefix) :].replace(": must", " must", 1)
    return e.message


_Level = Annotated[float, Field(strict=True, gt=0)]


class _LoadPath(_Model):
    """What the two loadings share: a load parameter running to ``top`` (the subclass'
    ``_top`` field), strictly increasing output levels up to it, and adaptive steps
    ``0 < min_step <= initial_step <= max_step <= top``. Defaults the user did not set
    follow the top: the default output levels above it are dropped, the default steps are
    clamped to it. An error names the field the user set, of an out-of-order pair, with
    its allowed range."""

    #: the field the load runs to, the unit a value is shown with, and what the values
    #: are (for the messages)
    _top: ClassVar[str]
    _unit: ClassVar[str]
    _what: ClassVar[str]

    @model_validator(mode="after")
    def _ordered(self):
        top = getattr(self, self._top)
        given = self.model_fields_set
        if "output_levels" not in given:
            object.__setattr__(
                self, "output_levels", tuple(x for x in self.output_levels if x <= top)
            )
        for name in ("max_step", "initial_step"):
            if name not in given:
                object.__setattr__(self, name, min(getattr(self, name), top))
        if "min_step" not in given:
            object.__setattr__(self, "min_step", min(self.min_step, self.initial_step))
        levels = self.output_levels
        for i in range(1, len(levels)):
            if not levels[i] > levels[i - 1]:
                raise InputError(
                    f"output_levels[{i}]",
                    f"{self._v(levels[i])} must be > output_levels[{i - 1}] = "
                    f"{self._v(levels[i - 1])} (levels strictly increasing)",
                )
        # (levels or a max_step the user did not give are within the top already, so a
        # level or max_step above it is always the one to name)
        if levels and levels[-1] > top:
            i = next(i for i, x in enumerate(levels) if x > top)
            raise InputError(
                f"output_levels[{i}]",
                f"{self._v(levels[i])} must be in (0, {self._top} = {self._v(top)}] "
                f"({self._what}; lower it or raise loading.{self._top})",
            )
        order = ("min_step", "initial_step", "max_step", self._top)
        for first, second in reversed(list(itertools.pairwise(order))):
            if not getattr(self, first) <= getattr(self, second):
                name = self._blame(first, second)
                raise InputError(
                    name,
                    f"{self._v(getattr(self, name))} must be {self._range(name)} "
                    f"(0 < min_step <= initial_step <= max_step <= {self._top})",
                )
        return self

    def _v(self, value: float) -> str:
        return _show(value) + self._unit

    def _range(self, name: str) -> str:
        """The range step ``name`` must lie in, given the other fields (for the messages)."""
        keys = ("initial_step", "min_step", "max_step", self._top)
        i, m, M, top = (self._v(getattr(self, k)) for k in keys)
        return {
            "min_step": f"in (0, initial_step = {i}]",
            "initial_step": f"in [min_step = {m}, max_step = {M}]",
            "max_step": f"in [initial_step = {i}, {self._top} = {top}]",
        }[name]

    def _blame(self, first: str, second: str) -> str:
        """The field of an out-of-order pair to report: ``second`` if the user set only
        that one, else ``first``; never the top (a step the user did not give is clamped
        to it, so a step above the top is always the one to name)."""
        given = self.model_fields_set
        only_second = second in given and first not in given
        return second if only_second and second != self._top else first

    def levels(self) -> list[float]:
        """The sorted output levels, the top included."""
        return sorted({*self.output_levels, getattr(self, self._top)})


class LoadingConfig(_LoadPath):
    """Displacement-controlled loading, all in fractions of the specimen length L.

    The run goes to ``max_elongation`` (the thesis' checkerboard run stopped at 25 %), hits
    every output level exactly, and adapts its step between ``min_step`` and ``max_step``
    from ``initial_step``: 0 < min_step <= initial_step <= max_step <= max_elongation.
    """

    _section: ClassVar[str] = "loading"
    _top: ClassVar[str] = "max_elongation"
    _unit: ClassVar[str] = ""
    _what: ClassVar[str] = "fraction of the specimen length"

    max_elongation: float = _real(0.25, "fraction of the specimen length", gt=0, le=1)
    output_levels: tuple[_Level, ...] = Field(
        (0.10, 0.15, 0.20, 0.25, 0.30),
        description="elongations where fields are written, fractions of the specimen length, "
        "strictly increasing, <= max_elongation (by default the thesis' 10, 15, 20, 25 and "
        "30 %, those up to max_elongation)",
    )
    initial_step: float = _real(0.005, "first load step, fraction of the specimen length", gt=0)
    min_step: float = _real(
        1e-4, "smallest load step before the run gives up, fraction of the specimen length", gt=0
    )
    max_step: float = _real(0.02, "largest load step, fraction of the specimen length", gt=0)


PetscValue = str | int | float | bool
_PETSC_NAME = re.compile(r"[A-Za-z0-9_]+")


class SolverConfig(_Model):
    """Newton (PETSc SNES) and the adaptive load stepping.

    A step that converges within ``easy_iterations`` iterations grows the next step by
    ``growth``; a step that fails (no convergence in ``max_iterations``, or a shell
    quadrature point whose Jacobian ratio det J / det J0 drops below ``min_qp_jacobian``)
    is retried with the step times ``cutback``. ``petsc_options`` (names without the
    leading "-") are merged over the solver's defaults.
    """

    _section: ClassVar[str] = "solver"

    max_iterations: int = _integer(30, "Newton iterations per load step", ge=1)
    rtol: float = _real(1e-9, "relative residual tolerance", gt=0, lt=1)
    atol: float = _real(1e-9, "absolute residual tolerance, lbf", gt=0)
    mip: bool = _flag(True, "mixed-integration-point tow tangent")
    min_qp_jacobian: float = _real(
        0.01,
        "smallest area ratio J at a shell quadrature point (>= 1e-4: the Hencky strain's "
        "floor of det C is J = 1e-4)",
        ge=1e-4,
        lt=1,
    )
    stage_rule: Literal["path", "step"] = Field(
        "path",
        description="how a load step's stress increment takes the medium's stages: 'path' "
        "integrates dσ = C(stage) dE exactly along the step's straight strain path (no "
        "step-size error from the stage switches); 'step' holds one stage per step "
        "(re-solved while points change stage, solver.stage_passes)",
    )
    stage_passes: int = _integer(
        4,
        "with stage_rule = 'step': re-solves of a step while points change stage (the "
        "stage follows the end strain, as in the subroutine; 0: the stage lags one step)",
        ge=0,
    )
    method: Literal["implicit", "explicit"] = Field(
        "implicit",
        description="implicit Newton load stepping, or the explicit central-difference "
        "reference solver (its settings in [explicit])",
    )
    stall_iterations: int = _integer(
        0,
        "give a load step up (cut it back) once Newton's residual has not fallen below "
        "half its best within this many iterations (0: off; run on to max_iterations)",
        ge=0,
    )
    growth: float = _real(1.5, "step growth factor after an easy step", gt=1)
    cutback: float = _real(0.5, "step factor after a failed step", gt=0, lt=1)
    easy_iterations: int = _integer(
        5, "a step converged within this many iterations grows the next one", ge=1
    )
    linear_solver: Literal["mumps", "iterative"] = Field(
        "mumps",
        description="linear solve in Newton: MUMPS LU or CG + block-Jacobi ICC (the presets of "
        "dolfinx_preform.solver.newton.LINEAR_SOLVERS)",
    )
    petsc_options: dict[str, PetscValue] = Field(
        default_factory=dict, description="extra PETSc options, merged over the defaults"
    )

    @field_validator("petsc_options", mode="before")
    @classmethod
    def _petsc(cls, v: Any) -> Any:
        if not isinstance(v, Mapping):
            raise InputError(
                "", f"{_show(v)} is not a table: must be a table of PETSc option = value"
            )
        for key, value in v.items():
            if not isinstance(key, str) or not _PETSC_NAME.fullmatch(key):
                raise InputError(
                    "",
                    f"{_show(key)} is not a PETSc option name: must be letters, digits and "
                    "underscores, without the leading '-' (e.g. ksp_type)",
                )
            if isinstance(value, float) and not math.isfinite(value):
                raise InputError(key, f"{_show(value)} must be a finite real number")
            if not isinstance(value, PetscValue):
                raise InputError(
                    key, f"{_show(value)} must be a string, an integer, a real number or a boolean"
                )
        return dict(v)


class OutputConfig(_Model):
    """What a run writes besides history.csv and summary.json."""

    _section: ClassVar[str] = "output"

    fields: bool = _flag(True, "write displacement and state fields")
    plots: bool = _flag(True, "draw the plots at the end of the run")
    field_format: Literal["vtx", "xdmf"] = Field(
        "vtx", description="file format of the fields: ADIOS2 VTX (.bp) or XDMF"
    )
    every: int = _integer(
        1, "write fields every N converged steps, plus at every output level", ge=1
    )
    checkpoint_every: int = _integer(
        10,
        "write a restart checkpoint every N converged steps (DIR/checkpoints; 0: never)",
        ge=0,
    )


class ModelConfig(_Model):
    """Which discrete model: the thesis' (tows share the membrane nodes) or sliding tows.

    ``sliding``: tows with their own unknowns, tied to the membrane by a penalty stiff
    across the tow (``k_normal``) and soft along it (``k_slide``), so crossings can slide
    further than one quad allows (see ``dolfinx_preform.solver.sliding``). Stiffnesses in
    lbf/in² (force per unit tow length per unit offset); 0 means the default: k_slide =
    1.44 (G · t over a 2/3 in gap, mesh-independent), k_normal = 1000 · k_slide.
    """

    _section: ClassVar[str] = "model"

    formulation: Literal["thesis", "sliding"] = Field(
        "thesis", description="the thesis' shared-node model or sliding tows"
    )
    k_slide: float = _real(0.0, "sliding tie stiffness, lbf/in² (0: 1.44)", ge=0)
    k_normal: float = _real(0.0, "normal tie stiffness, lbf/in² (0: 1000 k_slide)", ge=0)


class ExplicitConfig(_Model):
    """The explicit central-difference solver (``solver.method = "explicit"``; see
    ``dolfinx_preform.solver.explicit``): the clamps follow a smooth quintic ramp to
    ``loading.max_elongation`` over ``loading_time`` (s), short enough to be affordable,
    long enough to be quasi-static; the run fails when the kinetic energy exceeds
    ``max_kinetic_ratio`` of the internal work after the first 10 % of the loading time.

    ``mass``: ``selective`` adds mass to the tows' axial stretching only (their stable
    step rises to ``target_step``; the trellising keeps its physical mass), ``scaled``
    scales every element's density up to ``target_step`` (on this uniform mesh the same
    as a longer loading time), ``lumped`` is the physical lumped mass (S-2 glass; tows'
    step ~1e-6 s). Times in s, damping in 1/s.
    """

    _section: ClassVar[str] = "explicit"

    loading_time: float = _real(
        0.0,
        "duration of the ramp to loading.max_elongation, s (0: the quasi-static estimate "
        "1.5 s · √((2/3 in) / cell) · √(L W / 128 in²))",
        ge=0,
    )
    mass: Literal["selective", "scaled", "lumped"] = Field(
        "selective",
        description="selective tow mass, conventional mass scaling, or the physical lumped mass",
    )
    target_step: float = _real(
        0.0,
        "time step sought by the selective or scaled mass, s (0: half the membrane's stable "
        "step; sliding tows: 0.7 · safety · the tie's limit 2 √(ρ_f A / k_n))",
        ge=0,
    )
    safety: float = _real(0.9, "factor on the critical time step", gt=0, le=1)
    damping: float = _real(0.0, "mass-proportional damping α, 1/s", ge=0)
    commit_every: int = _integer(10, "commit the medium's history every N time steps", ge=1)
    check_every: int = _integer(
        50,
        "check validity and energies every N time steps (a multiple of commit_every)",
        ge=1,
    )
    row_interval: float = _real(
        0.005, "elongation between history rows, fraction of the specimen length", gt=0, le=1
    )
    max_kinetic_ratio: float = _real(
        0.05, "quasi-static check: largest kinetic / internal energy allowed", gt=0, lt=1
    )

    @model_validator(mode="after")
    def _multiple(self) -> ExplicitConfig:
        if self.check_every % self.commit_every:
            if "commit_every" in self.model_fields_set:
                raise InputError(
                    "commit_every",
                    f"{self.commit_every} must divide check_every = {self.check_every}",
                )
            raise InputError(
                "check_every",
                f"{self.check_every} must be a multiple of commit_every = {self.commit_every}",
            )
        return self

    def _unused(self) -> set[str]:
        return {"target_step"} if self.mass == "lumped" else set()


class BiasExtensionCase(_Model):
    """The bias-extension (uniaxial) test of the thesis (§3.2, §3.4; BRIEF §4)."""

    case: Literal["bias-extension"] = "bias-extension"
    mesh: MeshConfig = Field(default_factory=MeshConfig)
    tows: TowConfig = Field(default_factory=TowConfig)
    medium: MediumConfig = Field(default_factory=MediumConfig)
    loading: LoadingConfig = Field(default_factory=LoadingConfig)
    solver: SolverConfig = Field(default_factory=SolverConfig)
    output: OutputConfig = Field(default_factory=OutputConfig)
    model: ModelConfig = Field(default_factory=ModelConfig)
    explicit: ExplicitConfig = Field(default_factory=ExplicitConfig)

    @model_validator(mode="after")
    def _thresholds(self) -> BiasExtensionCase:
        self.medium_parameters()  # angles against θ0 = mesh.fiber_angle
        _check_tows_fit(self.mesh, self.tows, _GIVEN.get())
        return self

    def medium_parameters(self) -> TransitionMediumParameters:
        """The transition medium's parameters, thresholds relative to ``mesh.fiber_angle``."""
        return self.medium.parameters(self.mesh.fiber_angle)


class BlankConfig(MeshConfig):
    """The drape's blank (BRIEF §4): an 8 × 8 in ±45° checkerboard, cell 1/6 in
    (2304 shells + 2304 trusses). The blank is centred on the punch axis."""

    length: float = _real(8.0, "blank length along x, in", gt=0)
    width: float = _real(8.0, "blank width along y, in", gt=0)


class DrapeTowConfig(TowConfig):
    """Tows for the drape: as :class:`TowConfig`, plus how they take compression.

    Dry tows buckle: in compression they keep ``compression_ratio`` · EA (0: slack, as
    Skordos et al. 2007), switched by a C¹ ramp over ``slack_strain`` (see
    ``dolfinx_preform.materials.tow``)."""

    compression_ratio: float = _real(
        0.0, "share of EA kept in compression (0: slack tows, 1: full)", ge=0, le=1
    )
    slack_strain: float = _real(
        1e-5, "strain over which a tow goes from slack to taut (C¹ ramp)", gt=0, lt=0.01
    )


class ToolsConfig(_Model):
    """The rigid tools of the drape (BRIEF §4): a spherical punch of radius 2 in, two
    10 × 10 in holder plates with a 6 × 6 in opening, zero gap between them (or pressed
    onto the blank with ``holder_pressure``: each plate's face is set p / k into the
    blank's mid-surface, so the penalty presses with p from each side).

    Contact is nodal penalty: pressure k · penetration (``penalty`` psi/in; 0 picks
    10 · E_max · t / h², see ``dolfinx_preform.cases.drape.penalty_stiffness``). The plates'
    inner edge is rounded with ``holder_edge_radius``. ``friction`` is a Coulomb
    coefficient on every tool. ``friction_law`` regularises it: ``"stick_slip"`` (the
    default) sticks elastically up to ``stick_length`` (in) of slip and slides at the full
    coefficient beyond, with the elastic slip carried from step to step (and in the
    checkpoints); ``"slip_rate"`` is viscous below ``slip_rate_regularisation`` (in/s; the
    punch moves at ``loading.punch_speed``), without history (the default of session 8's
    code). See ``dolfinx_preform.solver.nodal.PenaltyContact``.

    The sizes are checked against each other and the blank by the drape case
    (:func:`_check_nesting`): 2 · punch_radius < holder_opening < the blank's sides <
    holder_size."""

    _section: ClassVar[str] = "tools"

    punch_radius: float = _real(2.0, "radius of the spherical punch, in", gt=0)
    holder_size: float = _real(10.0, "side of the square holder plates, in", gt=0)
    holder_opening: float = _real(6.0, "side of the square opening in the plates, in", gt=0)
    holder_edge_radius: float = _real(0.1, "radius of the plates' inner edge, in", gt=0)
    penalty: float = _real(0.0, "contact penalty, psi/in (0: the documented rule)", ge=0)
    friction: float = _real(0.0, "Coulomb friction coefficient on the tools", ge=0, le=2)
    friction_law: Literal["stick_slip", "slip_rate"] = Field(
        "stick_slip",
        description="regularisation of the Coulomb friction: 'stick_slip' (elastic stick up "
        "to stick_length, then sliding at the full coefficient; a return mapping with the "
        "elastic slip as history) or 'slip_rate' (viscous below slip_rate_regularisation, no "
        "history)",
    )
    stick_length: float = _real(
        1e-3, "elastic slip before a node slides (friction_law = 'stick_slip'), in", gt=0
    )
    slip_rate_regularisation: float = _real(
        0.02,
        "slip rate below which friction is viscous (friction_law = 'slip_rate'), in/s",
        gt=0,
    )
    contact_smoothing: float = _real(
        0.0,
        "width δ of the penalty's C¹ rounding at first touch, in: the force grows as "
        "(p + δ/2)² / 2δ for penetrations p within ±δ/2 (0: the kinked penalty ⟨p⟩)",
        ge=0,
    )
    holder_pressure: float = _real(
        0.0,
        "clamping pressure of the holder plates on the blank, psi (0: zero gap, the "
        "thesis' free sliding; with friction > 0 it holds the blank back)",
        ge=0,
    )


class DrapeLoadingConfig(_LoadPath):
    """Punch travel (in), from touching the flat blank to ``max_penetration``.

    Steps adapt between ``min_step`` and ``max_step`` from ``initial_step`` and hit every
    output level exactly (the thesis' shapes at 0.25, 1.0 and 2.25 in). The punch moves at
    ``punch_speed``; the preform's mass times ``mass_scale`` gives the backward-Euler
    inertia that regularises the flat net (see ``dolfinx_preform.cases.drape``).
    """

    _section: ClassVar[str] = "loading"
    _top: ClassVar[str] = "max_penetration"
    _unit: ClassVar[str] = " in"
    _what: ClassVar[str] = "punch travel, in"

    max_penetration: float = _real(2.5, "punch travel into the blank, in", gt=0)
    output_levels: tuple[_Level, ...] = Field(
        (0.25, 1.0, 2.25, 2.5),
        description="penetrations where fields are written, in, strictly increasing, "
        "<= max_penetration (by default the thesis' 0.25, 1.0, 2.25 in and 2.5 in, those up "
        "to max_penetration)",
    )
    initial_step: float = _real(0.02, "first punch increment, in", gt=0)
    min_step: float = _real(1e-4, "smallest increment before the run gives up, in", gt=0)
    max_step: float = _real(0.1, "largest punch increment, in", gt=0)
    punch_speed: float = _real(1.0, "punch speed, in/s", gt=0)
    mass_scale: float = _real(1.0, "factor on the preform's lumped mass", gt=0)
    stop_at_opening: bool = _flag(
        True,
        "end the run (status limit) once the blank's edge is drawn into the holder "
        "opening (false: go on, the edge then hangs free inside the opening)",
    )


class DrapeSolverConfig(SolverConfig):
    """Newton and step control for the drape (as the bias case's, other defaults)."""

    max_iterations: int = _integer(25, "Newton iterations per load step", ge=1)
    atol: float = _real(1e-8, "absolute residual tolerance, lbf", gt=0)
    easy_iterations: int = _integer(
        8, "a step converged within this many iterations grows the next one", ge=1
    )
    stage_passes: int = _integer(
        0,
        "re-solves of a step while points change stage (0: the stage lags one step; the "
        "drape's medium barely leaves stage 1)",
        ge=0,
    )
    impose_symmetry: bool = _flag(
        False,
        "hold the blank to the checkerboard's symmetries (the two diagonal mirrors, hence "
        "the 180° rotation) on every node pair they map onto each other, as "
        "symmetry_method says (a square ±45° blank, implicit only): follows the symmetric "
        "branch where it bifurcates; when not given, true for an implicit run on a square "
        "±45° blank, false otherwise",
    )
    symmetry_method: Literal["eliminate", "penalty"] = Field(
        "eliminate",
        description="how impose_symmetry holds the symmetries: 'eliminate' solves for the "
        "symmetric displacements only (u = S ũ, a quarter of the unknowns; exact), "
        "'penalty' ties the node pairs with a stiff spring on the full system",
    )
    fundamental_domain: bool = _flag(
        True,
        "with the symmetry eliminated, Newton assembles the shells, hinges, tows and nodal "
        "terms (contact, inertia) of one quarter of the blank, each counted as often as "
        "the symmetries repeat it (the same reduced equations to the rounding, a quarter "
        "of the work); no effect otherwise",
    )
    lagged_tangent: Literal["none", "bending"] = Field(
        "none",
        description="parts of Newton's tangent assembled once per load-step attempt, at its "
        "first iteration, and reused for its others (a modified Newton; the residual stays "
        "exact, so a converged step meets the same tolerance): 'none' (all of it at every "
        "iteration) or 'bending' (the hinge bending); the medium, the tows, the contact "
        "and the inertia are always current",
    )
    contact_step_limit: float = _real(
        0.0,
        "deepest a Newton update may take a node into a tool it does not touch yet, in: a "
        "longer update is scaled back, all of it, to no less than a twentieth (0: off)",
        ge=0,
    )
    step_ceiling: float = _real(
        0.0,
        "after a failed attempt, the next steps grow to no more than this factor times "
        "the increment at the failure, so that the growth does not take them straight back "
        "to the size that failed; the hold only stops growth (it never shrinks a step), "
        "rises by step_ceiling_rise with each converged step, ends at loading.max_step, "
        "and a new failure sets a new one (0: off)",
        ge=0,
        le=1,
    )
    step_ceiling_rise: float = _real(
        1.02,
        "factor the hold of step_ceiling rises by with each converged step (1: it lasts "
        "until the next failure)",
        ge=1,
    )
    predictor: Literal["velocity", "none"] = Field(
        "velocity",
        description="initial guess of a load step after the first: 'velocity' moves every "
        "node on with its backward-Euler velocity over the step's time (u_n + Δt v_n), "
        "'none' starts from the last converged state",
    )


class DrapeExplicitConfig(_Model):
    """The drape run explicitly (``solver.method = "explicit"``; see
    ``dolfinx_preform.cases.drape_explicit``): central differences on the implicit run's
    system with its contact and symmetry terms, the same mass (the preform's lumped mass
    times ``loading.mass_scale``) and the same punch motion (``loading.punch_speed``), so
    the two runs solve the same dynamic problem. The time step is ``safety`` times the
    critical step (tows, membrane, contact). That problem is dynamic by design (inertia
    regularises the implicit run): the kinetic energy's share is reported, and stops the
    run only with ``enforce_quasi_static``. Times in s, penetrations in in, damping 1/s.
    """

    _section: ClassVar[str] = "explicit"

    mass: Literal["lumped", "selective"] = Field(
        "lumped",
        description="the implicit run's lumped mass, or that plus selective mass on the tows' "
        "axial stretching (a longer stable step; the quasi-static reference's choice)",
    )
    target_step: float = _real(
        0.0,
        "time step sought by the selective mass, s (0: the membrane's and the contact's "
        "stable step)",
        ge=0,
    )
    safety: float = _real(0.9, "factor on the critical time step", gt=0, le=1)
    damping: float = _real(0.0, "mass-proportional damping α, 1/s", ge=0)
    commit_every: int = _integer(10, "commit the medium's history every N time steps", ge=1)
    check_every: int = _integer(
        50,
        "check validity and energies every N time steps (a multiple of commit_every)",
        ge=1,
    )
    row_interval: float = _real(0.005, "punch travel between history rows, in", gt=0)
    max_kinetic_ratio: float = _real(
        0.05, "quasi-static check: largest kinetic / internal energy", gt=0, lt=1
    )
    enforce_quasi_static: bool = _flag(
        False, "stop the run (failed) when the quasi-static check fails (else report it)"
    )

    @model_validator(mode="after")
    def _multiple(self) -> DrapeExplicitConfig:
        if self.check_every % self.commit_every:
            raise InputError(
                "check_every",
                f"{self.check_every} must be a multiple of commit_every = {self.commit_every}",
            )
        return self

    def _unused(self) -> set[str]:
        return {"target_step"} if self.mass == "lumped" else set()


class DrapeMediumConfig(MediumConfig):
    """The drape's transition medium: :class:`MediumConfig`, plus the blank's bending
    stiffness (``dolfinx_preform.materials.bending``): 0 is the thesis' membrane without
    it; its LS-DYNA shells had E t³ / 12 = 3.4e-6 lbf·in (stage 1, E = 10 psi)."""

    bending_stiffness: float = _real(
        0.0, "bending stiffness D of the blank per unit width, lbf·in (0: none)", ge=0
    )


class DrapeCase(_Model):
    """The hemisphere draping run of the thesis (§3.5–3.6; BRIEF §4)."""

    case: Literal["drape"] = "drape"
    mesh: BlankConfig = Field(default_factory=BlankConfig)
    tows: DrapeTowConfig = Field(default_factory=DrapeTowConfig)
    medium: DrapeMediumConfig = Field(default_factory=DrapeMediumConfig)
    tools: ToolsConfig = Field(default_factory=ToolsConfig)
    loading: DrapeLoadingConfig = Field(default_factory=DrapeLoadingConfig)
    solver: DrapeSolverConfig = Field(default_factory=DrapeSolverConfig)
    output: OutputConfig = Field(default_factory=OutputConfig)
    explicit: DrapeExplicitConfig = Field(default_factory=DrapeExplicitConfig)

    def contact_penalty(self) -> float:
        """The contact penalty k (psi/in): ``tools.penalty``, or when that is 0 the rule
        k = 10 · E_max · t / h² (``dolfinx_preform.cases.drape.penalty_stiffness``)."""
        if self.tools.penalty > 0:
            return self.tools.penalty
        m = self.medium
        return 10.0 * max(m.E1, m.E2, m.E3) * m.thickness / self.mesh.cell**2

    @model_validator(mode="after")
    def _fits(self) -> DrapeCase:
        self.medium_parameters()
        _check_tows_fit(self.mesh, self.tows, _GIVEN.get())
        p = self.tools.holder_pressure
        k = self.contact_penalty()
        if p > 0 and not p / k < 0.5 * self.tows.thickness:
            raise InputError(
                "tools.holder_pressure",
                f"{p:g} psi: must be in [0, k · tows.thickness / 2 = "
                f"{0.5 * k * self.tows.thickness:.4g}) psi (k = {k:.4g} psi/in, the "
                "contact penalty: the plates would sink half a tow into the blank)",
            )
        d = self.tools.contact_smoothing
        if not d < self.tows.thickness:
            raise InputError(
                "tools.contact_smoothing",
                f"{d:g} in: must be in [0, tows.thickness = {self.tows.thickness:g}) in (the "
                "rounding would press on nodes half a tow away from a tool)",
            )
        if (
            self.solver.method == "explicit"
            and self.tools.friction > 0
            and self.tools.friction_law != "stick_slip"
        ):
            raise InputError(
                "tools.friction_law",
                f"{self.tools.friction_law!r}: the explicit drape's friction is the return "
                "mapping (the slip-rate law regularises over a load step's time, which a "
                "time step of ~1e-6 s is not): must be 'stick_slip' with solver.method = "
                "explicit and tools.friction > 0",
            )
        if "impose_symmetry" not in self.solver.model_fields_set:
            # the default: the symmetric branch wherever it exists (the frictionless holder
            # leaves the blank's in-plane rotation free, and the flat net's first steps
            # break the symmetry in rounding without it; docs/drape.md, "The thesis case as given")
            mirrored = self.mesh.length == self.mesh.width and self.mesh.fiber_angle == 45.0
            auto = mirrored and self.solver.method == "implicit"
            if self.solver.impose_symmetry != auto:
                # on this case's own copy: pydantic keeps a section passed in as it is,
                # and another case may share it
                object.__setattr__(self, "solver", self.solver.model_copy())
                object.__setattr__(self.solver, "impose_symmetry", auto)
        _check_nesting(self.mesh, self.tools, _GIVEN.get())  # before the symmetry's hints
        if self.solver.impose_symmetry and self.solver.method == "explicit":
            raise InputError(
                "solver.impose_symmetry",
                "true: the explicit drape cannot tie node pairs (its mass matrix is "
                "diagonal): must be false with solver.method = explicit",
            )
        if self.solver.impose_symmetry and self.mesh.length != self.mesh.width:
            raise InputError(
                "solver.impose_symmetry",
                f"true: the blank {_show(self.mesh.length)} × {_show(self.mesh.width)} in "
                "has no diagonal mirrors: must be false unless mesh.length = mesh.width",
            )
        if self.solver.impose_symmetry and self.mesh.fiber_angle != 45.0:
            raise InputError(
                "solver.impose_symmetry",
                f"true: tows at ±{_show(self.mesh.fiber_angle)}° have no diagonal mirrors "
                "(they map each family onto the other's angle): must be false unless "
                "mesh.fiber_angle = 45",
            )
        return self

    def medium_parameters(self) -> TransitionMediumParameters:
        return self.medium.parameters(self.mesh.fiber_angle)


#: Case name -> model. A case is a model with a ``case`` literal field and sections.
CASES: dict[str, type[_Model]] = {
    "bias-extension": BiasExtensionCase,
    "drape": DrapeCase,
}


# --- reading, --set, writing -------------------------------------------------------------


def read_toml(path: str | os.PathLike) -> dict[str, Any]:
    """A TOML file as a dict; any failure is an InputError whose field is the file name."""
    name = os.fspath(path)
    p = Path(path)
    try:
        raw = p.read_bytes()
    except IsADirectoryError:
        raise InputError(name, "is a directory: must be a TOML case file") from None
    except FileNotFoundError:
        raise InputError(name, "no such file: must be an existing TOML case file") from None
    except OSError as e:
        raise InputError(
            name, f"cannot read it ({e.strerror or e}): must be a readable TOML case file"
        ) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputError(
            name, f"byte {e.start} is not UTF-8: must be a UTF-8 TOML case file"
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        detail = " ".join(str(e).split())
        raise InputError(
            name, f"TOML syntax error: {detail}: must be a TOML case file (https://toml.io)"
        ) from None


def parse_set(item: str) -> tuple[list[str], object]:
    """``"loading.max_elongation=0.3"`` -> ``(["loading", "max_elongation"], 0.3)``.

    The value is read as a TOML value (``0.3``, ``30``, ``true``, ``[0.1, 0.2]``,
    ``"text"``); a fraction ``a/b`` becomes a float (``mesh.cell=1/6``, as on the command
    line); anything else is the bare string (``output.field_format=xdmf``).
    """
    if not isinstance(item, str) or "=" not in item:
        raise InputError("--set", f"{item!r} must be KEY=VALUE, e.g. loading.max_elongation=0.3")
    key, text = item.split("=", 1)
    keys = [k.strip() for k in key.split(".")]
    if not all(keys):
        raise InputError(
            "--set", f"{item!r}: the key {key.strip()!r} must be dotted names, e.g. mesh.cell"
        )
    return keys, _set_value(text.strip())


def _set_value(text: str) -> object:
    try:
        doc = tomllib.loads("v = " + text)
    except tomllib.TOMLDecodeError:
        doc = None
    if doc is not None and list(doc) == ["v"]:
        return doc["v"]
    if re.fullmatch(r"[+-]?\d+\s*/\s*\d+", text):
        try:
            return float(Fraction(text.replace(" ", "")))
        except ZeroDivisionError:
            pass
    return text


def _case_class(case: str) -> type[_Model]:
    if case not in CASES:
        raise InputError("case", f"{case!r} is not a known case: must be one of {', '.join(CASES)}")
    return CASES[case]


def _check_case_name(case: str, found: object, where: str) -> None:
    if found != case:
        raise InputError(
            "case",
            f"{_show(found)} in {where} does not match the case {case!r} being run: must be "
            f"{case!r} or left out",
        )


def _merge(into: dict, data: Mapping) -> None:
    for k, v in data.items():
        if isinstance(v, Mapping) and isinstance(into.get(k), dict):
            _merge(into[k], v)
        else:
            into[k] = dict(v) if isinstance(v, Mapping) else v


def _apply(cls: type[BaseModel], data: dict, keys: list[str], value: object) -> None:
    """Set ``data[k0][k1]... = value``, checking each key against the schema."""
    model: type[BaseModel] | None = cls
    node = data
    for depth, key in enumerate(keys):
        here = _dotted(keys[: depth + 1])
        last = depth == len(keys) - 1
        if model is not None:
            if key not in model.model_fields:
                raise InputError(here, f"unknown key; allowed keys: {_allowed(model)}")
            ann = model.model_fields[key].annotation
            sub = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None
            is_table = sub is not None or get_origin(ann) is dict
        else:  # inside a free-form table (solver.petsc_options): any key, scalar values
            sub, is_table = None, False
        if last:
            if isinstance(value, Mapping) and isinstance(node.get(key), dict):
                _merge(node[key], value)
            else:
                node[key] = dict(value) if isinstance(value, Mapping) else value
            return
        if not is_table:
            raise InputError(
                _dotted(keys),
                f"{here} is a value, not a table: nothing to set under it (must be {here}=VALUE)",
            )
        child = node.setdefault(key, {})
        if not isinstance(child, dict):
            raise InputError(here, f"{_show(child)} is not a table: cannot set {_dotted(keys)}")
        node, model = child, sub


def load_case(
    case: str,
    config: str | os.PathLike | Sequence[str | os.PathLike] | None = None,
    overrides: Sequence[str] = (),
) -> BiasExtensionCase:
    """The validated case: defaults of ``CASES[case]``, then the file, then each ``--set``.

    ``config`` is a TOML file, or a sequence of them merged in order (later keys win); the
    top-level ``case`` key of each, if any, must equal ``case``. ``overrides`` are
    ``KEY=VALUE`` strings (:func:`parse_set`) applied in order. Raises one InputError for
    any bad input, naming the dotted field.
    """
    cls = _case_class(case)
    data: dict[str, Any] = {}
    files = [config] if isinstance(config, str | os.PathLike) else list(config or [])
    track = _Changes(cls, TOW_FIT_KEYS + SIZE_KEYS)
    for path in files:
        content = read_toml(path)
        if "case" in content:
            _check_case_name(case, content["case"], os.fspath(path))
        _merge(data, content)
        track.note(data)
    for item in overrides:
        keys, value = parse_set(item)
        if keys == ["case"]:
            _check_case_name(case, value, f"--set {item}")
        _apply(cls, data, keys, value)
        track.note(data)
    token = _GIVEN.set(tuple(track.order))
    try:
        return cls.model_validate(data)
    finally:
        _GIVEN.reset(token)


class _Changes:
    """Which of ``keys`` (dotted) the sources of a case changed, in order: a source
    that gives a key the value it already had (a shipped case file writing out the
    defaults) does not count; the keys one source changes are taken in the order of
    ``keys``. Values that are not plain numbers are compared as they are; the schema
    refuses a bad one afterwards. Keys the case's schema does not have are left out."""

    def __init__(self, cls: type[BaseModel], keys: Sequence[str]):
        self.value: dict[str, object] = {}
        for key in keys:
            try:
                self.value[key] = _schema_default(cls, key.split("."))
            except (KeyError, AttributeError):  # a case without that section or key
                continue
        self.keys = tuple(self.value)
        self.order: list[str] = []

    def note(self, data: Mapping) -> None:
        for key in self.keys:
            node: Any = data
            for part in key.split("."):
                node = node.get(part, _MISSING) if isinstance(node, Mapping) else _MISSING
            if node is _MISSING or _same(node, self.value[key]):
                continue
            self.value[key] = node
            if key in self.order:
                self.order.remove(key)
            self.order.append(key)


_MISSING = object()


def _same(a: object, b: object) -> bool:
    try:
        return bool(a == b)
    except Exception:  # pragma: no cover - an exotic value: counted as a change
        return False


def _schema_default(cls: type[BaseModel], keys: Sequence[str]) -> object:
    """The schema default of the dotted field ``keys`` of ``cls``."""
    node: Any = cls
    for key in keys:
        info = (node if isinstance(node, type) else type(node)).model_fields[key]
        node = info.default_factory() if info.default_factory is not None else info.default
    return node


def _plain(model: BaseModel, keep_none: bool) -> dict[str, Any]:
    """Fields in schema order as plain Python values (tables, lists, scalars)."""
    unused = model._unused() if isinstance(model, _Model) else set()
    out: dict[str, Any] = {}
    for name in type(model).model_fields:
        if name in unused:
            continue
        v = getattr(model, name)
        if isinstance(v, BaseModel):
            v = _plain(v, keep_none)
        elif isinstance(v, tuple | list):
            v = list(v)
        elif isinstance(v, Mapping):
            v = dict(v)
        if v is None and not keep_none:
            continue
        out[name] = v
    return out


def case_to_dict(model: BaseModel) -> dict[str, Any]:
    """The resolved case (or section) as a JSON-serialisable dict (for summary.json).

    Same content as :func:`case_to_toml`: unset optional angles are ``None``, a threshold
    set by an angle is left out (see :meth:`BiasExtensionCase.medium_parameters` for the
    values in use). Non-finite floats (refused by the schema anyway) become ``None``.
    """

    def finite(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: finite(x) for k, x in v.items()}
        if isinstance(v, list):
            return [finite(x) for x in v]
        return v

    return finite(_plain(model, keep_none=True))


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _toml_string(s: str) -> str:
    out = ['"']
    for ch in s:
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def _toml_key(k: str) -> str:
    return k if _BARE_KEY.fullmatch(k) else _toml_string(k)


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)  # round-trips exactly; TOML spells inf and nan the same way
    if isinstance(v, str):
        return _toml_string(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return (
            "{" + ", ".join(f"{_toml_key(str(k))} = {_toml_value(x)}" for k, x in v.items()) + "}"
        )
    raise TypeError(f"no TOML form for {type(v).__name__}")


def _emit(lines: list[str], path: list[str], table: Mapping[str, Any]) -> None:
    for k, v in table.items():
        if not isinstance(v, Mapping):
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    for k, v in table.items():
        if isinstance(v, Mapping):
            lines.append("")
            lines.append("[" + ".".join(_toml_key(p) for p in [*path, k]) + "]")
            _emit(lines, [*path, k], v)


def case_to_toml(case_model: BaseModel) -> str:
    """The resolved case as TOML text; ``load_case`` of that text gives an equal model."""
    name = getattr(case_model, "case", None)
    lines = [
        f"# dolfinx_preform case{' ' + repr(name) if name else ''}, resolved "
        "(units: inch, lbf, s, psi; angles in degrees)"
    ]
    _emit(lines, [], _plain(case_model, keep_none=False))
    return "\n".join(lines) + "\n"
