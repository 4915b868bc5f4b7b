"""Sliding tows: a lock-releasing variant of the coupled system.

In the thesis model every membrane node *is* a tow node, so a crossing can slide only
as far as its quad can shear (about h√2/2 before the quad turns non-convex), and the
net of nearly inextensible tows locks (20.7 % for the 16 × 8 in bias specimen). Here the
tows get their own displacement unknowns u_t and are tied to the membrane by a penalty
that is stiff across the tow and soft along it: each membrane material point that sat
on a tow stays on the tow's line but may slide along it,

    Π_tie = ∫_tows ½ k_n |d − (d·t) t|² + ½ k_s (d·t)² dL₀,    d = w − u_t,

with w = P u_s the membrane displacement at the tow nodes (the injection matrix of
:mod:`..coupling`), t the current unit tangent of the tow segment, k_n the normal tie
stiffness and k_s the sliding stiffness (lbf/in², per unit tow length). d·t is the
distance the membrane has slid along the tow since the start.

k_s is a model parameter (the inter-tow sliding resistance per unit tow length, to be
calibrated like the medium's moduli; it must not depend on the mesh), default
``DEFAULT_K_SLIDE`` = 1.44 lbf/in², the transition medium's shear stiffness G·t over a
gap of 2/3 in. k_n is a penalty, default 1000·k_s: on the thesis mesh halving it changes
force by at most 1.75 % and the centre angle by 0.1° to 30 % (so the default is about
that far from the rigid-tie limit, to first order); doubling it makes Newton fail at
21 % (benchmarks/bias_extension_sliding.py).

Unknowns per rank: [membrane dofs owned | tow dofs owned]. Residual and Jacobian:

    F_s = F_s^membrane + Pᵀ R_w,    F_t = R_t,
    J = [[J_s + Pᵀ K_ww P, Pᵀ K_wt], [K_tw P, K_tt]],

assembled straight into one AIJ matrix: the first assembly builds it from a MatNest of
the blocks (that fixes its sparsity), later ones add each block form into its local
submatrix through a local-to-global map that sends the w dofs to the membrane rows and
columns P joins them to; the sparsity and hence MUMPS' symbolic analysis stay the same.
On the h/2 bias mesh at two ranks (benchmarks/sliding_linear.py, shared 2-core machine):
0.27 s per Jacobian against 0.41 s with the products with P and the MatNest → AIJ
conversion on every assembly, the entries the same to 3e-20 relative.

Units: lbf, in.
"""

from __future__ import annotations

import time
from typing import ClassVar

import numpy as np
import ufl
from mpi4py import MPI

from .. import compat
from ..coupling import injection_matrix
from ..kinematics import truss_tangent
from .system import JIT_OPTIONS, Dirichlet

from petsc4py import PETSc  # isort: skip
import dolfinx.fem as fem  # isort: skip
import dolfinx.fem.petsc as fem_petsc  # isort: skip

__all__ = ["DEFAULT_K_SLIDE", "SlidingSystem"]

#: Sliding stiffness per unit tow length (lbf/in²): the medium's G·t over a 2/3 in gap
#: (60 psi · 0.016 in / (2/3 in)). A material parameter, independent of the mesh; with it
#: the thesis specimen reaches the experiment's 30 % (benchmarks/bias_extension_sliding.py).
DEFAULT_K_SLIDE = 60.0 * 0.016 / (2.0 / 3.0)


