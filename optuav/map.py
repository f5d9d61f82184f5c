"""The threat map: the clipped Voronoi graph of the threats and the target (paper Sec. II.A.1,
docs/model.md section 1).

Construction
------------
The generators are the distinct threat centres and the target ω.  Each generator's Voronoi
cell, clipped to the rectangular region, is computed directly as the intersection of the
rectangle with the half-planes ``|x - p| <= |x - q|`` (Sutherland-Hodgman clipping, nearest
generators first, stopped once no farther generator can cut the cell).  This needs no Qhull,
so degenerate inputs (no threats, collinear or cocircular generators, duplicates, points on
the border) have no special cases: every cell is a closed convex polygon.  The polygons'
vertices, merged within a tolerance of ``1e-9`` times the region's diameter, are the nodes
V' (Voronoi vertices, points where Voronoi edges meet the border, and the corners); their
sides are the edges E' (Voronoi edges between two cells, and border segments between
consecutive border nodes).

Threat rule: a node strictly inside a threat circle (distance < radius) is removed with its
edges; an edge whose closest point to a threat centre is nearer than the radius is removed.
The final domain D is the set of surviving vertices of the target's own cell; two vertices
of D are joined by a *chord* (a straight flight inside the convex cell) unless it cuts a
threat circle.  Starts given as points snap to the nearest surviving node outside D; a UAV
whose node cannot reach D is cut off (:class:`~optuav.errors.StartError`).  Nodes that cannot
reach D are then dropped and the remaining nodes are numbered in lexicographic order of
their coordinates (x, then y); these are the node ids everywhere else.

The map is exposed as a :class:`networkx.Graph` (node attribute ``pos``) and as NumPy arrays
for hot code.

Size guard
----------
Before any array is built, :func:`build_map` refuses (one line naming the file and the field)
more UAVs than the target's cell can have vertices (g + 3 for g generators) and a map whose
estimated memory (:func:`map_size_estimate`: at most 3 g + 4 nodes and a dense nodes x nodes
chord table) exceeds :data:`MAP_BUDGET`; then the clipping work is extrapolated from a few
sampled cells (collinear threats make every cell meet every other one), the chord table's
segment-threat checks are counted on the target's cell, and the map is refused when the two
together exceed :data:`MAP_WORK_BUDGET`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import networkx as nx
import numpy as np
from scipy import sparse

from .directions import max_separated_set
from .errors import MapError, ScenarioError, SizeLimitError, StartError
from .scenario import Scenario, load_scenario

__all__ = [
    "ThreatMap",
    "StartSnap",
    "build_map",
    "as_map",
    "voronoi_cells",
    "segment_point_distance",
    "MapEstimate",
    "map_size_estimate",
    "MAP_BUDGET",
    "MAP_WORK_BUDGET",
]


@dataclass(frozen=True)
class StartSnap:
    """How one UAV's start became a node: what was given, the node, and how far it moved."""

    uav: int
    given: tuple[float, float] | int
    node: int
    distance: float

    @property
    def snapped(self) -> bool:
        return not isinstance(self.given, int)


