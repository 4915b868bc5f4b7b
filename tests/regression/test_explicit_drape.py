"""The explicit drape (``preform run drape --solver explicit``) and the implicit drape
against its shallow-drape reference in tests/reference/ (issue 5). Serially and under
``mpiexec -n 2``.

The reference (``python -m dolfinx_preform.references``; see
``dolfinx_preform/references_drape.py`` for why it is made at mass scale 0.0001 and with
the thesis shells' bending stiffness 3.4e-6 lbf·in) is the explicit run of the reduced
drape of CI (cell 1/2 in to 0.2 in); the implicit run of the same case runs here and is
compared: punch force within 3 % (relative L2 over the common range), pole half angle
within 0.5°, shape within 2 % of the penetration (largest nodal distance at 0.1 and
0.2 in), the issue's tolerances. Measured: force 1.1 %, pole half angle 6e-5°, shape
0.80 % at 0.1 in and 0.70 % at 0.2 in."""

import json

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_preform.cases.drape import HISTORY_COLUMNS, Drape
from dolfinx_preform.cases.drape_explicit import DRAPE_ENERGY_COLUMNS, ExplicitDrape
from dolfinx_preform.cli import main
from dolfinx_preform.config import load_case
from dolfinx_preform.post.shear_profile import PROFILE_COLUMNS
from dolfinx_preform.post.wrinkles import read_levels
from dolfinx_preform.references import ANGLE_TOLERANCE, FORCE_TOLERANCE, REFERENCE_DIR
from dolfinx_preform.references_drape import (
    DRAPE_REFERENCES,
    SHAPE_TOLERANCE,
    compare_drape,
    node_table,
    read_drape_reference,
    read_shape,
    shape_path,
)
from dolfinx_preform.results import read_history

#: A very short explicit drape: cell 1/2 in, to 0.005 in at the case's own mass (1638
#: time steps of 3.05e-6 s).
SHORT = {
    "mesh.cell": "0.5",
    "loading.max_penetration": "0.005",
    "loading.output_levels": "[0.0025]",
}


def _case(sets, **extra):
    return load_case("drape", overrides=[f"{k}={v}" for k, v in {**sets, **extra}.items()])


@pytest.fixture(scope="module", params=sorted(DRAPE_REFERENCES))
def comparison(request):
    """The implicit run of a reference's case against the reference."""
    ref = DRAPE_REFERENCES[request.param]
    path = REFERENCE_DIR / f"{ref.name}.csv"
    cols, prov = read_drape_reference(path)
    assert prov["case_overrides"] == ref.overrides(explicit=False)
    ref_shapes = read_shape(shape_path(path))
    assert sorted(ref_shapes) == sorted(ref.shape_levels)
    run = Drape(ref.load(explicit=False), MPI.COMM_WORLD)
    shapes = {}

    def on_step(row, milestone, newton):
        for level in ref.shape_levels:
            if abs(row["penetration"] - level) < 1e-9:
                shapes[level] = node_table(*run.gathered_nodes())

    out = run.run(on_step=on_step)
    assert out.status == "completed", out.reason
    c = compare_drape(out.history, cols, shapes, ref_shapes)
    assert c.common_end == pytest.approx(ref.case["loading.max_penetration"])
    assert set(c.shape) == set(ref.shape_levels)
    return c


def test_implicit_drape_pole_angle_matches_the_reference(comparison):
    assert comparison.angle_max_diff < ANGLE_TOLERANCE, comparison


def test_implicit_drape_punch_force_matches_the_reference(comparison):
    assert comparison.force_rel_l2 < FORCE_TOLERANCE, comparison


def test_implicit_drape_shape_matches_the_reference(comparison):
    assert comparison.shape_max < SHAPE_TOLERANCE, comparison


