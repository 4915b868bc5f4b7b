"""Assembly on a fundamental domain of a symmetry group, for Newton on its subspace.

On the symmetric subspace u = S ũ (:mod:`.reduction`) of a finite group of rigid maps g
that map the mesh onto itself (cells onto cells, facets onto facets), the element vector
of the image cell g(c) is the element vector of c mapped by g: F_g(c) = G F_c, with G the
orthogonal map of the nodal values, and G S = S. So Sᵀ F_g(c) = Sᵀ F_c, and the reduced
residual needs one cell of each orbit, counted as many times as the orbit has cells:

    Sᵀ F = Σ_c Sᵀ F_c = Σ_{c ∈ R} w_c Sᵀ F_c,     Sᵀ J S = Σ_{c ∈ R} w_c Sᵀ J_c S,

R holding one representative of each orbit and w_c the orbit's size. The element
computation must be equivariant (the same law at c and g(c), the quadrature mapped onto
itself), which the checkerboard's diagonal mirrors are: they map each tow family onto
itself. On the drape's two diagonal mirrors (and their product, the 180° rotation)
a generic cell's orbit has 4 cells, so the forms run over about a quarter of the cells;
the sums differ from the full assembly's only in the rounding (the order of the terms).
The full vector F of the restricted forms is not the residual (only Sᵀ F is): it is for
Newton on the reduced system only, and reactions keep the full forms.

Orbits are found from the entities' reference vertex coordinates, quantised to
``quantum`` (each coordinate must lie within a tenth of it of a multiple, else
ValueError): an entity's key is its sorted quantised vertices, the orbit the distinct keys
of its images, and the representative the entity whose key is the smallest, the keys taken
of the entities' images under a ranking map (:func:`orbit_weights`' ``order``). Each
ranking gives another fundamental domain: on the drape's group, the identity and the
three maps pick the four quarters between the diagonals. :class:`FundamentalDomain`
uses the first ranking whose representative cells the ranks share the most evenly
(serially the first): geometric but for that one choice, which depends on the partition
(the same on a restart at the same rank count; at another rank count another quarter
may be chosen, which changes the sums' rounding). At two ranks the thesis mesh is cut
at x = 4.08 in: the first quarter (left of the centre, ranked by x) lies on one rank,
which then assembled alone while the other waited; the quarter above the centre is
cut in two, 300 and 300 cells (docs/drape.md, "Two ranks share the quarter"). Units: none.
"""

from __future__ import annotations

import numpy as np
import ufl

from .. import compat

import dolfinx.fem as fem  # isort: skip
import dolfinx.mesh as dmesh  # isort: skip

__all__ = ["FundamentalDomain", "least_largest", "orbit_weights", "restrict_form"]


#: Packing base of a quantised vertex (x, y) into one integer key, x · base + y.
_KEY_BASE = 1 << 31


def orbit_weights(points: np.ndarray, maps, quantum: float, order=None) -> np.ndarray:
    """Orbit weights of entities under a group of point maps.

    Args:
        points: (n, k, 2) reference vertex coordinates of n entities (plan, in).
        maps: the group's point maps ``p -> g p``, each taking and returning (..., 2)
            arrays of plan coordinates (the identity need not be included).
        quantum: the coordinates' resolution (in).
        order: a point map that ranks an orbit's entities: the representative is the
            entity whose image under it has the smallest key. It must map the grid's
            entities one to one and orbits onto orbits (e.g. one of the group's maps), or
            two entities of an orbit could share the smallest key. None: the entity's own
            key.

    Returns:
        (n,) int: the orbit's size for the representative of each orbit, 0 for the other
        entities.
    """
    points = np.asarray(points, float)
    if points.ndim != 3 or points.shape[2] != 2:
        raise ValueError(f"points: shape {points.shape}, must be (n, k, 2)")

    def key(p):
        s = p / quantum
        q = np.rint(s)
        if len(q) and np.abs(s - q).max() > 0.1:
            raise ValueError(
                f"a vertex coordinate is {np.abs(s - q).max():.2f} quanta off the "
                f"{quantum:g} in grid: the orbits cannot be matched"
            )
        if len(q) and np.abs(q).max() >= _KEY_BASE // 2:
            raise ValueError(f"a vertex coordinate is beyond {_KEY_BASE // 2} quanta")
        q = q.astype(np.int64)
        # each vertex as one integer (the same base for every call: keys are compared
        # across the images), then the vertices sorted: a key per entity
        code = q[..., 0] * _KEY_BASE + q[..., 1]
        code.sort(axis=1)
        return code

    if order is None:
        order = np.asarray
    own = key(np.asarray(order(points), float))
    images = [key(np.asarray(order(np.asarray(g(points), float)), float)) for g in maps]
    weights = np.zeros(len(points), np.int64)
    for i in range(len(points)):
        k = tuple(own[i])
        orbit = {k, *(tuple(img[i]) for img in images)}
        if k == min(orbit):
            weights[i] = len(orbit)
    return weights


