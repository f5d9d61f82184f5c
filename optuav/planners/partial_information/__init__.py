"""The partial-information planner: consensus on the formation centre and iterated best
responses over the reduced state I = (y, a) (paper Sec. IV, the Partial Information Algorithm,
eqs. (3)-(6), Lemma 4.1; docs/model.md sections 5 and 6).

Reduced state and predictor
---------------------------
UAV i knows its own node y_i^k and its estimate a_i^k of the formation centre.  Writing the
centre as a = (p(y) + (n−1) b)/n, where b is the centre of the *other* UAVs as UAV i estimates
it (b = (n a − p(y))/(n−1), the feature of docs/model.md section 7), the pair (y, a) and the pair
(y, b) carry the same information.  :func:`reduced_dp` works on (y, b) with b on the grid Z
of step h (the paper's φ).  We snap b rather than a on purpose: UAV i's own influence on the
centre, |Δp|/n, falls below any reasonable grid step for large teams, and snapping a would
hide UAV i's own choice from its DP; snapping b quantises only what UAV i cannot change.

The predictor of eq. (6), ψ_i(a^k, u^k), is the transition of b: a row-stochastic matrix
Ψ_i^k over the feature values of stage k and k+1, so that

    â^{k+1} = (p(u^k) + (n−1) b^{k+1}) / n,   b^{k+1} ~ Ψ_i^k(b^k, ·).

In this planner the others keep their announced paths, so Ψ is deterministic: b^{k+1} is
the estimate of the others' centre at stage k+1 from the consensus over the announced paths,
and the centre moves by UAV i's own deviation over n.  The NDP planner reuses
:func:`reduced_dp` with a learned stochastic Ψ.  The Bellman equation (step 2a-i) is

    J_N(y, b) = ||a(y, b) − ω||²                 (y a final vertex UAV i may take)
    J_k(y, b) = α^k ||a(y, b) − ω||² + min_{u ∈ U_i^{k+1}(y)} Σ_b' Ψ_i^k[b, b'] J_{k+1}(u, b'),

one sparse min-reduction per stage over R_i^k × Z_k (Z_k: the feature values in use at stage
k), so an iteration costs O(n N |R| |Z| Δ) (Lemma 4.1), polynomial in n.

The algorithm
-------------
* Iteration 1 (no communication): each UAV plans alone; its own position stands for the
  centre (``self_weight = 1``).
* Iteration t > 1: the consensus protocol (eq. (3); ``scenario.consensus``: topology or
  edges, duration T, snr with the planner's seed) runs stage by stage over the paths
  announced at t − 1, z(T) = exp(−L T) p(x^k) (+ noise), and gives each UAV its predicted
  centre trajectory â_i^0..â_i^N; each UAV re-plans by :func:`reduced_dp` (step 2a-i/ii).
  ``update="sequential"`` (default): the UAVs re-plan one at a time, in index order, each
  after a fresh protocol run over the latest announced paths (Gauss-Seidel);
  ``"simultaneous"``: one protocol run per iteration and every UAV re-plans against it
  (Jacobi).  A UAV changes its path only when its estimated cost drops by more than ``tol``
  (relative), so that ties never make the paths cycle.
* Local search (step 2a-iii): when an iteration leaves every path unchanged, one UAV's
  path (seeded choice) is perturbed on a stretch x^k..x^{k+Δ} (Δ = ``stretch``, end points
  kept), the others then re-plan in turn; the perturbation is kept when the team's estimated
  cost (the mean over UAVs of Σ_k w_k ||â_i^k − ω||², a consensus quantity) falls.  Up to
  ``local_search_tries`` perturbations per stall (default min(max(6, 2n), 20)).
* Stop when an iteration returns the paths of the previous one ("converged"), or after
  ``iterations`` iterations ("max_iterations"), or at ``time_limit`` ("time_limit").

Terminal direction rules (the team's mechanism)
-----------------------------------------------
The direction rule (distinct final vertices / minimum bearing separation) couples the UAVs
and cannot be left to the centre estimate.  The mechanism:

1. Before iteration 1, the final vertices are *assigned* at a higher level (the paper assumes
   the time over target and the arrival slots are settled beforehand): each UAV's solo cost
   of ending at each vertex of D (a forward DP) is computed, and the assignment minimises the
   sum of these costs (Hungarian method) for ``distinct_vertices``; for ``min_separation`` a
   backtracking search takes the first compatible assignment in order of preference (when
   the time limit is spent before, the feasibility check's assignment).  In iteration 1 each
   UAV ends at its assigned vertex.
2. From iteration 2 on, the announced final vertices are shared information (a discrete
   message beside the consensus on the centre): a UAV only picks a final vertex compatible
   with the others' announced finals (``terminal_compatible``).  In the simultaneous update,
   proposals are accepted in UAV index order; a proposal that conflicts with a final
   accepted before it is re-planned against the accepted ones (its old path always remains
   admissible, so this cannot fail).
3. With ``collision_free``, the announced nodes of the others are shared as well and a UAV
   avoids them at stages 1..N−1; iteration 1's solo paths are repaired in index order
   (each UAV re-plans avoiding the UAVs before it).

So every iteration's joint path is admissible (``validate`` passes).

The grid
--------
``grid`` (h) defaults to min(width, height)/(100 n): the paper's integer coordinates on its
100 × 100 region, refined by the team size.  The reason: when UAV i changes its node the
centre moves by |Δp|/n, and UAV i compares its options through 2 (a − ω)·Δp/n, so the
error of the snapped b must stay well below |a − ω|, which shrinks as the team closes in.
With h = 1 at n = 30 the snapping error made UAVs "improve" on ties and the paths never
repeated (measured on the benchmark's ring maps; h = 1/30 converged in 9 iterations).  Only
the grid points in use are enumerated, so |Z_k| stays small and the run time does not
depend on h.
The package's modules follow these steps: :mod:`optuav.planners.kernels` (the best response on (y, b) and
the assignment of final vertices, shared with NDP), :mod:`.settings` (update rules, grid),
:mod:`.protocol` (the consensus estimates),
:mod:`.team` (re-planning, repair, local search) and :mod:`.algorithm` (the loop).
"""

from ..kernels import ReducedDP, assign_finals, reduced_dp, solo_final_costs
from .algorithm import solve_partial_information
from .protocol import protocol_estimates
from .settings import UPDATES, default_grid_step

__all__ = ["ReducedDP", "reduced_dp", "solo_final_costs", "assign_finals", "protocol_estimates", "default_grid_step", "solve_partial_information", "UPDATES"]