class SlidingSystem:
    """Membrane + tows with their own unknowns, tied by a sliding penalty.

    Same interface as :class:`.system.CoupledSystem` (residual, jacobian, create_vector,
    store, set_dirichlet, apply_bc_values, reaction), with tow Dirichlet conditions too.
    """

    #: Newton options of this system over :data:`.newton.DEFAULT_OPTIONS`: a divergence
    #: test (stop once the residual exceeds 10⁶ times its initial value). On the h/2 bias
    #: mesh (benchmarks/scaling.py --refine 2, two ranks) the three failed attempts to 25 %
    #: diverged, the residual past 10⁶ times the initial by iteration 4-7 and 1e10-1e21
    #: times by iteration 10, and each ran to the 30-iteration limit: 90 of 220; no
    #: converged step's residual ever exceeded its initial value. With the test the failed
    #: attempts stop after 16 iterations in all, the run takes 146 iterations, and every
    #: converged step is the same (to 1e-9, the scatter between two runs of the same code).
    newton_defaults: ClassVar[dict[str, object]] = {"snes_divergence_tolerance": 1e6}

    def __init__(self, preform, medium_factory, tow_section, mip=True, k_normal=None, k_slide=None):
        from ..materials.tow import TowLaw

        self.preform = preform
        comm = preform.comm
        self.Vs = fem.functionspace(preform.membrane, ("Lagrange", 1, (3,)))
        self.Vt = fem.functionspace(preform.tows, ("Lagrange", 1, (3,)))
        self.u = fem.Function(self.Vs, name="displacement")
        self.u_t = fem.Function(self.Vt, name="tow_displacement")
        self.w = fem.Function(self.Vt, name="membrane_at_tows")
        self.P = injection_matrix(self.Vt, self.Vs, preform.num_nodes)
        self.medium = medium_factory(preform.membrane)
        v, du = ufl.TestFunction(self.Vs), ufl.TrialFunction(self.Vs)
        Fs = self.medium.residual(self.u, v)
        self.Fs_form = fem.form(Fs, jit_options=JIT_OPTIONS)
        self.Js_form = fem.form(ufl.derivative(Fs, self.u, du), jit_options=JIT_OPTIONS)
        self.medium.make_commit(self.u)

        # tie: stiffnesses in lbf/in² (force per unit tow length per unit offset)
        self.k_slide = float(k_slide if k_slide is not None else DEFAULT_K_SLIDE)
        self.k_normal = float(k_normal if k_normal is not None else 1e3 * self.k_slide)
        self.tow = TowLaw(preform.tows, self.u_t, tow_section, mip=mip)
        vt, dut = self.tow.v, self.tow.du
        _, tc = truss_tangent(preform.tows, self.u_t)
        t = tc / ufl.sqrt(ufl.dot(tc, tc))
        d = self.w - self.u_t
        dn = d - ufl.dot(d, t) * t
        kn = fem.Constant(preform.tows, self.k_normal)
        ks = fem.Constant(preform.tows, self.k_slide)
        dx = self.tow.dx
        self.tie_energy = (0.5 * kn * ufl.dot(dn, dn) + 0.5 * ks * ufl.dot(d, t) ** 2) * dx
        self.slide = ufl.dot(d, t)  # sliding distance along the tow (in)
        Rt = self.tow.residual_form + ufl.derivative(self.tie_energy, self.u_t, vt)
        Rw = ufl.derivative(self.tie_energy, self.w, vt)
        self.Rt_form = fem.form(Rt)
        self.Rw_form = fem.form(Rw)
        self.Ktt_form = fem.form(
            self.tow.jacobian_form
            + ufl.derivative(ufl.derivative(self.tie_energy, self.u_t, vt), self.u_t, dut)
        )
        self.Ktw_form = fem.form(ufl.derivative(Rt, self.w, dut))
        self.Kwt_form = fem.form(ufl.derivative(Rw, self.u_t, dut))
        self.Kww_form = fem.form(ufl.derivative(Rw, self.w, dut))

        self.Fs = compat.create_vector(self.Vs, self.Fs_form)
        self.Rt = compat.create_vector(self.Vt, self.Rt_form)
        self.Rw = compat.create_vector(self.Vt, self.Rw_form)
        self.Js = fem_petsc.create_matrix(self.Js_form)  # (first assembly only)
        self.K = {
            k: fem_petsc.create_matrix(f)
            for k, f in (
                ("tt", self.Ktt_form),
                ("tw", self.Ktw_form),
                ("wt", self.Kwt_form),
                ("ww", self.Kww_form),
            )
        }
        self.ns = self.Vs.dofmap.index_map.size_local * 3
        self.nt = self.Vt.dofmap.index_map.size_local * 3
        offset = comm.exscan(self.ns + self.nt) or 0
        self.is_s = PETSc.IS().createStride(self.ns, first=offset, step=1, comm=comm)
        self.is_t = PETSc.IS().createStride(self.nt, first=offset + self.ns, step=1, comm=comm)
        self._offset = offset
        self.F = PETSc.Vec().createMPI((self.ns + self.nt, PETSc.DETERMINE), comm=comm)
        self.J = None
        self._assemble_blocks()  # first assembly fixes the sparsity of J
        self.n_owned = self.ns
        self.counts = {"residual": 0, "jacobian": 0}
        self.timers = {"residual": 0.0, "jacobian": 0.0}
        self.set_dirichlet([], [])
        self._load = 0.0

    # -- layout ---------------------------------------------------------------------------
    def create_vector(self) -> PETSc.Vec:
        x = self.F.duplicate()
        x.set(0.0)
        return x

    def membrane_rows(self, dofs_local: np.ndarray) -> np.ndarray:
        """Local rows of the unknown vector for owned local membrane dofs."""
        return np.asarray(dofs_local, dtype=np.int64)

    def tow_rows(self, dofs_local: np.ndarray) -> np.ndarray:
        return self.ns + np.asarray(dofs_local, dtype=np.int64)

    def store(self, x: PETSc.Vec):
        xs = x.getSubVector(self.is_s)
        xs.copy(self.u.x.petsc_vec)
        x.restoreSubVector(self.is_s, xs)
        xt = x.getSubVector(self.is_t)
        xt.copy(self.u_t.x.petsc_vec)
        x.restoreSubVector(self.is_t, xt)
        self.u.x.scatter_forward()
        self.u_t.x.scatter_forward()
        self.P.mult(self.u.x.petsc_vec, self.w.x.petsc_vec)
        self.w.x.scatter_forward()

    # -- Dirichlet conditions -------------------------------------------------------------
    def set_dirichlet(self, bcs: list[Dirichlet], tow_bcs: list[Dirichlet] = ()):
        rows, offs, rates = [np.empty(0, np.int64)], [np.empty(0)], [np.empty(0)]
        n_t_owned = self.nt
        for group, limit, shift in ((bcs, self.ns, 0), (tow_bcs, n_t_owned, self.ns)):
            for b in group:
                own = b.dofs < limit
                rows.append(b.dofs[own].astype(np.int64) + shift)
                offs.append(b.offset[own])
                rates.append(b.rate[own])
        r, first = np.unique(np.concatenate(rows), return_index=True)
        self._bc_rows = r.astype(np.int32)
        self._bc_offset = np.concatenate(offs)[first]
        self._bc_rate = np.concatenate(rates)[first]
        self._bc_rows_global = (self._bc_rows + self._offset).astype(PETSc.IntType)

    def apply_bc_values(self, x: PETSc.Vec, load: float):
        x.array[self._bc_rows] = self._bc_offset + load * self._bc_rate
        self._load = load

    # -- assembly -------------------------------------------------------------------------
    def assemble_unconstrained_residual(self, x: PETSc.Vec, F: PETSc.Vec):
        self.store(x)
        for vec, form in (
            (self.Fs, self.Fs_form),
            (self.Rt, self.Rt_form),
            (self.Rw, self.Rw_form),
        ):
            with vec.localForm() as fl:
                fl.set(0.0)
            fem_petsc.assemble_vector(vec, form)
            vec.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self.P.multTransposeAdd(self.Rw, self.Fs, self.Fs)
        F.array[: self.ns] = self.Fs.array_r[: self.ns]
        F.array[self.ns :] = self.Rt.array_r[: self.nt]

    def residual(self, snes, x, F):
        t0 = time.perf_counter()
        self.counts["residual"] += 1
        self.assemble_unconstrained_residual(x, F)
        g = self._bc_offset + self._load * self._bc_rate
        F.array[self._bc_rows] = x.array_r[self._bc_rows] - g
        self.timers["residual"] += time.perf_counter() - t0

    def _assemble_blocks(self):
        """The first assembly: the blocks, Pᵀ K_ww P and the products with P, joined in a
        MatNest and converted to AIJ; it fixes the sparsity of J. The blocks are then
        dropped: later assemblies go straight into J (:meth:`_assemble_monolithic`)."""
        self.Js.zeroEntries()
        fem_petsc.assemble_matrix(self.Js, self.Js_form)
        self.Js.assemble()
        for key, form in (
            ("tt", self.Ktt_form),
            ("tw", self.Ktw_form),
            ("wt", self.Kwt_form),
            ("ww", self.Kww_form),
        ):
            K = self.K[key]
            K.zeroEntries()
            fem_petsc.assemble_matrix(K, form)
            K.assemble()
        P = self.P
        PtKP = self.K["ww"].ptap(P)
        PtKwt = P.transposeMatMult(self.K["wt"])
        KtwP = self.K["tw"].matMult(P)
        self.Js.axpy(1.0, PtKP, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
        nest = PETSc.Mat().createNest(
            [[self.Js, PtKwt], [KtwP, self.K["tt"]]],
            isrows=[self.is_s, self.is_t],
            iscols=[self.is_s, self.is_t],
            comm=self.preform.comm,
        )
        # (convert() without ``out`` would convert the nest itself, in place)
        self.J = nest.convert("aij", out=PETSc.Mat())
        for m in (nest, PtKP, PtKwt, KtwP, self.Js, *self.K.values()):
            m.destroy()
        del self.Js, self.K
        self._setup_monolithic()

    def _setup_monolithic(self):
        """Local-to-global map of J over three local index spaces, [membrane dofs | tow
        dofs | membrane dofs at the tows (w)], owned and ghost dofs each: a block form
        assembled into J's local submatrix of its (row, column) spaces adds its entries
        at their places in J, the w rows and columns where P puts them (P has one 1 per
        row: Pᵀ K P is a relabelling of K's entries). Same sums as the MatNest → AIJ
        path, without the products with P or the conversion."""
        comm = self.preform.comm

        def numbered(V, first):
            f = fem.Function(V)
            n = 3 * V.dofmap.index_map.size_local
            f.x.array[:n] = first + np.arange(n, dtype=np.float64)
            f.x.scatter_forward()
            return f

        # global rows of J as exact floats (< 2**53) carried by ghosted vectors
        fs = numbered(self.Vs, self._offset)
        ft = numbered(self.Vt, self._offset + self.ns)
        fw = fem.Function(self.Vt)
        self.P.mult(fs.x.petsc_vec, fw.x.petsc_vec)
        fw.x.scatter_forward()
        glob = [np.rint(f.x.array).astype(PETSc.IntType) for f in (fs, ft, fw)]
        lgmap = PETSc.LGMap().create(np.concatenate(glob), bsize=1, comm=comm)
        self.J.setLGMap(lgmap, lgmap)
        starts = np.cumsum([0] + [len(g) for g in glob])
        s, t, w = (
            PETSc.IS().createStride(len(g), first=int(a), step=1, comm=MPI.COMM_SELF)
            for g, a in zip(glob, starts[:-1], strict=True)
        )
        self._local_blocks = [
            (self.Js_form, s, s),
            (self.Kww_form, w, w),
            (self.Kwt_form, w, t),
            (self.Ktw_form, t, w),
            (self.Ktt_form, t, t),
        ]
        # every later entry must fall in the first assembly's sparsity (an error if not:
        # a changed pattern would also make MUMPS redo its analysis)
        self.J.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
        # the tow and membrane meshes are partitioned independently: many w entries
        # belong to the other rank's rows, always the same ones (PETSc then keeps the
        # stash's communication pattern between assemblies)
        self.J.setOption(PETSc.Mat.Option.SUBSET_OFF_PROC_ENTRIES, True)

    def _assemble_monolithic(self):
        J = self.J
        J.zeroEntries()
        for form, rows, cols in self._local_blocks:
            sub = J.getLocalSubMatrix(rows, cols)
            compat.assemble_matrix_unrolled(sub, form)
            J.restoreLocalSubMatrix(rows, cols, sub)
        J.assemble()

    def jacobian(self, snes, x, J, Jp):
        t0 = time.perf_counter()
        self.counts["jacobian"] += 1
        self.store(x)
        self.tow.update_tangent_force()
        self._assemble_monolithic()
        J.zeroRowsColumns(self._bc_rows_global, diag=1.0)
        self.timers["jacobian"] += time.perf_counter() - t0

    # -- measures -------------------------------------------------------------------------
    def tie_sliding(self) -> np.ndarray:
        """|d·t| per owned tow cell (in): how far the membrane slid along each segment."""
        if not hasattr(self, "_slide_fn"):
            D0 = fem.functionspace(self.preform.tows, ("DG", 0))
            pts = compat.interpolation_points(D0)
            pts = pts() if callable(pts) else pts
            self._slide_fn = fem.Function(D0)
            self._slide_expr = fem.Expression(abs(self.slide), pts)
        self._slide_fn.interpolate(self._slide_expr)
        n = self.preform.tows.topology.index_map(1).size_local
        return self._slide_fn.x.array[:n]

    def tows_on_membrane(self) -> fem.Function:
        """The tows' displacement carried to the membrane nodes they started on (Pᵀ u_t;
        in): the crossing quads' diagonals move with the tow segments, so the membrane's
        fiber-angle field evaluated with it gives the angle between the tows themselves
        (the two corner nodes on no tow get 0; no crossing quad uses them)."""
        if not hasattr(self, "_u_tm"):
            self._u_tm = fem.Function(self.Vs, name="tow_displacement_on_membrane")
        self.P.multTranspose(self.u_t.x.petsc_vec, self._u_tm.x.petsc_vec)
        self._u_tm.x.scatter_forward()
        return self._u_tm

    def reaction(self, rows_local: np.ndarray) -> float:
        x = self.create_vector()
        x.array[:] = 0.0
        # the current state is in the functions: rebuild x from them
        x.array[: self.ns] = self.u.x.array[: self.ns]
        x.array[self.ns :] = self.u_t.x.array[: self.nt]
        F = self.create_vector()
        self.assemble_unconstrained_residual(x, F)
        return self.preform.comm.allreduce(float(F.array_r[rows_local].sum()), op=MPI.SUM)