@dataclass
class ThreatMap:
    """The flyable graph, the final domain and the UAVs' start nodes.

    Attributes
    ----------
    scenario : Scenario
        The scenario the map was built from.
    pos : ndarray, shape (V, 2)
        Node coordinates p(v).
    edges : ndarray, shape (E, 2)
        Edges as node id pairs ``u < v``, sorted.
    adjacency : scipy.sparse.csr_matrix, shape (V, V), bool
        Symmetric adjacency of the graph (no self-loops; loitering is a motion rule).
    neighbors : list of ndarray
        ``neighbors[v]`` is H(v) without v, sorted.
    final_domain : ndarray, shape (|D|,)
        Sorted node ids of D.
    in_domain : ndarray, shape (V,), bool
        Membership mask of D.
    chord : ndarray, shape (V, V), bool
        ``chord[u, v]`` is true for two distinct vertices of D joined by a flyable chord.
    starts : ndarray, shape (n,)
        Start node x_i^0 of each UAV.
    start_snaps : list of StartSnap
        How each start was obtained (and how far a point start moved).
    graph : networkx.Graph
        The same graph, nodes 0..V-1 with attributes ``pos``, ``in_domain``, ``border``;
        edges with ``length`` and ``kind`` (``"voronoi"`` or ``"border"``).
    """

    scenario: Scenario
    pos: np.ndarray
    edges: np.ndarray
    edge_kind: list[str]
    edge_cells: list[tuple[int, ...]]
    final_domain: np.ndarray
    starts: np.ndarray
    start_snaps: list[StartSnap]
    generators: np.ndarray
    cells: list[np.ndarray]
    removed: dict[str, int] = field(default_factory=dict)
    tol: float = 1e-9
    cut_segments: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))
    adjacency: sparse.csr_matrix = field(init=False, repr=False)
    neighbors: list[np.ndarray] = field(init=False, repr=False)
    in_domain: np.ndarray = field(init=False, repr=False)
    chord: np.ndarray = field(init=False, repr=False)
    graph: nx.Graph = field(init=False, repr=False)

    def __post_init__(self):
        self.pos = np.asarray(self.pos, dtype=float)
        if not np.all(np.isfinite(self.pos)):
            bad = int(np.nonzero(~np.isfinite(self.pos).all(axis=1))[0][0])
            raise MapError(f"{self.scenario.source or self.scenario.name}: node {bad} has the position {self.pos[bad].tolist()}: "
                           "every node position must be finite")
        V = len(self.pos)
        e = self.edges
        data = np.ones(2 * len(e), dtype=bool)
        rows = np.concatenate([e[:, 0], e[:, 1]]) if len(e) else np.zeros(0, int)
        cols = np.concatenate([e[:, 1], e[:, 0]]) if len(e) else np.zeros(0, int)
        self.adjacency = sparse.csr_matrix((data, (rows, cols)), shape=(V, V), dtype=bool)
        self.neighbors = [np.sort(self.adjacency.indices[self.adjacency.indptr[v] : self.adjacency.indptr[v + 1]]) for v in range(V)]
        self.in_domain = np.zeros(V, dtype=bool)
        self.in_domain[self.final_domain] = True
        self.chord = _chord_table(self.pos, np.asarray(self.final_domain, dtype=int), self.threats, self.tol)
        g = nx.Graph(name=self.scenario.name)
        for v in range(V):
            g.add_node(v, pos=(float(self.pos[v, 0]), float(self.pos[v, 1])), in_domain=bool(self.in_domain[v]), border=bool(self._on_border(self.pos[v])))
        for (u, v), kind, cells in zip(self.edges.tolist(), self.edge_kind, self.edge_cells):
            g.add_edge(u, v, length=float(np.linalg.norm(self.pos[u] - self.pos[v])), kind=kind, cells=cells)
        self.graph = g

    # -- basic facts -------------------------------------------------------------------
    @property
    def n_nodes(self) -> int:
        return len(self.pos)

    @property
    def n_uavs(self) -> int:
        return len(self.starts)

    @property
    def target(self) -> np.ndarray:
        return np.asarray(self.scenario.target, dtype=float)

    @property
    def threats(self) -> np.ndarray:
        """Threats as an array of rows (x, y, radius), shape (m, 3)."""
        t = self.scenario.threats
        return np.array([[th.x, th.y, th.radius] for th in t], dtype=float).reshape(-1, 3)

    @property
    def max_degree(self) -> int:
        """Δ, the largest node degree (Lemma 3.1)."""
        return int(max((len(nb) for nb in self.neighbors), default=0))

    def _on_border(self, p) -> bool:
        r = self.scenario.region
        t = self.tol
        return abs(p[0] - r.xmin) <= t or abs(p[0] - r.xmax) <= t or abs(p[1] - r.ymin) <= t or abs(p[1] - r.ymax) <= t

    def summary(self) -> str:
        """A few lines describing the map (what ``optuav map`` prints)."""
        s = self.scenario
        lines = [
            f"scenario {s.name!r}: region {s.region.as_list()}, target {tuple(s.target)}, "
            f"{len(s.threats)} threats, {self.n_uavs} UAVs",
            f"map: {self.n_nodes} nodes, {len(self.edges)} edges, max degree {self.max_degree}"
            + (
                f" (threat rule removed {self.removed.get('threat_nodes', 0)} nodes and "
                f"{self.removed.get('threat_edges', 0)} edges; {self.removed.get('unreachable_nodes', 0)} "
                "nodes that cannot reach D dropped)"
            ),
            f"final domain D: {len(self.final_domain)} vertices {self.final_domain.tolist()}, "
            f"{int(self.chord.sum() // 2)} flyable chords",
        ]
        for snap in self.start_snaps:
            if snap.snapped:
                lines.append(
                    f"uavs[{snap.uav}]: start {_fmt_pt(snap.given)} snapped to node {snap.node} "
                    f"at {_fmt_pt(self.pos[snap.node])} ({snap.distance:.4g} away)"
                )
            else:
                lines.append(f"uavs[{snap.uav}]: start node {snap.node} at {_fmt_pt(self.pos[snap.node])}")
        return "\n".join(lines)

    def to_json(self) -> dict[str, Any]:
        """The ``optuav map --json`` object, without the mission keys that need the motion model."""
        s = self.scenario
        return {
            "scenario": s.name,
            "nodes": self.pos.tolist(),
            "edges": self.edges.tolist(),
            "final_domain": self.final_domain.tolist(),
            "chords": [[int(a), int(b)] for a, b in zip(*np.nonzero(np.triu(self.chord)))],
            "starts": self.starts.tolist(),
            "start_snaps": [
                {"uav": sn.uav, "given": (list(sn.given) if sn.snapped else sn.given), "node": sn.node, "distance": sn.distance}
                for sn in self.start_snaps
            ],
            "target": [float(s.target[0]), float(s.target[1])],
            "threats": self.threats.tolist(),
            "region": s.region.as_list(),
        }


def _fmt_pt(p) -> str:
    return f"({float(p[0]):.6g}, {float(p[1]):.6g})"


# ============================================================================ geometry