@pytest.mark.parametrize("name", sorted(DRAPE_REFERENCES))
def test_drape_reference_files_carry_their_provenance(name):
    path = REFERENCE_DIR / f"{name}.csv"
    cols, prov = read_drape_reference(path)
    for p in (path, shape_path(path)):
        text = p.read_text()
        assert "# command: python -m dolfinx_preform.references" in text
        assert "# package version: " in text and "date: " in text
    for key in ("command", "package_version", "date", "case_overrides", "explicit", "status"):
        assert key in prov
    assert prov["status"] == "completed"
    assert cols["penetration"][-1] == pytest.approx(prov["final_penetration"], rel=1e-12)
    assert np.all(np.diff(cols["penetration"]) > 0)
    # the explicit energy balance W = U + K + D − R (R: the kinetic energy the selective
    # mass's refreshes add without work, booked by the integrator); measured in the
    # reference (regenerated with R booked, the same trajectory to the last digit): 0.20 %
    # at most at its rows, 1.10 % at most over every check (every 50 time steps; 0.26 % and
    # 1.07 % before R was booked). At mass scale 0.01 the refreshes were 98 % of that
    # run's 1.1 % gap, which halving the step did not change; booked, the run balances to
    # 6.5e-4 (the lumped mass: 7e-5, benchmarks/explicit_drape_convergence.py). At the
    # reference's 1e-4 they are not the cause, and what is left there is not yet found.
    # The earlier reference (no bending, mass scale 0.0003) had 0.28 % over every check.
    assert np.max(cols["balance_error"]) < 1e-2
    assert prov["max_energy_balance_error"] < 2e-2


def test_explicit_drape_holds_the_symmetry_constraints_and_agrees_in_parallel():
    """The centre node stays fixed in plane, the diagonal node keeps u_x = u_y exactly
    (the constraint on its acceleration), and COMM_SELF and COMM_WORLD give the same
    history (1e-8 relative)."""
    case = _case(SHORT, **{"loading.max_penetration": "0.0025", "loading.output_levels": "[]"})
    histories = {}
    for name, comm in (("self", MPI.COMM_SELF), ("world", MPI.COMM_WORLD)):
        run = ExplicitDrape(case, comm)
        out = run.run()
        assert out.status == "completed", out.reason
        X, u = run.drape.gathered_nodes()
        c = np.array([4.0, 4.0])
        centre = np.flatnonzero(np.linalg.norm(X[:, :2] - c, axis=1) < 1e-9)
        diag = np.flatnonzero(np.linalg.norm(X[:, :2] - (c + 1.0), axis=1) < 1e-9)
        assert np.abs(u[centre, :2]).max() == 0.0
        assert abs(u[diag, 0] - u[diag, 1]).max() <= 1e-15 * max(np.abs(u).max(), 1e-300)
        assert abs(u[diag, 0]).max() > 0.0  # it moves: the constraint is not a fixity
        histories[name] = out.history
    a, b = histories["self"], histories["world"]
    assert [r["step"] for r in a] == [r["step"] for r in b]
    for col in ("punch_force", "punch_work", "kinetic_energy", "drawin_edge"):
        x = np.array([r[col] for r in a])
        y = np.array([r[col] for r in b])
        np.testing.assert_allclose(y, x, rtol=1e-8, atol=1e-14, err_msg=col)


def test_preform_run_drape_explicit_writes_its_results(shared_tmp):
    out = shared_tmp / "drape-explicit"
    sets = [a for k, v in SHORT.items() for a in ("--set", f"{k}={v}")]
    rc = main(["run", "drape", "--solver", "explicit", "--out", str(out), "--quiet", *sets])
    assert rc == 0
    hist = read_history(out / "history.csv")
    assert list(hist) == HISTORY_COLUMNS
    assert hist["penetration"][-1] == pytest.approx(0.005)
    assert np.all(hist["newton_iterations"] == 0)
    energy = read_history(out / "energy.csv")
    assert list(energy) == DRAPE_ENERGY_COLUMNS
    assert np.all(energy["punch_work"] >= 0)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    assert summary["parameters"]["solver"]["method"] == "explicit"
    qs = summary["explicit"]["quasi_static"]
    # at the case's own mass and speed the drape is dynamic: reported, not enforced
    assert qs["enforced"] is False and qs["passed"] is False
    assert summary["explicit"]["max_energy_balance_error"] < 1e-2
    assert (out / "fields").is_dir() and (out / "case.toml").is_file()
    levels = read_levels(out)  # the state at the output levels, as the implicit run's
    assert list(levels["penetration"]) == pytest.approx([0.0025, 0.005])
    # and the shear profiles' report: at 0.005 in no crossing touches the punch all
    # round yet, so the CSV is its header and each level's lines count none
    assert (out / "shear_profile.csv").read_text().splitlines() == [",".join(PROFILE_COLUMNS)]
    report = summary["shear_vs_pin_jointed"]
    assert [r["penetration"] for r in report] == pytest.approx([0.0025, 0.005])
    assert all(r[line]["crossings"] == 0 for r in report for line in ("axis", "diagonal", "all"))


