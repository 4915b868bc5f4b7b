"""The Mooney–Rivlin membrane law against the closed-form homogeneous stretches."""

import math

import numpy as np
import pytest
import ufl
from mpi4py import MPI

from dolfinx_preform.cases.unit_cell_study import build_preform
from dolfinx_preform.exceptions import InputError
from dolfinx_preform.geometry.checkerboard import CheckerboardSpec
from dolfinx_preform.materials.mooney_rivlin import (
    THESIS_TUNED,
    MooneyRivlin,
    MooneyRivlinParameters,
    plane_stress_cauchy,
)

import dolfinx.fem as fem  # isort: skip
import dolfinx.fem.petsc as fem_petsc  # isort: skip

LAWS = [
    MooneyRivlinParameters(),  # two-term
    MooneyRivlinParameters(C10=1.0, C01=0.3, C11=0.2, C20=0.5, C30=2.0),  # all five terms
    THESIS_TUNED,
]


@pytest.fixture(scope="module")
def square():
    """A 1 × 1 in membrane of 2 × 2 quads in z = 0 (in 3D)."""
    return build_preform(CheckerboardSpec(1.0, 1.0, 0.5), MPI.COMM_WORLD).membrane


def _edge_forces(mesh, p, l1, l2):
    """Total internal forces (lbf) along x on the edge x = 1 and along y on y = 1 for the
    homogeneous stretch u = ((λ1 − 1) x, (λ2 − 1) y, 0)."""
    V = fem.functionspace(mesh, ("Lagrange", 1, (3,)))
    u = fem.Function(V)
    u.interpolate(lambda X: np.stack([(l1 - 1) * X[0], (l2 - 1) * X[1], 0 * X[2]]))
    law = MooneyRivlin(mesh, p)
    F = fem_petsc.assemble_vector(fem.form(law.residual(u, ufl.TestFunction(V))))
    F.ghostUpdate(addv=2, mode=1)  # ADD, REVERSE
    n_owned = V.dofmap.index_map.size_local
    out = []
    for axis in (0, 1):
        blocks = fem.locate_dofs_geometrical(V, lambda X, a=axis: np.isclose(X[a], 1.0))
        blocks = blocks[blocks < n_owned]
        out.append(mesh.comm.allreduce(float(F.array_r[3 * blocks + axis].sum())))
    F.destroy()
    return out


@pytest.mark.parametrize("p", LAWS, ids=["two-term", "five-term", "thesis-tuned"])
@pytest.mark.parametrize(("l1", "l2"), [(1.3, 0.8), (1.1, 1.2), (0.9, 0.95), (1.5, 0.5)])
def test_biaxial_stretch_matches_closed_form(square, p, l1, l2):
    fx, fy = _edge_forces(square, p, l1, l2)
    s11, s22 = plane_stress_cauchy(p, l1, l2)
    l3 = 1.0 / (l1 * l2)
    # force = σ × current section: σ11 · (λ2 · 1 in) · (λ3 · t0)
    np.testing.assert_allclose(fx, s11 * l2 * l3 * p.thickness, rtol=1e-10)
    np.testing.assert_allclose(fy, s22 * l1 * l3 * p.thickness, rtol=1e-10)


@pytest.mark.parametrize("p", LAWS, ids=["two-term", "five-term", "thesis-tuned"])
def test_uniaxial_stretch_leaves_the_free_edge_unloaded(square, p):
    # incompressible uniaxial tension: λ2 = λ3 = 1/√λ1, σ22 = 0
    lam = 1.4
    fx, fy = _edge_forces(square, p, lam, 1.0 / math.sqrt(lam))
    assert abs(fy) < 1e-12 * abs(fx)
    # small strain: the nominal stress is E ε with E = 6 (C10 + C01) (E = 3 G)
    eps = 1e-6
    fx, _ = _edge_forces(square, p, 1.0 + eps, 1.0 / math.sqrt(1.0 + eps))
    np.testing.assert_allclose(fx / p.thickness / eps, 6.0 * (p.C10 + p.C01), rtol=1e-5)


def test_closed_form_uniaxial_textbook():
    # Treloar's uniaxial result for the two-term law: σ = 2 (λ² − 1/λ)(C10 + C01/λ)
    p = MooneyRivlinParameters(C10=1.2, C01=0.4)
    lam = 1.7
    s11, s22 = plane_stress_cauchy(p, lam, 1.0 / math.sqrt(lam))
    np.testing.assert_allclose(s11, 2 * (lam**2 - 1 / lam) * (1.2 + 0.4 / lam), rtol=1e-13)
    assert abs(s22) < 1e-13


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"C10": -1.0, "C01": 0.5}, "mooney_rivlin.C10"),
        ({"C10": 0.0, "C01": 0.0}, "mooney_rivlin.C10"),
        ({"C30": -1.0}, "mooney_rivlin.C30"),
        ({"C20": float("nan")}, "mooney_rivlin.C20"),
        ({"thickness": 0.0}, "mooney_rivlin.thickness"),
    ],
)
def test_bad_constants(kwargs, field):
    with pytest.raises(InputError) as err:
        MooneyRivlinParameters(**kwargs)
    assert err.value.field == field