def segment_point_distance(a: np.ndarray, b: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Distance from each point in ``pts`` (shape (m, 2)) to the segment [a, b]."""
    pts = np.asarray(pts, dtype=float).reshape(-1, 2)
    ab = np.asarray(b, float) - np.asarray(a, float)
    L2 = float(ab @ ab)
    if L2 == 0.0:
        return np.linalg.norm(pts - a, axis=1)
    t = np.clip(((pts - a) @ ab) / L2, 0.0, 1.0)
    proj = a + t[:, None] * ab
    return np.linalg.norm(pts - proj, axis=1)


def _pairs_near_segments(A: np.ndarray, B: np.ndarray, pts: np.ndarray, reach: float):
    """Candidate (segment, point) pairs: points within half the segment's length plus ``reach``
    of its midpoint (a KD-tree query), with their exact segment-point distances."""
    from scipy.spatial import cKDTree

    if len(A) == 0 or len(pts) == 0:
        return np.zeros(0, int), np.zeros(0, int), np.zeros(0)
    mid = (A + B) / 2
    rad = np.linalg.norm(B - A, axis=1) / 2 + reach
    hits = cKDTree(pts).query_ball_point(mid, rad)
    seg = np.repeat(np.arange(len(A)), [len(h) for h in hits])
    pt = np.fromiter((j for h in hits for j in h), dtype=int, count=len(seg))
    a, b, q = A[seg], B[seg], pts[pt]
    ab = b - a
    L2 = np.einsum("ij,ij->i", ab, ab)
    t = np.clip(np.einsum("ij,ij->i", q - a, ab) / np.where(L2 > 0, L2, 1.0), 0.0, 1.0)
    d = np.linalg.norm(q - (a + t[:, None] * ab), axis=1)
    return seg, pt, d


def _segments_clear(A: np.ndarray, B: np.ndarray, threats: np.ndarray, tol: float) -> np.ndarray:
    """Per segment [A_j, B_j]: does it stay at least each threat's radius (less tol) from its centre?"""
    ok = np.ones(len(A), dtype=bool)
    if len(threats) == 0 or len(A) == 0:
        return ok
    seg, pt, d = _pairs_near_segments(A, B, threats[:, :2], float(threats[:, 2].max()))
    bad = d < threats[pt, 2] - tol
    ok[seg[bad]] = False
    return ok


def _segment_clear(a, b, threats: np.ndarray, tol: float) -> bool:
    """True when the segment [a, b] comes no closer to any threat centre than its radius (less tol)."""
    d = segment_point_distance(a, b, threats[:, :2])
    return bool(np.all(d >= threats[:, 2] - tol))


_CHORD_CHUNK = 1 << 15


def _chord_table(pos: np.ndarray, D: np.ndarray, threats: np.ndarray, tol: float) -> np.ndarray:
    """The (V, V) chord table: two distinct vertices of D are joined when :func:`_segment_clear`
    holds for the segment between them.

    Vectorised per first vertex over the later ones and over the threats that can come
    within their radius of D's bounding disc; a (segment, threat) pair whose distance lies
    within rounding reach of the radius less ``tol`` is decided by :func:`_segment_clear`
    itself, so the table is the pairwise one."""
    V = len(pos)
    chord = np.zeros((V, V), dtype=bool)
    P = pos[D]
    band = tol + 1e-9 * (1.0 + float(np.abs(P).max(initial=0.0)))
    T = _threats_near(P, threats, band) if len(P) and len(threats) else threats
    step = max(1, _CHORD_CHUNK // max(1, len(T)))  # segments per bulk test: arrays of about _CHORD_CHUNK cells
    for a_i in range(len(D) - 1):
        rest = P[a_i + 1 :]
        ok = np.concatenate([_clear_from(P[a_i], rest[j : j + step], T, tol, band) for j in range(0, len(rest), step)])
        for j in np.nonzero(ok == 2)[0]:  # too close to call in bulk
            ok[j] = _segment_clear(P[a_i], P[a_i + 1 + j], T, tol)
        b = D[a_i + 1 :][ok == 1]
        chord[D[a_i], b] = chord[b, D[a_i]] = True
    return chord


def _threats_near(P: np.ndarray, threats: np.ndarray, slack: float) -> np.ndarray:
    """The threats whose circle (grown by ``slack``) meets the disc round the points ``P``
    (centred on their mean): no segment between two of the points can come nearer to the others."""
    c0 = P.mean(axis=0)
    rad = float(np.linalg.norm(P - c0, axis=1).max())
    return threats[np.linalg.norm(threats[:, :2] - c0, axis=1) < rad + threats[:, 2] + slack]


def _clear_from(a: np.ndarray, B: np.ndarray, T: np.ndarray, tol: float, band: float) -> np.ndarray:
    """Per segment [a, B_j]: 1 when it clears every threat of ``T`` by more than ``band``
    (radius less ``tol``), 0 when it cuts one by more than ``band``, else 2 (undecided)."""
    if len(T) == 0:
        return np.ones(len(B), dtype=np.int8)
    ab = B - a
    q = T[:, :2] - a
    L2 = np.einsum("ij,ij->i", ab, ab)
    t = np.clip((ab @ q.T) / np.where(L2 > 0, L2, 1.0)[:, None], 0.0, 1.0)
    dx = q[None, :, 0] - t * ab[:, None, 0]
    dy = q[None, :, 1] - t * ab[:, None, 1]
    margin = np.sqrt(dx * dx + dy * dy) - (T[:, 2] - tol)[None, :]
    out = np.where((margin < -band).any(axis=1), 0, np.where((margin > band).all(axis=1), 1, 2))
    return out.astype(np.int8)


def _clip(poly: list[tuple[float, float]], nrm: np.ndarray, off: float, tol: float):
    """Clip a convex polygon by the half-plane ``nrm . x <= off`` (nrm a unit vector)."""
    out = []
    m = len(poly)
    nx_, ny_ = float(nrm[0]), float(nrm[1])
    s = [nx_ * p[0] + ny_ * p[1] - off for p in poly]
    for i in range(m):
        P, Q = poly[i], poly[(i + 1) % m]
        sP, sQ = s[i], s[(i + 1) % m]
        if sP <= tol:
            out.append(P)
        if (sP < -tol and sQ > tol) or (sP > tol and sQ < -tol):
            t = sP / (sP - sQ)
            out.append((P[0] + t * (Q[0] - P[0]), P[1] + t * (Q[1] - P[1])))
    return out


def voronoi_cells(generators: np.ndarray, region, tol: float, *, source: str | None = None) -> list[np.ndarray]:
    """The Voronoi cell of each generator clipped to ``region``, as counter-clockwise
    polygons (arrays of shape (k, 2)).  Generators must be distinct; ``source`` names the
    scenario in error messages."""
    G = np.asarray(generators, dtype=float)
    tree = _tree(G)
    return [_voronoi_cell(G, i, tree, region, tol, source)[0] for i in range(len(G))]


def _tree(G: np.ndarray):
    from scipy.spatial import cKDTree

    return cKDTree(G)


def _voronoi_cell(G: np.ndarray, i: int, tree, region, tol: float, source: str | None) -> tuple[np.ndarray, int]:
    """Generator ``i``'s clipped cell and the number of half-planes it was clipped by.

    Other generators are taken nearest first (ties by index), in batches from the KD-tree,
    until one lies farther than twice the cell's radius: no farther one can cut the cell."""
    p = G[i]
    poly = [(region.xmin, region.ymin), (region.xmax, region.ymin), (region.xmax, region.ymax), (region.xmin, region.ymax)]
    rmax = max(math.hypot(x - p[0], y - p[1]) for x, y in poly)
    clips, done, k = 0, 0, min(len(G), 16)
    while done < len(G):
        batch, complete = _nearest_batch(G, p, tree, k, done)
        for j, dj in batch:
            if j == i:
                continue
            if dj > 2.0 * rmax + tol:
                return np.array(poly, dtype=float), clips
            poly = _clip(poly, (G[j] - p) / dj, float((G[j] @ G[j] - p @ p) / (2.0 * dj)), tol)
            clips += 1
            if len(poly) < 3:
                where = f"{source}: " if source else ""
                raise MapError(
                    f"{where}the Voronoi cell of generator {_fmt_pt(p)} degenerated during clipping "
                    "(generators too close to each other or to the border for floating point, relative to the region's size)"
                )
            rmax = max(math.hypot(x - p[0], y - p[1]) for x, y in poly)
        done += len(batch)
        k = len(G) if complete else min(len(G), 4 * k)
    return np.array(poly, dtype=float), clips


def _nearest_batch(G: np.ndarray, p: np.ndarray, tree, k: int, done: int) -> tuple[list[tuple[int, float]], bool]:
    """The generators ranked ``done``.. in (distance to ``p``, index) order that the ``k``
    nearest settle: all of them when k covers every generator, else those strictly nearer
    than the k-th (a tie at the k-th distance may continue past it)."""
    if k >= len(G):
        cand = np.arange(len(G))
        d = np.linalg.norm(G - p, axis=1)
    else:
        _, idx = tree.query(p, k=k)
        cand = np.sort(idx)
        d = np.linalg.norm(G[cand] - p, axis=1)
    order = np.argsort(d, kind="stable")
    ranked = [(int(cand[o]), float(d[o])) for o in order]
    if k < len(G):
        last = ranked[-1][1]
        ranked = [r for r in ranked if r[1] < last]
    return ranked[done:], k >= len(G)


class _UnionFind:
    def __init__(self, n):
        self.p = list(range(n))

    def find(self, a):
        while self.p[a] != a:
            self.p[a] = self.p[self.p[a]]
            a = self.p[a]
        return a

    def union(self, a, b):
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            self.p[max(ra, rb)] = min(ra, rb)


# ============================================================================ build


def _generators(scenario: Scenario):
    """Distinct generators: index 0 is the target, then the distinct threat centres."""
    centres: dict[tuple[float, float], int] = {}
    gens = [tuple(map(float, scenario.target))]
    for t in scenario.threats:
        key = (float(t.x), float(t.y))
        if key not in centres:
            centres[key] = len(gens)
            gens.append(key)
    return np.array(gens, dtype=float)


def build_map(scenario: Scenario) -> ThreatMap:
    """Build the threat map of a scenario (docs/model.md section 1).

    The map's size is estimated from the counts (and a sample of cells) before any work:
    see :func:`map_size_estimate`.

    Raises
    ------
    MapError
        When no vertex of the target's cell survives the threat rule, or the geometry leaves
        floating-point range (NumPy's overflow, division and invalid-value conditions are
        errors here, never warnings).
    SizeLimitError
        When the map would need more memory than :data:`MAP_BUDGET` or more clipping work
        than :data:`MAP_WORK_BUDGET` (the message names the file, the field and the estimate).
    StartError
        When a UAV's start is in D, is not a node id, or cannot reach D.
    ScenarioError
        When the final domain cannot hold all the UAVs, or a hand-built scenario fails the
        checks of a scenario file (:meth:`~optuav.scenario.Scenario.from_dict`).

    Examples
    --------
    >>> from optuav.scenario import Scenario, Region, Threat, UAV
    >>> s = Scenario("square", Region(0, 10, 0, 10), (5.0, 5.0),
    ...              threats=(Threat(2, 5), Threat(8, 5), Threat(5, 2), Threat(5, 8)),
    ...              uavs=(UAV((0.0, 0.0)),))
    >>> m = build_map(s)
    >>> len(m.final_domain)
    4
    """
    if not isinstance(scenario, Scenario):
        raise ScenarioError(f"build_map: expected a Scenario, got {type(scenario).__name__}")
    src = scenario.source or scenario.name
    _check_counts(scenario, src)
    Scenario.from_dict(scenario.to_dict(), source=src)  # a hand-built scenario gets a file's checks
    try:
        with np.errstate(over="raise", divide="raise", invalid="raise"):
            return _build_map(scenario)
    except (FloatingPointError, ZeroDivisionError, OverflowError) as exc:
        raise MapError(
            f"{src}: the map's geometry leaves floating-point range ({exc}); the coordinates, radii or "
            "distances between generators are too large or too small relative to the region"
        ) from None


# ---------------------------------------------------------------------------- size guard

MAP_BUDGET = 2 * 2**30
"""Memory budget (bytes) of building one map; past the estimate the map is refused
(:class:`~optuav.errors.SizeLimitError`) before any work."""
MAP_WORK_BUDGET = 400_000
"""Work budget of one map, in half-plane clips (about 20 s): the clips of all cells together
plus the chord checks of the target's cell, :data:`_CHECKS_PER_CLIP` to a clip."""
_SAMPLE_CELLS = 16  # cells clipped to estimate the clipping work
_CHECKS_PER_CLIP = 700  # segment-threat distance checks of the chord table that cost one clip
#: bytes per node and per generator in the memory estimate (arrays, the graph, the cells)
_BYTES_PER_NODE = 6_000
_BYTES_PER_GENERATOR = 4_000


@dataclass(frozen=True)
class MapEstimate:
    """What building a map will take, estimated before the work: ``generators`` (target and
    distinct threat centres), ``nodes`` (an upper bound, 3 per generator and the corners),
    ``bytes`` (peak memory), ``clips`` (half-plane clips) and ``chord_checks`` (segment-threat
    distances of the chord table; both None before the sample)."""

    generators: int
    nodes: int
    bytes: float
    clips: float | None = None
    chord_checks: float | None = None

    @property
    def work(self) -> float | None:
        """Clips plus chord checks, in clips (None before the sample)."""
        if self.clips is None:
            return None
        return self.clips + (self.chord_checks or 0.0) / _CHECKS_PER_CLIP


def map_size_estimate(scenario: Scenario, sample: bool = True) -> MapEstimate:
    """The estimate behind the map's size guard.

    ``nodes`` bounds the clipped diagram's vertices (at most 2 g Voronoi vertices, g border
    points and 4 corners for g generators); ``bytes`` is the dense chord table (nodes²
    booleans) plus a per-node and per-generator allowance; with ``sample`` the clipping work
    is extrapolated from :data:`_SAMPLE_CELLS` cells spread over the generators (collinear or
    clustered generators make every cell meet many others), the target's cell among them,
    and the chord checks are counted on that cell: its vertex pairs times the threats that
    can reach its bounding disc (what :func:`_chord_table` tests)."""
    gens = _generators(scenario)
    g = len(gens)
    V = 3 * g + 4
    est = MapEstimate(g, V, float(V) ** 2 + _BYTES_PER_NODE * V + _BYTES_PER_GENERATOR * g)
    if not sample or est.bytes > MAP_BUDGET:
        return est
    region = scenario.region
    tol = 1e-9 * region.diameter
    tree = _tree(gens)
    picks = np.unique(np.linspace(0, g - 1, min(g, _SAMPLE_CELLS)).round().astype(int))
    with np.errstate(over="raise", divide="raise", invalid="raise"):
        cells = [_voronoi_cell(gens, int(i), tree, region, tol, scenario.source or scenario.name) for i in picks]
        threats = _threat_array(scenario)
        k = len(cells[0][0])  # picks[0] is the target's cell
        near = len(_threats_near(cells[0][0], threats, tol)) if len(threats) else 0
    return dataclasses.replace(est, clips=float(np.mean([c for _, c in cells])) * g, chord_checks=k * (k - 1) / 2.0 * near)


def _check_counts(scenario: Scenario, src: str) -> None:
    """Refusals from the counts alone, before the scenario is re-checked or any array built."""
    g_max = len(scenario.threats) + 1
    if scenario.n_uavs > g_max + 3:
        raise ScenarioError(
            f"{scenario.n_uavs} UAVs but the final domain has at most {g_max + 3} vertices (the target's cell has "
            f"one side per other generator, {g_max - 1}, and four from the region); each UAV needs its own",
            source=src,
            field="uavs",
        )
    est = map_size_estimate(scenario, sample=False)
    _refuse_over_budget(est, src)


def _refuse_over_budget(est: MapEstimate, src: str) -> None:
    if est.bytes > MAP_BUDGET:
        raise SizeLimitError(
            f"{src}: threats: the map of {est.generators} generators needs about {est.bytes / 2**30:.3g} GiB "
            f"(up to {est.nodes} nodes, a nodes x nodes chord table), more than the budget {MAP_BUDGET / 2**30:.3g} GiB"
        )
    if est.work is not None and est.work > MAP_WORK_BUDGET:
        raise SizeLimitError(
            f"{src}: threats: the map of {est.generators} generators needs about {est.work:.3g} units of work: "
            f"{est.clips:.3g} half-plane clips (from {_SAMPLE_CELLS} sampled cells: collinear or clustered threats make "
            f"each cell meet many others) and {est.chord_checks:.3g} chord checks in the target's cell "
            f"({_CHECKS_PER_CLIP} to a clip), more than the budget {MAP_WORK_BUDGET:g}"
        )


# ---------------------------------------------------------------------------- build steps


@dataclass
class _ThreatRule:
    """What the threat rule keeps: node mask, surviving edges (with their cells), the number
    of edges cut while both ends survive, and every removed segment (for drawing)."""

    node_ok: np.ndarray
    keep_edges: dict[tuple[int, int], set[int]]
    n_threat_edges: int
    cut: list


@dataclass
class _Numbering:
    """The final node numbering: kept old ids in new order, old -> new ids, edges and D."""

    kept: np.ndarray
    new_id: np.ndarray
    edges: np.ndarray
    kinds: list[str]
    cells_of: list[tuple[int, ...]]
    D: np.ndarray


def _build_map(scenario: Scenario) -> ThreatMap:
    region, src = scenario.region, scenario.source or scenario.name
    tol = 1e-9 * region.diameter
    gens = _generators(scenario)
    _refuse_over_budget(map_size_estimate(scenario), src)
    cells = voronoi_cells(gens, region, tol, source=src)
    pos, node_of = _merge_vertices(cells, region, tol)
    edge_cells, cell_nodes = _cell_edges(cells, node_of)
    edge_cells = _split_t_junctions(edge_cells, pos, tol)
    threats = _threat_array(scenario)
    rule = _threat_rule(pos, edge_cells, threats, tol)
    D0 = _surviving_target_vertices(cell_nodes[0], rule.node_ok, src)
    reach = _reachable(rule, D0)
    provisional = _snap_point_starts(scenario, pos, rule.node_ok, D0, reach, src)
    num = _renumber(pos, reach, rule.keep_edges, D0)
    starts, snaps = _final_starts(provisional, num, src)
    tm = ThreatMap(
        scenario=scenario, pos=pos[num.kept], edges=num.edges, edge_kind=num.kinds, edge_cells=num.cells_of,
        final_domain=num.D, starts=np.array(starts, dtype=int), start_snaps=snaps, generators=gens, cells=cells,
        removed={
            "threat_nodes": int((~rule.node_ok).sum()),
            "threat_edges": rule.n_threat_edges,
            "unreachable_nodes": int(rule.node_ok.sum() - len(num.kept)),
        },
        tol=tol, cut_segments=np.array(rule.cut, dtype=float).reshape(-1, 2, 2),
    )
    _check_capacity(tm)
    return tm


def _merge_vertices(cells: list[np.ndarray], region, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Merge the polygons' vertices within ``10 tol`` into nodes (positions averaged, border
    coordinates snapped exactly onto the border); ``node_of`` maps each vertex to its node."""
    from scipy.spatial import cKDTree

    all_pts = np.concatenate(cells)
    uf = _UnionFind(len(all_pts))
    for a, b in cKDTree(all_pts).query_pairs(10 * tol):
        uf.union(a, b)
    roots = np.array([uf.find(a) for a in range(len(all_pts))])
    uniq, node_of = np.unique(roots, return_inverse=True)
    pos = np.zeros((len(uniq), 2))
    np.add.at(pos, node_of, all_pts)
    pos /= np.bincount(node_of)[:, None]
    for col, lo, hi in ((0, region.xmin, region.xmax), (1, region.ymin, region.ymax)):
        pos[np.abs(pos[:, col] - lo) <= 10 * tol, col] = lo
        pos[np.abs(pos[:, col] - hi) <= 10 * tol, col] = hi
    return pos, node_of


def _cell_edges(cells: list[np.ndarray], node_of: np.ndarray) -> tuple[dict[tuple[int, int], set[int]], list[np.ndarray]]:
    """The polygons' sides as node pairs ``u < v`` with the cells they bound, and each
    cell's node sequence (consecutive duplicates left by merging dropped)."""
    edge_cells: dict[tuple[int, int], set[int]] = {}
    start = 0
    cell_nodes = []
    for ci, c in enumerate(cells):
        ids = node_of[start : start + len(c)]
        start += len(c)
        seq = [int(v) for k, v in enumerate(ids) if v != ids[k - 1]] if len(ids) > 1 else [int(ids[0])]
        cell_nodes.append(np.array(seq))
        for k in range(len(seq)):
            u, v = seq[k], seq[(k + 1) % len(seq)]
            if u != v:
                edge_cells.setdefault((min(u, v), max(u, v)), set()).add(ci)
    return edge_cells, cell_nodes


def _threat_array(scenario: Scenario) -> np.ndarray:
    return np.array([[t.x, t.y, t.radius] for t in scenario.threats], dtype=float).reshape(-1, 3)


def _nodes_clear(pos: np.ndarray, threats: np.ndarray, tol: float) -> np.ndarray:
    """Per node: at least each threat's radius (less tol) from its centre (KD-tree pairs
    within the largest radius, so memory grows with the pairs, not nodes x threats)."""
    ok = np.ones(len(pos), dtype=bool)
    if len(threats) == 0:
        return ok
    from scipy.spatial import cKDTree

    hits = cKDTree(threats[:, :2]).query_ball_point(pos, float(threats[:, 2].max()))
    node = np.repeat(np.arange(len(pos)), [len(h) for h in hits])
    th = np.fromiter((j for h in hits for j in h), dtype=int, count=len(node))
    d = np.linalg.norm(pos[node] - threats[th, :2], axis=1)
    ok[node[d < threats[th, 2] - tol]] = False
    return ok


def _threat_rule(pos: np.ndarray, edge_cells: dict, threats: np.ndarray, tol: float) -> _ThreatRule:
    """Remove nodes strictly inside a threat circle and edges that come nearer a centre than
    its radius (docs/model.md section 1)."""
    node_ok = _nodes_clear(pos, threats, tol)
    ekeys = list(edge_cells)
    eu = np.array([u for u, _ in ekeys], dtype=int)
    ev = np.array([v for _, v in ekeys], dtype=int)
    clear = _segments_clear(pos[eu], pos[ev], threats, tol) if ekeys else np.zeros(0, bool)
    rule = _ThreatRule(node_ok, {}, 0, [])
    for j, (u, v) in enumerate(ekeys):
        if not (node_ok[u] and node_ok[v]):
            rule.cut.append((pos[u], pos[v]))
        elif not clear[j]:
            rule.n_threat_edges += 1
            rule.cut.append((pos[u], pos[v]))
        else:
            rule.keep_edges[(u, v)] = edge_cells[(u, v)]
    return rule


def _surviving_target_vertices(target_cell: np.ndarray, node_ok: np.ndarray, src: str) -> list[int]:
    D0 = sorted(v for v in set(target_cell.tolist()) if node_ok[v])
    if not D0:
        raise MapError(f"{src}: every vertex of the target's Voronoi cell lies inside a threat zone: the final domain is empty")
    return D0


def _reachable(rule: _ThreatRule, D0: list[int]) -> set[int]:
    """Surviving nodes connected to D by surviving edges (chords inside D join D itself)."""
    g0 = nx.Graph()
    g0.add_nodes_from(np.nonzero(rule.node_ok)[0].tolist())
    g0.add_edges_from(rule.keep_edges)
    reach = set(D0)
    for comp in nx.connected_components(g0):
        if comp & reach:
            reach |= comp
    return reach


def _snap_point_starts(scenario: Scenario, pos: np.ndarray, node_ok: np.ndarray, D0: list[int], reach: set[int], src: str):
    """``(uav, given, old node or None, distance)`` per UAV: starts given as points snap to
    the nearest surviving node outside D before unreachable nodes are dropped; node ids are
    kept for the final numbering."""
    in_D0 = np.zeros(len(pos), dtype=bool)
    in_D0[D0] = True
    candidates = np.nonzero(node_ok & ~in_D0)[0]
    provisional: list[tuple[int, Any, int | None, float]] = []
    for i, u in enumerate(scenario.uavs):
        if u.start_is_node:
            provisional.append((i, u.start, None, 0.0))
            continue
        if len(candidates) == 0:
            raise StartError(f"{src}: uavs[{i}].start: the map has no node outside the final domain to start from", uav=i)
        d = np.linalg.norm(pos[candidates] - np.asarray(u.start), axis=1)
        k = int(np.argmin(d))
        node = int(candidates[k])
        if node not in reach:
            raise StartError(
                f"{src}: uavs[{i}].start: {_fmt_pt(u.start)} snaps to the node at {_fmt_pt(pos[node])}, "
                f"which threat zones cut off from the final domain: UAV {i} cannot reach the target",
                uav=i,
            )
        provisional.append((i, u.start, node, float(d[k])))
        if d[k] > 0.1 * scenario.region.diameter:
            _warn_far_snap(src, i, u.start, pos[node], float(d[k]))
    return provisional


def _warn_far_snap(src: str, i: int, given, at, dist: float) -> None:
    import warnings

    from .errors import SnapWarning

    warnings.warn(
        f"{src}: uavs[{i}].start: {_fmt_pt(given)} snapped to the node at {_fmt_pt(at)}, "
        f"{dist:.4g} away (more than 10% of the region's diameter): the map has few nodes outside the final domain there",
        SnapWarning,
        stacklevel=5,
    )


def _renumber(pos: np.ndarray, reach: set[int], keep_edges: dict, D0: list[int]) -> _Numbering:
    """Drop the nodes that cannot reach D and number the rest in lexicographic order of
    their coordinates; edges sorted, ``"voronoi"`` between two cells, else ``"border"``."""
    kept = np.array(sorted(reach, key=lambda v: (pos[v, 0], pos[v, 1])), dtype=int)
    new_id = -np.ones(len(pos), dtype=int)
    new_id[kept] = np.arange(len(kept))
    edges_final = []
    for (u, v), cs in keep_edges.items():
        if new_id[u] >= 0 and new_id[v] >= 0:
            a, b = sorted((int(new_id[u]), int(new_id[v])))
            edges_final.append((a, b, tuple(sorted(cs))))
    edges_final.sort()
    return _Numbering(
        kept=kept,
        new_id=new_id,
        edges=np.array([(a, b) for a, b, _ in edges_final], dtype=int).reshape(-1, 2),
        kinds=["voronoi" if len(cs) >= 2 else "border" for _, _, cs in edges_final],
        cells_of=[cs for _, _, cs in edges_final],
        D=np.sort(new_id[D0]),
    )


def _final_starts(provisional, num: _Numbering, src: str) -> tuple[list[int], list[StartSnap]]:
    """Start nodes in the final numbering; node-id starts checked against it."""
    in_D = np.zeros(len(num.kept), dtype=bool)
    in_D[num.D] = True
    starts, snaps = [], []
    for i, given, node, dist in provisional:
        if node is None:
            if given >= len(num.kept):
                raise StartError(f"{src}: uavs[{i}].start: node id {given} out of range (the map has nodes 0..{len(num.kept) - 1})", uav=i)
            if in_D[given]:
                raise StartError(f"{src}: uavs[{i}].start: node {given} is in the final domain; a UAV must start outside it", uav=i)
            node_final = int(given)
        else:
            node_final = int(num.new_id[node])
        starts.append(node_final)
        snaps.append(StartSnap(i, given, node_final, dist))
    return starts, snaps


def _split_t_junctions(edge_cells, pos, tol):
    """Split every edge at the nodes that lie inside it (T-junctions left by merging)."""
    keys = list(edge_cells)
    A = pos[[u for u, _ in keys]]
    B = pos[[v for _, v in keys]]
    seg, pt, d = _pairs_near_segments(A, B, pos, 10 * tol)
    inner: dict[int, list[int]] = {}
    for j, w, dist in zip(seg.tolist(), pt.tolist(), d.tolist()):
        u, v = keys[j]
        if dist <= 10 * tol and w != u and w != v:
            ab = pos[v] - pos[u]
            t = float((pos[w] - pos[u]) @ ab / (ab @ ab))
            if 1e-12 < t < 1 - 1e-12:
                inner.setdefault(j, []).append(w)
    out: dict[tuple[int, int], set[int]] = {}
    for j, (u, v) in enumerate(keys):
        cs = edge_cells[(u, v)]
        if j not in inner:
            out.setdefault((u, v), set()).update(cs)
            continue
        ab = pos[v] - pos[u]
        chain = [u] + sorted(inner[j], key=lambda w: float((pos[w] - pos[u]) @ ab)) + [v]
        for p, q in zip(chain[:-1], chain[1:]):
            out.setdefault((min(p, q), max(p, q)), set()).update(cs)
    return out


def final_capacity(tm: ThreatMap) -> int:
    """How many UAVs the final domain can hold under the scenario's direction rule."""
    return len(max_separated_set(tm, list(tm.final_domain)))


def _check_capacity(tm: ThreatMap) -> None:
    m = tm.scenario.mission
    n = tm.n_uavs
    D = len(tm.final_domain)
    src = tm.scenario.source or tm.scenario.name
    if n > D:
        raise ScenarioError(
            f"{n} UAVs but the final domain has only {D} vertices (each UAV needs its own final vertex)",
            source=src,
            field="uavs",
        )
    if m.direction == "min_separation" and m.min_separation_deg > 0:
        cap = final_capacity(tm)
        if n > cap:
            raise ScenarioError(
                f"{n} UAVs but at most {cap} vertices of the final domain are pairwise "
                f"{m.min_separation_deg:g} degrees apart (mission.min_separation_deg)",
                source=src,
                field="uavs",
            )


def as_map(problem) -> ThreatMap:
    """A ThreatMap from a map, a scenario, or a scenario file path.

    Raises
    ------
    OptuavError
        For anything else (and the scenario's own errors)."""
    from pathlib import Path

    from .errors import OptuavError

    if isinstance(problem, ThreatMap):
        return problem
    if isinstance(problem, (str, Path)):
        problem = load_scenario(problem)
    if isinstance(problem, Scenario):
        return build_map(problem)
    raise OptuavError(f"expected a ThreatMap, a Scenario or a scenario path, got {type(problem).__name__}")