def test_explicit_drape_can_enforce_the_quasi_static_check(shared_tmp):
    """With explicit.enforce_quasi_static the dynamic drape fails (exit 1) and keeps the
    rows it wrote."""
    out = shared_tmp / "drape-explicit-qs"
    sets = [a for k, v in SHORT.items() for a in ("--set", f"{k}={v}")]
    qs = ["--set", "explicit.enforce_quasi_static=true"]
    rc = main(["run", "drape", "--solver", "explicit", "--out", str(out), "--quiet", *sets, *qs])
    assert rc == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "not quasi-static" in summary["reason"]


def test_explicit_drape_refuses_the_slip_rate_friction(shared_tmp, capsys):
    """The explicit drape's friction is the stick-slip return mapping; the slip-rate law
    (regularised over a load step's time) is refused in one line naming the key."""
    out = shared_tmp / "drape-explicit-friction"
    friction = ["--set", "tools.friction=0.2", "--set", "tools.friction_law=slip_rate"]
    rc = main(["run", "drape", "--solver", "explicit", "--out", str(out), "--quiet", *friction])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    if MPI.COMM_WORLD.rank == 0:
        assert len(err) == 1 and "tools.friction_law" in err[0] and "stick_slip" in err[0]
    assert not out.exists()


def test_explicit_drape_contact_step_counts_both_plates_and_the_stick():
    """The contact's stable step 2 √(m / (k_i a)) (``_contact_step``): a blank pressed
    between the holder plates touches both (k_i = 2 k: the step falls by √2), and
    friction μ adds its stick μ k a g / s_e at twice the deepest penetration g = p / k
    and the normal force's coupling μ k a (k_i = 2 k (1 + μ (1 + 2 g / s_e))). The run's
    step takes the tows', the membrane's, the contact's and the bending's together:
    1 / √(Σ 1 / dt²), so it is shorter than each."""
    import math

    from dolfinx_preform.cases.drape_explicit import combined_step

    sets = {**SHORT, "loading.mass_scale": "0.01", "explicit.mass": "selective"}
    free = ExplicitDrape(_case(sets), MPI.COMM_WORLD)
    pressed = ExplicitDrape(_case(sets, **{"tools.holder_pressure": "0.05"}), MPI.COMM_WORLD)
    mu, p = 0.3, 0.05
    rough = ExplicitDrape(
        _case(sets, **{"tools.holder_pressure": str(p), "tools.friction": str(mu)}),
        MPI.COMM_WORLD,
    )
    assert pressed.contact_dt == pytest.approx(free.contact_dt / math.sqrt(2.0), rel=1e-12)
    c = rough.drape.contact
    factor = 2.0 * (1.0 + mu * (1.0 + 2.0 * (p / c.k) / c.s_e))
    assert rough.contact_dt == pytest.approx(free.contact_dt / math.sqrt(factor), rel=1e-9)
    for run in (free, pressed, rough):
        e = run.elements
        steps = (e.safety * e.tow, e.safety * e.membrane, run.contact_dt, run.bending_dt)
        assert run.dt == pytest.approx(combined_step(*steps), rel=1e-12)
        assert run.dt < min(steps)


