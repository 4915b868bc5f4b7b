"""The coupled truss + membrane system: residual and Jacobian on the membrane dofs.

Unknowns are the membrane's P1 displacement dofs; the tow displacement is u_t = P u_s
(:func:`..coupling.injection_matrix`), so

    F = F_s + Pᵀ F_t,        J = J_s + Pᵀ J_t P.

Pᵀ J_t P couples the two end nodes of each tow segment, which are two corners of one
membrane quad: its sparsity is a subset of J_s's and it is added in place. Dirichlet
conditions are imposed on the membrane dofs: the solution vector carries the prescribed
values, their residual rows read x − g and their Jacobian rows and columns are those of
the identity. Units: lbf (residual), lbf/in (Jacobian).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import ufl
from mpi4py import MPI

from .. import compat
from ..coupling import injection_matrix

from petsc4py import PETSc  # isort: skip
import dolfinx.fem as fem  # isort: skip
import dolfinx.fem.petsc as fem_petsc  # isort: skip

__all__ = [
    "JIT_OPTIONS",
    "LAGGED_TANGENTS",
    "CoupledSystem",
    "CsrAssembly",
    "Dirichlet",
    "TowCsrAssembly",
]

#: C compiler flags of the membrane kernels (the Hencky strain's derivatives make them the
#: costliest part of a Newton iteration), and how long a run waits for another process
#: compiling the same kernel (FFCx's lock in the cache; DOLFINx's default 10 s is about
#: what the drape's shell Jacobian takes to compile on a loaded 2-core machine: 7.5 s
#: measured, a CI run alongside, so two first runs side by side could fail on it).
JIT_OPTIONS = {"cffi_extra_compile_args": ["-O3", "-march=native"], "timeout": 120}

#: Which part of the membrane tangent a Newton solve assembles once, at its first
#: iteration, and reuses for its others (:class:`CoupledSystem`, ``lagged_tangent``):
#: none of it, or the interior-facet (hinge bending) integrals.
LAGGED_TANGENTS = ("none", "bending")


@dataclass
class Dirichlet:
    """Prescribed membrane dofs: local (unblocked) indices and the values per unit load.

    The value at load factor λ is ``offset + λ * rate``.
    """

    dofs: np.ndarray  # local unblocked dof indices (owned and ghost)
    offset: np.ndarray
    rate: np.ndarray


class CsrAssembly:
    """A bilinear form assembled into DOLFINx's own CSR matrix, then copied into the PETSc
    matrix ``J`` (one whose pattern holds the form's, e.g. made from it by
    ``dolfinx.fem.petsc.create_matrix``).

    DOLFINx adds each cell's (or interior facet's) element matrix to its CSR arrays
    directly; ``dolfinx.fem.petsc.assemble_matrix`` calls PETSc's ``MatSetValuesLocal``
    per element instead, which maps the indices and searches the rows each time. The
    owned rows, complete after the CSR's reverse scatter, are inserted into J row by
    row. Measured on the thesis blank's shell tangent (membrane and hinge bending,
    ``benchmarks/jacobian_assembly.py``, quiet machine, medians of 30): 42.8 against
    59.0 ms serially (the bending's interior facets 27.3 against 40.9 ms; a trivial
    interior-facet kernel, the insertion alone, 12.6 against 26.6 ms), 35.4 against
    57.6 ms at two ranks; the same matrix to the bit serially, and to 1e-16 relative at
    two ranks (the ghost rows' sums in another order).

    The CSR's local columns are translated once into global ones (its sparsity's column
    map, which may hold ghosts the function space does not), and the rows go in as J's
    owned rows (``MatSetValues`` per row, global indices; J's owned range must be the
    form's, else ValueError).

    **A lagged part** (``parts = (current, lagged)``, two forms whose sum is ``form``;
    ``current`` may be None): ``lagged`` is assembled at the first :meth:`insert` after
    :meth:`refresh` (or the first of all) and its element sums are kept; every insert
    then starts from them and adds ``current`` (the kept values are the unscattered
    ones, so the one reverse scatter sums both). Used for a modified Newton whose
    soft part (the hinge bending) is assembled once per load-step attempt
    (:class:`CoupledSystem`, ``lagged_tangent``).
    """

    def __init__(self, form, J: PETSc.Mat, parts=None):
        import dolfinx.la as la

        self.form = form
        self.parts = parts
        self._kept: np.ndarray | None = None  # the lagged part's unscattered values
        self.A = A = fem.create_matrix(form, block_mode=la.BlockMode.expanded)
        rows, cols = A.index_map(0), A.index_map(1)
        n = rows.size_local
        if (rows.local_range[0], n) != (J.getOwnershipRange()[0], J.getLocalSize()[0]):
            raise ValueError("CsrAssembly: J's owned rows are not the form's")
        indptr = A.indptr
        self._nnz = nnz = int(indptr[n])
        self._indptr = np.ascontiguousarray(indptr[: n + 1], dtype=PETSc.IntType)
        # global column numbers: J's own local map need not hold them all (on DOLFINx 0.9
        # it is the function space's, while an owned row also couples to the nodes of
        # the other ranks' cells next to it)
        glob = cols.local_to_global(np.arange(cols.size_local + cols.num_ghosts, dtype=np.int32))
        self._indices = np.ascontiguousarray(glob[A.indices[:nnz]], dtype=PETSc.IntType)

    def insert(self, J: PETSc.Mat) -> None:
        """Assemble the form and insert its owned rows into J (the matrix given at
        construction; not assembled after; J's entries outside the form's pattern are
        left as they are)."""
        A = self.A
        if self.parts is None:
            A.data[:] = 0.0
            fem.assemble_matrix(A, self.form)
        else:
            current, lagged = self.parts
            if self._kept is None:
                A.data[:] = 0.0
                fem.assemble_matrix(A, lagged)
                self._kept = A.data.copy()
            else:
                A.data[:] = self._kept
            if current is not None:
                fem.assemble_matrix(A, current)
        A.scatter_reverse()
        J.setValuesCSR(
            self._indptr,
            self._indices,
            A.data[: self._nnz],
            addv=PETSc.InsertMode.INSERT_VALUES,
        )

    def refresh(self) -> None:
        """Assemble the lagged part again at the next :meth:`insert`."""
        self._kept = None


class TowCsrAssembly:
    """The tows' tangent Pᵀ J_t P added into J from DOLFINx's CSR, without J_t as a
    PETSc matrix and without the product.

    P is an injection (:func:`..coupling.injection_matrix`: one 1 per row, a tow dof is
    one membrane dof), so Pᵀ J_t P is J_t with its rows and columns renumbered as
    membrane dofs: each of its entries is one entry of J_t, times 1. The tow form is
    assembled into its CSR (cell by cell, the ghost rows summed into their owners by the
    reverse scatter, the order PETSc's own assembly sums them in), and its owned rows are
    added into J at the membrane rows and columns of their tow dofs (``MatSetValues`` per
    row, global indices; a row owned by another rank goes through PETSc's stash). The
    renumbering is read off P once: its column in each owned row, and for the ghost
    columns the owners' values through a forward scatter.

    Measured on the thesis command to 1.5 in: this replaces J_t's assembly into PETSc,
    the product and J's ``axpy`` (``SNESJacobianEval`` 3.85 → 3.55 s for 956 Jacobians,
    0.3 ms each); the same J to the bit serially (tested: each sum is the same sum in the
    same order) and at two ranks on the drape's meshes (measured; tested to 1e-14).
    """

    def __init__(self, form, P: PETSc.Mat):
        import dolfinx.la as la

        self.form = form
        self.A = A = fem.create_matrix(form, block_mode=la.BlockMode.expanded)
        n = A.index_map(0).size_local
        m0, m1 = P.getOwnershipRange()
        p_indptr, p_cols, _ = P.getValuesCSR()
        ok = m1 - m0 == n and np.array_equal(np.diff(p_indptr), np.ones(m1 - m0, np.int64))
        if not P.getComm().tompi4py().allreduce(ok, op=MPI.LAND):  # every rank raises
            raise ValueError(
                "TowCsrAssembly: P must have the tow form's owned rows, one entry in each"
            )
        # the membrane dof of each CSR column: the owned ones from P's rows, the ghosts
        # from their owners, on the CSR's own column map (it holds more ghosts than Vt's
        # where a rank boundary cuts a tow: the tow mesh has no ghost cells)
        target = la.vector(A.index_map(1), 1)
        target.array[:n] = p_cols
        target.scatter_forward()
        col_of = np.rint(target.array).astype(PETSc.IntType)
        self._nnz = nnz = int(A.indptr[n])
        self._indptr = np.ascontiguousarray(A.indptr[: n + 1], dtype=PETSc.IntType)
        self._indices = np.ascontiguousarray(col_of[A.indices[:nnz]], dtype=PETSc.IntType)
        self._rows = np.ascontiguousarray(p_cols, dtype=PETSc.IntType)

    def add_to(self, J: PETSc.Mat) -> None:
        """Assemble the tow form and add Pᵀ J_t P into J (not assembled after)."""
        A = self.A
        A.data[:] = 0.0
        fem.assemble_matrix(A, self.form)
        A.scatter_reverse()
        J.setValuesIJV(
            self._indptr,
            self._indices,
            A.data[: self._nnz],
            addv=PETSc.InsertMode.ADD_VALUES,
            rowmap=self._rows,
        )


class CoupledSystem:
    """Residual/Jacobian assembly of membrane + tows for the SNES solver.

    Args:
        preform: :class:`~dolfinx_preform.mesh.PreformMesh`.
        medium: the membrane law (``residual(u, v)`` UFL form factory, ``dx``).
        tow_section: :class:`~dolfinx_preform.materials.tow.TowSection`.
        mip: mixed-integration-point tow tangent (see :mod:`..materials.tow`).
        extra_membrane_forms: callables ``(u, v) -> UFL form`` added to the membrane
            residual (contact, stabilisation), differentiated for the tangent.
        lagged_tangent: one of :data:`LAGGED_TANGENTS`. ``"bending"``: the membrane
            tangent's interior-facet integrals (the hinge bending) are assembled at the
            first Jacobian of each Newton solve (:meth:`begin_solve`) and reused for the
            solve's other iterations; the medium's, the tows', the contact's and the
            inertia's parts are always current. The residual is always exact, so a
            converged step solves the same equations to the same tolerance; only the
            iterations on the way may differ (a modified Newton). ``"none"`` (default):
            every part at every iteration.
    """

    def __init__(
        self,
        preform,
        medium_factory,
        tow_section,
        mip: bool = True,
        extra=(),
        tow_compression_ratio: float = 1.0,
        tow_slack_strain: float = 1e-5,
        lagged_tangent: str = "none",
    ):
        from ..materials.tow import TowLaw

        if lagged_tangent not in LAGGED_TANGENTS:
            raise ValueError(
                f"lagged_tangent = {lagged_tangent!r}: must be one of {LAGGED_TANGENTS}"
            )
        self.lagged_tangent = lagged_tangent

        self.preform = preform
        self.Vs = fem.functionspace(preform.membrane, ("Lagrange", 1, (3,)))
        self.Vt = fem.functionspace(preform.tows, ("Lagrange", 1, (3,)))
        self.u = fem.Function(self.Vs, name="displacement")
        self.u_t = fem.Function(self.Vt, name="tow_displacement")
        self.P = injection_matrix(self.Vt, self.Vs, preform.num_nodes)
        self.medium = medium_factory(preform.membrane)
        v, du = ufl.TestFunction(self.Vs), ufl.TrialFunction(self.Vs)
        Fs = self.medium.residual(self.u, v)
        for f in extra:
            Fs = Fs + f(self.u, v)
        self._Fs_ufl = Fs
        self.Fs_form = fem.form(Fs, jit_options=JIT_OPTIONS)
        Js = ufl.derivative(Fs, self.u, du)
        self.Js_form = fem.form(Js, jit_options=JIT_OPTIONS)
        self._Js_parts = self._lagged_parts(Js, lagged_tangent)
        #: the forms Newton's callbacks assemble (:meth:`restrict`: on a fundamental
        #: domain); ``Fs_form`` and the others stay the full ones (reactions)
        self._newton_forms = None
        #: (nodes, w) of :meth:`restrict`: the nodal terms' representatives and weights
        self.node_weights = None
        self.tow = TowLaw(
            preform.tows,
            self.u_t,
            tow_section,
            mip=mip,
            compression_ratio=tow_compression_ratio,
            slack_strain=tow_slack_strain,
        )
        self.Ft_form = fem.form(self.tow.residual_form)
        self.Jt_form = fem.form(self.tow.jacobian_form)
        self.medium.make_commit(self.u)

        self.F = compat.create_vector(self.Vs, self.Fs_form)
        self.Ft = compat.create_vector(self.Vt, self.Ft_form)
        self.J = fem_petsc.create_matrix(self.Js_form)
        # made at the first Jacobian (collective): DOLFINx's CSR matrix holds MPI
        # communicators (measured: under MPICH fewer than 1000 alive exhaust its 2048
        # context ids), and a system that never assembles a Jacobian (the explicit
        # drape's) need not hold one
        self._Js_csr: CsrAssembly | None = None
        self._Jt_csr: TowCsrAssembly | None = None  # made with _Js_csr
        self._tmp_s = self.u.x.petsc_vec.duplicate()
        self.n_owned = self.Vs.dofmap.index_map.size_local * 3
        self.bcs: list[Dirichlet] = []
        self.set_dirichlet([])
        self._load = 0.0
        #: nodal terms (contact, inertia, springs; :mod:`.nodal`) added to F and J
        self.nodal_terms: list = []
        self.counts = {"residual": 0, "jacobian": 0}
        self.timers = {"residual": 0.0, "jacobian": 0.0}  # seconds spent in assembly

    def _lagged_parts(self, Js, how: str):
        """(current, lagged) compiled forms of the membrane tangent for ``CsrAssembly``,
        or None when nothing is lagged (``"bending"`` without interior-facet
        integrals)."""
        lagged = Js.integrals_by_type("interior_facet") if how == "bending" else ()
        if not lagged:
            return None
        current = [i for i in Js.integrals() if i.integral_type() != "interior_facet"]
        return (
            fem.form(ufl.Form(current), jit_options=JIT_OPTIONS) if current else None,
            fem.form(ufl.Form(lagged), jit_options=JIT_OPTIONS),
        )

    def restrict(self, domain) -> None:
        """Newton's residual and Jacobian callbacks assemble the membrane and tow forms,
        and the nodal terms, on ``domain``'s representatives only, weighted by the orbit
        sizes (:class:`.fundamental.FundamentalDomain`): valid for Newton on the
        symmetric subspace only (:class:`.newton.NewtonSolver` with its ``reduction``),
        where Sᵀ F and Sᵀ J S are the full ones to the rounding (the nodal terms must
        be equivariant too: tools the symmetries map onto themselves).
        :meth:`assemble_unconstrained_residual` and :meth:`reaction` keep the whole
        blank. Call before the first Jacobian."""
        if self._Js_csr is not None:
            raise RuntimeError("restrict: the Jacobian was assembled already")
        du = ufl.TrialFunction(self.Vs)
        Fs = domain.restrict_membrane(self._Fs_ufl)
        Js = ufl.derivative(Fs, self.u, du)
        Ft = domain.restrict_tows(self.tow.residual_form)
        Jt = domain.restrict_tows(self.tow.jacobian_form)
        self._newton_forms = {
            "Fs": fem.form(Fs, jit_options=JIT_OPTIONS),
            "Js": fem.form(Js, jit_options=JIT_OPTIONS),
            "Js_parts": self._lagged_parts(Js, self.lagged_tangent),
            "Ft": fem.form(Ft),
            "Jt": fem.form(Jt),
        }
        n = self.Vs.dofmap.index_map.size_local
        self.node_weights = domain.node_weights(self.Vs.tabulate_dof_coordinates()[:n])

    def begin_solve(self):
        """A Newton solve starts: its first Jacobian assembles the lagged part of the
        tangent afresh (``lagged_tangent``; nothing to do with ``"none"``)."""
        if self._Js_csr is not None:
            self._Js_csr.refresh()

    # -- Dirichlet conditions -------------------------------------------------------------
    def set_dirichlet(self, bcs: list[Dirichlet]):
        self.bcs = bcs
        empty = Dirichlet(np.empty(0, np.int32), np.empty(0), np.empty(0))
        bcs = [empty, *bcs]
        dofs, first = np.unique(np.concatenate([b.dofs for b in bcs]), return_index=True)
        self._bc_dofs = dofs.astype(np.int32)
        self._bc_offset = np.concatenate([b.offset for b in bcs])[first]
        self._bc_rate = np.concatenate([b.rate for b in bcs])[first]
        owned = self._bc_dofs < self.n_owned
        self._bc_owned = self._bc_dofs[owned]
        self._bc_owned_sel = owned
        r0 = self.Vs.dofmap.index_map.local_range[0] * 3
        self._bc_rows_global = (self._bc_owned + r0).astype(PETSc.IntType)

    def bc_values(self, load: float) -> np.ndarray:
        return self._bc_offset + load * self._bc_rate

    def apply_bc_values(self, x: PETSc.Vec, load: float):
        """Write the prescribed values at load factor ``load`` into x (owned entries)."""
        vals = self.bc_values(load)[self._bc_owned_sel]
        with x.localForm() as xl:
            xl.array[self._bc_owned] = vals
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        self._load = load

    # -- state ----------------------------------------------------------------------------
    def create_vector(self) -> PETSc.Vec:
        """A zero vector of the unknowns (the SNES solution layout)."""
        x = self.u.x.petsc_vec.duplicate()
        x.set(0.0)
        return x

    def store(self, x: PETSc.Vec):
        """Make x the current state of the displacement functions."""
        self._set_state(x)

    def _set_state(self, x: PETSc.Vec):
        x.copy(self.u.x.petsc_vec)
        self.u.x.scatter_forward()
        self.P.mult(self.u.x.petsc_vec, self.u_t.x.petsc_vec)
        self.u_t.x.scatter_forward()

    def assemble_unconstrained_residual(self, x: PETSc.Vec, F: PETSc.Vec):
        """F = F_s + Pᵀ F_t at x, before Dirichlet rows are replaced (reactions)."""
        self._assemble_residual(x, F, self.Fs_form, self.Ft_form)

    def _assemble_residual(self, x: PETSc.Vec, F: PETSc.Vec, Fs_form, Ft_form, weights=None):
        self._set_state(x)
        with F.localForm() as fl:
            fl.set(0.0)
        fem_petsc.assemble_vector(F, Fs_form)
        F.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        with self.Ft.localForm() as fl:
            fl.set(0.0)
        fem_petsc.assemble_vector(self.Ft, Ft_form)
        self.Ft.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self.P.multTransposeAdd(self.Ft, F, F)
        if self.nodal_terms:
            with x.localForm() as xl, F.localForm() as fl:
                for term in self.nodal_terms:
                    term.add_residual(xl.array_r, fl.array, self._load, weights)

    # -- SNES callbacks -------------------------------------------------------------------
    def residual(self, snes, x: PETSc.Vec, F: PETSc.Vec):
        t0 = time.perf_counter()
        self.counts["residual"] += 1
        forms = self._newton_forms
        if forms is None:
            self.assemble_unconstrained_residual(x, F)
        else:
            self._assemble_residual(x, F, forms["Fs"], forms["Ft"], self.node_weights)
        g = self.bc_values(self._load)[self._bc_owned_sel]
        F.array[self._bc_owned] = x.array_r[self._bc_owned] - g
        self.timers["residual"] += time.perf_counter() - t0

    def jacobian(self, snes, x: PETSc.Vec, J: PETSc.Mat, Jp: PETSc.Mat):
        t0 = time.perf_counter()
        self.counts["jacobian"] += 1
        self._set_state(x)
        self.tow.update_tangent_force()
        J.zeroEntries()
        forms = self._newton_forms
        if self._Js_csr is None:
            if forms is None:
                self._Jt_csr = TowCsrAssembly(self.Jt_form, self.P)
                self._Js_csr = CsrAssembly(self.Js_form, J, self._Js_parts)
            else:
                self._restricted_pattern(J)
                self._Jt_csr = TowCsrAssembly(forms["Jt"], self.P)
                self._Js_csr = CsrAssembly(forms["Js"], J, forms["Js_parts"])
        self._Js_csr.insert(J)
        J.assemble()
        self._Jt_csr.add_to(J)
        if self.nodal_terms:
            # the tows' off-process rows in first, so that each entry sums as before
            # (J_s + Pᵀ J_t P, then the nodal blocks)
            J.assemble(PETSc.Mat.AssemblyType.FLUSH)
            with x.localForm() as xl:
                for term in self.nodal_terms:
                    term.add_jacobian(xl.array_r, J, self._load, self.node_weights)
        J.assemble()
        J.zeroRowsColumns(self._bc_rows_global, diag=1.0)
        self.timers["jacobian"] += time.perf_counter() - t0

    def _restricted_pattern(self, J: PETSc.Mat) -> None:
        """J's nonzero pattern on a fundamental domain (:meth:`restrict`), fixed at its
        first assembly, which drops the preallocated entries nothing was put into: the
        representatives' shells (inserted after it), the tows' Pᵀ J_t P and a 3 × 3
        block on every owned node (more than the nodal terms need, which add theirs at
        the representative nodes only; the pattern of the runs measured since session
        18). About a third of the whole blank's, so the reduced system's PtAP and J's
        other operations cost about a third."""
        insert = PETSc.InsertMode.INSERT_VALUES  # zeros, before the shells' values
        # Pᵀ J_t P's pattern as PETSc's product gives it (J_t created from the whole
        # blank's form, the restricted one assembled into it): the pattern of the runs
        # measured since session 18, made once, here only
        Jt = fem_petsc.create_matrix(self.Jt_form)
        Jt.zeroEntries()
        fem_petsc.assemble_matrix(Jt, self._newton_forms["Jt"])
        Jt.assemble()
        PtJP = Jt.ptap(self.P)
        indptr, indices, _ = PtJP.getValuesCSR()
        PtJP.destroy()
        Jt.destroy()
        J.setValuesCSR(indptr, indices, np.zeros(len(indices)), addv=insert)
        imap = self.Vs.dofmap.index_map
        r0 = imap.local_range[0]
        nodes = np.arange(r0, r0 + imap.size_local, dtype=PETSc.IntType).reshape(-1, 1)
        J.setValuesBlockedRCV(nodes, nodes, np.zeros((len(nodes), 3, 3)), addv=insert)

    # -- measures -------------------------------------------------------------------------
    def reaction(self, dofs_local: np.ndarray) -> float:
        """Sum over ranks of the unconstrained residual at the given owned local dofs."""
        self.assemble_unconstrained_residual(self.u.x.petsc_vec, self._tmp_s)
        local = float(self._tmp_s.array_r[dofs_local].sum())
        return self.Vs.mesh.comm.allreduce(local)
