"""Load-step studies: sweep settings over a case, one run directory per member.

A study is a base case (a case name, an optional case file, base settings) and swept
parameters (dotted keys of the case, each with a list of values), combined as a full
grid (``mode = "grid"``, the default) or member by member (``mode = "zip"``, equally
long lists). Running it into ``OUT`` writes::

    OUT/study.toml          the study's definition (a re-run must match it)
    OUT/members/m000/ ...   one run directory per member (history.csv, summary.json, ...)
    OUT/study.csv           every member's history in one table: member, the swept
                            parameters, status, then the history columns
    OUT/study.json          the members: settings, status, reason, final load and force
    OUT/study.png           force and centre half fiber angle against elongation, all
                            members, with the pin-jointed theory (the case's
                            ``study_plot`` in the registry)

A study can be interrupted (Ctrl-C, kill) and run again into the same ``OUT``: members
whose run directory holds a ``summary.json`` (completed, limit or failed: a finished run)
are read back, not recomputed; a member cut short (no summary.json) is run again from
scratch. Units: inch, lbf, s, psi; angles in degrees; elongations as fractions of L.

Study file (``preform study STUDY.toml``)::

    case = "bias-extension"        # a registered case (default bias-extension)
    config = "my_case.toml"        # optional case file, relative to the study file
    mode = "grid"                  # or "zip"

    [set]                          # base settings, applied to every member
    "mesh.cell" = "1/3"
    "loading.max_elongation" = 0.2

    [parameters]                   # swept: dotted key -> list of values
    "medium.E1" = [5.0, 10.0, 20.0]
    "medium.stage2_half_angle" = [28.0, 26.8]

Dotted keys may also be written as TOML tables (``[parameters.medium]`` ``E1 = [...]``).
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import os
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field

from .config import _Model, _show
from .exceptions import InputError

__all__ = ["Member", "Study", "StudyConfig", "StudyResult"]

STUDY_FILE = "study.toml"
TABLE_FILE = "study.csv"
MEMBERS_FILE = "study.json"
PLOT_FILE = "study.png"


def _flatten(table: Mapping, prefix: str = "") -> dict[str, Any]:
    """``{"medium": {"E1": [..]}}`` -> ``{"medium.E1": [..]}`` (leaves: non-tables)."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, Mapping) and not key.endswith("petsc_options"):
            out |= _flatten(v, key)
        else:
            out[key] = v
    return out


def _is_list(v: Any) -> bool:
    return isinstance(v, Sequence | np.ndarray) and not isinstance(v, str | bytes)


class StudyConfig(_Model):
    """A study definition (the TOML file's keys); see the module docstring."""

    _section: ClassVar[str] = ""

    case: str = Field("bias-extension", strict=True, description="the case swept over")
    config: str | None = Field(None, strict=True, description="case file")
    mode: Literal["grid", "zip"] = Field("grid", description="how the parameters combine")
    set: dict[str, Any] = Field(default_factory=dict, description="base settings")
    parameters: dict[str, list[Any]] = Field(description="swept settings: key -> values")


@dataclass(frozen=True)
class Member:
    """One member: its id (``m000``), the swept settings, and all its overrides."""

    id: str
    settings: dict[str, Any]
    overrides: tuple[str, ...]


@dataclass
class StudyResult:
    """What :meth:`Study.run` did: the table, the plot, each member's run and status."""

    directory: Path
    members: list[dict[str, Any]] = field(default_factory=list)
    ran: list[str] = field(default_factory=list)
    reused: list[str] = field(default_factory=list)

    @property
    def table_path(self) -> Path:
        return self.directory / TABLE_FILE

    @property
    def plot_path(self) -> Path:
        return self.directory / PLOT_FILE

    @property
    def table(self) -> dict[str, np.ndarray]:
        """``study.csv`` as column -> array (numbers as floats, the rest as str)."""
        from .results import read_history

        return read_history(self.table_path)

    @property
    def completed(self) -> bool:
        return all(m["status"] == "completed" for m in self.members)