def test_an_unstable_explicit_drape_stops_and_keeps_its_rows(shared_tmp, monkeypatch):
    """A kinetic energy above KINETIC_BOUND times the punch work can only come from the
    integration (the blank starts at rest, the plates do no work): the run stops as
    ``failed`` with "unstable", and keeps the rows it wrote. Forced here by a step 1.15
    times the stable one, 1.03 times the taut tows' critical step (measured: stopped at
    the second check, step 100, with K = 0.415 lbf·in against W = 8.7e-7 lbf·in; at
    2.5 times the values overflow before the first check, "non-finite values")."""
    from dolfinx_preform.cases import drape_explicit

    real = drape_explicit.combined_step
    monkeypatch.setattr(drape_explicit, "combined_step", lambda *s: 1.15 * real(*s))
    out = shared_tmp / "drape-explicit-unstable"
    sets = {
        **SHORT,
        "tows.compression_ratio": "1",  # EA at any strain (slack tows have none at rest)
        "loading.max_penetration": "0.02",
        "explicit.row_interval": "0.0001",
    }
    argv = [a for k, v in sets.items() for a in ("--set", f"{k}={v}")]
    rc = main(["run", "drape", "--solver", "explicit", "--out", str(out), "--quiet", *argv])
    assert rc == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "unstable" in summary["reason"]
    hist = read_history(out / "history.csv")
    assert 0 < len(hist["step"]) and hist["penetration"][-1] < 0.02


def test_explicit_drape_bending_step_bounds_the_flexural_frequency():
    """With ``medium.bending_stiffness`` the stable step includes the blank's bending:
    2 / ω̂ with ω̂² the Gershgorin bound max_i Σ_j |K_ij| / m_i of the hinge tangent K at
    the flat start. On COMM_SELF (dense generalised eigenvalues of K and the lumped mass,
    cell 1/2 in) the bound is above the largest eigenvalue and within a factor of 8 of it
    (measured 4.9 on ω², so the step is 2.2 times shorter than it need be: the price of a
    bound; at the fabric's D the contact's step is 400 times shorter still); the bending
    step scales as 1/√D. Without bending it is inf."""
    import math

    import dolfinx.fem as fem
    import dolfinx.fem.petsc as fem_petsc
    import scipy.linalg
    import ufl

    sets = {**SHORT, "loading.mass_scale": "0.0003", "explicit.mass": "selective"}
    steps = {}
    for D in (1e-5, 4e-5):
        run = ExplicitDrape(_case(sets, **{"medium.bending_stiffness": D}), MPI.COMM_SELF)
        steps[D] = run.bending_dt
        d = run.drape
        V, u = d.system.Vs, d.system.u
        res = d.bending.residual(u, ufl.TestFunction(V))
        K = fem_petsc.assemble_matrix(fem.form(ufl.derivative(res, u, ufl.TrialFunction(V))))
        K.assemble()
        Kd = K.convert("dense")
        K_dense = Kd.getDenseArray().copy()  # a view of Kd's memory without the copy
        Kd.destroy()
        K.destroy()
        m = run.lumped.function.x.array[: K_dense.shape[0]]
        lam = scipy.linalg.eigh(K_dense, np.diag(m), eigvals_only=True)[-1]
        bound = (2.0 * run.settings.safety / run.bending_dt) ** 2
        assert lam <= bound * (1 + 1e-9) and bound < 8.0 * lam, (lam, bound)
        assert run.dt <= run.bending_dt
    assert steps[4e-5] == pytest.approx(steps[1e-5] / 2.0, rel=1e-9)
    plain = ExplicitDrape(_case(sets), MPI.COMM_SELF)
    assert math.isinf(plain.bending_dt)


def test_the_explicit_drape_of_an_implicit_case_runs_free():
    """The tests and the reference generator build the explicit drape from the implicit
    case's keys, where a square blank imposes the symmetry by default: the explicit
    drape drops that default (its mass matrix is diagonal: it cannot tie node pairs) and
    refuses the key set true, in one line naming it."""
    from dolfinx_preform.exceptions import InputError

    sets = {"mesh.cell": "0.5", "loading.max_penetration": "0.01"}
    case = _case(sets)
    assert case.solver.impose_symmetry  # the implicit default
    run = ExplicitDrape(case, MPI.COMM_WORLD)
    assert run.case.solver.impose_symmetry is False
    assert run.drape.reduction is None and run.drape.tie is None
    assert case.solver.impose_symmetry  # the caller's case is left as it was
    with pytest.raises(InputError, match=r"solver\.impose_symmetry: true: the explicit"):
        ExplicitDrape(_case(sets, **{"solver.impose_symmetry": "true"}), MPI.COMM_WORLD)
