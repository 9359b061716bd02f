"""Falsification: search a sweep file's box of mismatch keys and initial states for a run that violates a
requirement, and for the violating point nearest to nominal (``nlmpc-mj falsify``, docs/falsification.md).

Three seams, kept apart as PSY-TaLiRo keeps them: the simulation (:mod:`.evaluate`: values to a results row on
the workers, and the row to its robustness), the optimiser (:mod:`.optimizers`: points of the unit box to the
next points, knowing nothing of the robot) and the search that joins them (:mod:`.search`, :mod:`.nearest`).
:mod:`.space` maps the unit box to the keys' values; :mod:`.outputs` writes what a search found.

The Python API::

    from nlmpc_mj.falsification import evaluate, falsify, search_space
    from nlmpc_mj.robustness.runner import executor
    from nlmpc_mj.robustness.spec import load_sweep

    sweep = load_sweep("problem.toml")
    with executor(2) as pool:
        result = falsify(sweep, "nlmpc", "cmaes", budget=200, seed=0, pool=pool)
        print(result.falsified, result.simulations)
        space = search_space(sweep)
        rows = evaluate(sweep, "nlmpc", [space.values(space.nominal)], pool)
"""

from nlmpc_mj.falsification.evaluate import Evaluation, evaluate
from nlmpc_mj.falsification.optimizers import OPTIMIZERS, make_optimizer
from nlmpc_mj.falsification.search import FalsifyResult, falsify
from nlmpc_mj.falsification.space import Dimension, Space, search_space

__all__ = [
    "OPTIMIZERS",
    "Dimension",
    "Evaluation",
    "FalsifyResult",
    "Space",
    "evaluate",
    "falsify",
    "make_optimizer",
    "search_space",
]