class Study:
    """A load-step study over a case (see the module docstring).

    Args:
        case: registered case name.
        parameters: dotted key -> list of values (e.g. ``{"medium.E1": [5, 10, 20]}``).
        settings: base settings for every member (dotted key -> value).
        config: a TOML case file merged over the case's shipped defaults.
        mode: ``"grid"`` (every combination) or ``"zip"`` (the i-th values together).

    Every member's case is built and validated on construction, so a bad key or value is
    one InputError before anything runs.
    """

    def __init__(
        self,
        case: str = "bias-extension",
        parameters: Mapping[str, Sequence[Any]] | None = None,
        *,
        settings: Mapping[str, Any] | None = None,
        config: str | os.PathLike | None = None,
        mode: str = "grid",
    ):
        from .api import _python  # numpy values as Python ones (TOML, CSV)

        definition = StudyConfig(
            case=case,
            config=None if config is None else os.fspath(config),
            mode=mode,
            set=_flatten({k: _python(v) for k, v in (settings or {}).items()}),
            parameters=_flatten(
                {
                    k: _python(list(v)) if _is_list(v) else _python(v)
                    for k, v in (parameters or {}).items()
                }
            ),
        )
        self._setup(definition)

    @classmethod
    def from_toml(cls, path: str | os.PathLike) -> Study:
        """A study from its TOML file; ``config`` is taken relative to the file."""
        from .config import read_toml

        data = read_toml(path)
        data = {
            k: (_flatten(v) if k in ("set", "parameters") and isinstance(v, Mapping) else v)
            for k, v in data.items()
        }
        definition = StudyConfig.model_validate(data)
        if definition.config is not None:
            cfg = Path(definition.config)
            if not cfg.is_absolute():
                cfg = Path(path).resolve().parent / cfg
            definition = definition.model_copy(update={"config": os.fspath(cfg)})
        self = cls.__new__(cls)
        self._setup(definition)
        return self

    def _setup(self, definition: StudyConfig) -> None:
        from .api import setting
        from .cases.registry import case_entry, resolve_case

        self.definition = definition
        case_entry(definition.case)
        params = definition.parameters
        if not params:
            raise InputError("parameters", "empty: must give at least one key = [values]")
        for key, values in params.items():
            if not values:
                raise InputError(f"parameters.{key}", "[] is empty: must list at least one value")
        keys = list(params)
        if definition.mode == "zip":
            sizes = {len(v) for v in params.values()}
            if len(sizes) > 1:
                raise InputError(
                    "parameters",
                    f"lists of lengths {sorted(sizes)}: must be equally long with mode = zip",
                )
            combos = list(zip(*params.values(), strict=True))
        else:
            combos = list(itertools.product(*params.values()))
        base = [setting(k, v) for k, v in definition.set.items()]
        self.keys = keys
        self.members: list[Member] = []
        self.cases = []
        for n, combo in enumerate(combos):
            mid = f"m{n:03d}"
            values = dict(zip(keys, combo, strict=True))
            overrides = (*base, *(setting(k, v) for k, v in values.items()))
            try:
                case = resolve_case(definition.case, definition.config, overrides)
            except InputError as e:
                where = ", ".join(f"{k} = {_show(v)}" for k, v in values.items())
                raise InputError(e.field, f"{e.message} (study member {mid}: {where})") from None
            self.members.append(Member(mid, values, overrides))
            self.cases.append(case)

    def __len__(self) -> int:
        return len(self.members)

    def to_toml(self) -> str:
        """The definition as TOML (written to ``OUT/study.toml``)."""
        from .config import _toml_key, _toml_value

        d = self.definition
        lines = [
            "# dolfinx_preform load-step study (units: inch, lbf, s, psi; angles in degrees)",
            f"case = {_toml_value(d.case)}",
        ]
        if d.config is not None:
            lines.append(f"config = {_toml_value(d.config)}")
        lines += [f"mode = {_toml_value(d.mode)}", "", "[set]"]
        lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in d.set.items()]
        lines += ["", "[parameters]"]
        lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in d.parameters.items()]
        return "\n".join(lines) + "\n"

    # -- running ---------------------------------------------------------------------------
    def run(self, out: str | os.PathLike, comm=None, *, progress: bool = False) -> StudyResult:
        """Run (or resume) the study into ``out``; see the module docstring. Collective."""
        from .cases.registry import run_function
        from .config import case_to_toml
        from .progress import Progress, progress_wanted
        from .results import _on_rank0

        if comm is None:
            from mpi4py import MPI

            comm = MPI.COMM_WORLD
        out = Path(out)
        text = self.to_toml()
        _on_rank0(comm, lambda: self._prepare(out, text))
        result = StudyResult(out)
        with Progress(progress_wanted(not progress, comm)) as bar:
            advance = bar.counter("study", len(self.members))
            for member, case in zip(self.members, self.cases, strict=True):
                run_dir = out / "members" / member.id
                planned = case_to_toml(case)
                finished = _on_rank0(comm, lambda d=run_dir, p=planned: _member_state(d, p))
                if finished:
                    result.reused.append(member.id)
                else:
                    on_step = bar.run_task(member.id, case.loading.max_elongation)
                    run_function(case)(case, run_dir, comm, on_step=on_step)
                    result.ran.append(member.id)
                comm.barrier()
                result.members.append(_record(member, run_dir))
                _on_rank0(comm, lambda: self._write_outputs(out, result))
                advance(f"{member.id}: {result.members[-1]['status']}")
        return result

    def _prepare(self, out: Path, text: str) -> None:
        if out.exists() and not out.is_dir():
            raise InputError("out", f"{out} is not a directory: must be a new directory")
        old = out / STUDY_FILE
        if old.is_file():
            if old.read_text() != text:
                raise InputError(
                    "out",
                    f"{out} holds a different study ({STUDY_FILE} differs): must be a new "
                    "directory or the same study to resume it",
                )
        elif out.is_dir() and any(out.iterdir()):
            raise InputError("out", f"{out} is not empty: must be a new or empty directory")
        (out / "members").mkdir(parents=True, exist_ok=True)
        old.write_text(text)

    def _write_outputs(self, out: Path, result: StudyResult) -> None:
        from .results import write_json_atomic

        self._write_table(out / TABLE_FILE, result.members)
        write_json_atomic(
            out / MEMBERS_FILE,
            {
                "case": self.definition.case,
                "mode": self.definition.mode,
                "parameters": self.keys,
                "members": result.members,
                "units": {"length": "in", "force": "lbf", "angle": "deg"},
            },
            None,
        )
        from .cases.registry import case_entry

        draw = case_entry(self.definition.case).study_plot_function()
        if draw is not None:
            draw({m["id"]: m for m in result.members}, self, out / PLOT_FILE)

    def _write_table(self, path: Path, members: list[dict]) -> None:
        rows: list[list[str]] = []
        header: list[str] | None = None
        for m in members:
            raw = (Path(m["run_dir"]) / "history.csv").read_text()
            if not raw.endswith("\n"):  # a last line cut short by a kill
                raw = raw[: raw.rfind("\n") + 1]
            lines = [r for r in csv.reader(io.StringIO(raw)) if r]
            if not lines:
                continue
            if header is None:
                header = ["member", *self.keys, "status", *lines[0]]
            fixed = [m["id"], *(_plain_cell(m["settings"][k]) for k in self.keys), m["status"]]
            rows += [fixed + r for r in lines[1:]]
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(header or ["member", *self.keys, "status"])
        w.writerows(rows)
        from .results import write_bytes_atomic

        write_bytes_atomic(path, buf.getvalue().encode("utf-8"))


def _plain_cell(v: Any) -> str:
    if isinstance(v, bool):
        return str(int(v))
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _member_state(run_dir: Path, planned: str) -> bool:
    """True if ``run_dir`` holds this member's finished run; removes a run cut short."""
    if not run_dir.exists():
        return False
    case_file = run_dir / "case.toml"
    if case_file.is_file() and case_file.read_text() != planned:
        raise InputError(
            "out",
            f"{run_dir} was run with a different case: must be a new directory or the "
            "same study to resume it",
        )
    if (run_dir / "summary.json").is_file():
        return True
    shutil.rmtree(run_dir)  # interrupted: its rows are redone from scratch
    return False


def _record(member: Member, run_dir: Path) -> dict[str, Any]:
    summary_path = run_dir / "summary.json"
    s = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    return {
        "id": member.id,
        "settings": member.settings,
        "run_dir": os.fspath(run_dir),
        "status": s.get("status", "interrupted"),
        "reason": s.get("reason", ""),
        "final_elongation": s.get("final_elongation"),
        "final_force": s.get("final_force"),
        "steps": s.get("steps"),
        "wall_time": s.get("wall_time"),
    }
