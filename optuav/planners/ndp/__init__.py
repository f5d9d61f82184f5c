"""The neuro-dynamic programming planner (paper Sec. V, the NDP Algorithm; docs/model.md section 7),
one module per step of the algorithm:

* :mod:`.model` — Step 1 and the reduced state: the motion model (U_i^k, R_i^k), the
  consensus matrix of eq. (3), the feature b_i = (n a_i − p(y_i))/(n − 1) on the grid Z;
* :mod:`.predictor` — the linear architecture (Sec. V.B): the predictor Ψ_i^k and its
  initial rule;
* :mod:`.policy` — 2a-i policy improvement: the stochastic backward DP over (y, b);
* :mod:`.coordination` — the team's joint rules (ours): the terminal direction rule and the
  collision repair where the team's paths are formed;
* :mod:`.simulation` — 2a-ii value iteration: quasi-Monte Carlo runs with active exploration
  and the noisy consensus protocol;
* :mod:`.update` — 2a-iii temporal difference: the counted training set moves Ψ;
* :mod:`.algorithm` — the loop, the presets and the stopping rule: :func:`solve_ndp`;
* :mod:`.size` — the memory estimate checked before any work and the measure of the tables;
* :mod:`.clock` — the time limit, checked inside every phase.

docs/ndp.md describes the algorithm as built and what is ours beyond the paper.
"""

from .algorithm import PRESETS, solve_ndp
from .coordination import greedy_paths, improve_team, repair_collisions
from .model import NDPModel, build_model, default_ndp_grid_step, start_features
from .policy import NDPPolicy, TeamDP, TeamMoves, policy_improvement
from .predictor import INITS, Predictor, partial_plans, solo_plans, solo_trajectories
from .simulation import qmc_draws, simulate
from .size import NDP_BUDGET, estimate, size_check
from .update import temporal_difference, training_set

__all__ = [
    "solve_ndp",
    "PRESETS",
    "NDP_BUDGET",
    "estimate",
    "size_check",
    "NDPModel",
    "build_model",
    "default_ndp_grid_step",
    "start_features",
    "Predictor",
    "INITS",
    "solo_plans",
    "partial_plans",
    "solo_trajectories",
    "NDPPolicy",
    "TeamDP",
    "TeamMoves",
    "policy_improvement",
    "improve_team",
    "greedy_paths",
    "repair_collisions",
    "qmc_draws",
    "simulate",
    "training_set",
    "temporal_difference",
]