def least_largest(counts) -> int:
    """The candidate whose largest count over the ranks is the least (the first of
    those on a tie): ``counts[r][k]`` is rank r's count for candidate k."""
    return int(np.argmin(np.max(np.asarray(counts), axis=0)))


def _points_2d(mesh, dim: int, entities: np.ndarray) -> np.ndarray:
    """(n, k, 2) plan coordinates of the entities' vertices."""
    if dim == mesh.topology.dim:
        nodes = compat.geometry_dofmap(mesh)[entities]
    else:
        nodes = dmesh.entities_to_geometry(mesh, dim, entities.astype(np.int32))
    return mesh.geometry.x[nodes][..., :2]


class FundamentalDomain:
    """One representative of each orbit of the membrane's cells and interior facets and
    of the tow mesh's cells, with the orbit sizes as weights (see the module).

    Args:
        membrane, tows: the two meshes (sharing nodes).
        maps: the group's point maps, as for :func:`orbit_weights`.
        quantum: coordinate resolution for matching images (in).
        orders: candidate rankings of an orbit's entities (point maps, as ``order`` in
            :func:`orbit_weights`; None stands for the entities' own keys). Each picks
            another fundamental domain (on the drape's group, another quarter of the
            blank); the one whose representative cells the ranks share the most evenly
            is used (the first of the best), so that no rank assembles the whole quarter
            while the others wait. With one rank, the first. Default ``(None,)``.

    Attributes:
        counts: per kind ("membrane" cells, "tows" cells, "facets", exterior ones
            included), (representatives, owned) on this rank (for reports).
        order: the index in ``orders`` of the ranking used.
    """

    TAG = 1

    def __init__(self, membrane, tows, maps, quantum: float, orders=(None,)):
        self.maps = maps
        self.quantum = quantum
        self.counts = {}
        orders = list(orders)
        self.order = self._balanced(membrane, orders)
        self._order = orders[self.order]
        self.membrane = self._cells(membrane, "membrane", quantum)
        self.tows = self._cells(tows, "tows", quantum)
        self.facets = self._facets(membrane, quantum)

    def _balanced(self, mesh, orders) -> int:
        """The index of the ranking whose representative cells of ``mesh`` are shared
        the most evenly among the ranks: the least largest count on a rank (one
        allgather)."""
        if mesh.comm.size == 1 or len(orders) == 1:
            return 0
        tdim = mesh.topology.dim
        cells = np.arange(mesh.topology.index_map(tdim).size_local, dtype=np.int32)
        points = _points_2d(mesh, tdim, cells)
        error = None
        try:
            own = [
                int((orbit_weights(points, self.maps, self.quantum, g) > 0).sum()) for g in orders
            ]
        except ValueError as exc:  # every rank must reach the allgather, or they hang
            error, own = exc, [-1] * len(orders)
        counts = mesh.comm.allgather(own)
        if error is not None:
            raise error
        if any(c[0] < 0 for c in counts):
            raise ValueError("the orbits could not be matched on another rank")
        return least_largest(counts)

    def _cells(self, mesh, name, quantum):
        tdim = mesh.topology.dim
        imap = mesh.topology.index_map(tdim)
        n = imap.size_local
        # every local cell, ghosts too (the weight is geometric: no exchange needed)
        cells = np.arange(n + imap.num_ghosts, dtype=np.int32)
        w = orbit_weights(_points_2d(mesh, tdim, cells), self.maps, quantum, self._order)
        keep = np.flatnonzero(w[:n] > 0).astype(np.int32)
        self.counts[name] = (len(keep), n)
        tags = dmesh.meshtags(mesh, tdim, keep, np.full(len(keep), self.TAG, np.int32))
        weight = fem.Function(fem.functionspace(mesh, ("DG", 0)), name=f"{name}_orbit_size")
        weight.x.array[weight.function_space.dofmap.list[cells, 0]] = w.astype(float)
        return tags, weight

    def _facets(self, mesh, quantum):
        fdim = mesh.topology.dim - 1
        mesh.topology.create_entities(fdim)
        mesh.topology.create_connectivity(fdim, mesh.topology.dim)
        n = mesh.topology.index_map(fdim).size_local
        facets = np.arange(n, dtype=np.int32)
        w = orbit_weights(_points_2d(mesh, fdim, facets), self.maps, quantum, self._order)
        keep = np.flatnonzero(w > 0).astype(np.int32)
        self.counts["facets"] = (len(keep), n)
        # the same integrals on every rank: the weights any rank has
        self.facet_weights = sorted(set().union(*mesh.comm.allgather(set(w[keep].tolist()))))
        return dmesh.meshtags(mesh, fdim, keep, w[keep].astype(np.int32))

    def node_weights(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(nodes, w): the indices of the representatives among the points X (n, 2 or
        3; e.g. a rank's owned nodes) and their orbit sizes."""
        w = orbit_weights(np.asarray(X, float)[:, None, :2], self.maps, self.quantum, self._order)
        nodes = np.flatnonzero(w > 0)
        return nodes, w[nodes].astype(float)

    def restrict_membrane(self, form: ufl.Form) -> ufl.Form:
        """The membrane form on the representatives (cell and interior-facet integrals,
        the only kinds the membrane's laws have), weighted by the orbit sizes."""
        tags, weight = self.membrane
        return restrict_form(form, tags, weight, self.facets, self.facet_weights)

    def restrict_tows(self, form: ufl.Form) -> ufl.Form:
        """The tow form on the representatives, weighted by the orbit sizes."""
        tags, weight = self.tows
        return restrict_form(form, tags, weight, None, ())


def restrict_form(form: ufl.Form, cell_tags, cell_weight, facet_tags, facet_weights) -> ufl.Form:
    """``form``'s integrals over the tagged entities only, weighted: cell integrals over
    ``cell_tags``'s cells (tag :attr:`FundamentalDomain.TAG`) times the DG0
    ``cell_weight``, interior-facet integrals over ``facet_tags``'s facets, one per
    weight w in ``facet_weights`` over the facets tagged w, times w. Other integral
    types, or integrals already restricted to a subdomain, raise ValueError (the forms
    here have none)."""
    out = []
    for itg in form.integrals():
        kind = itg.integral_type()
        if itg.subdomain_id() not in ("everywhere", "otherwise"):
            raise ValueError(f"restrict_form: an integral on subdomain {itg.subdomain_id()}")
        if kind == "cell":
            out.append(
                itg.reconstruct(
                    integrand=cell_weight * itg.integrand(),
                    subdomain_id=FundamentalDomain.TAG,
                    subdomain_data=cell_tags,
                )
            )
        elif kind == "interior_facet" and facet_tags is not None:
            for w in facet_weights:
                out.append(
                    itg.reconstruct(
                        integrand=float(w) * itg.integrand(),
                        subdomain_id=int(w),
                        subdomain_data=facet_tags,
                    )
                )
        else:
            raise ValueError(f"restrict_form: a {kind} integral cannot be restricted")
    return ufl.Form(out)
