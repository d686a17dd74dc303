"""The compiled problem: the model built from the file, with its reach plan proved.

This is the one way to get a `Problem` the pipeline can use: build the grids and
canonical dynamics (`symctl.model.problem.build_problem`), prove what the reach
method needs (`symctl.proofs.reach.plan_reach`), and return a copy of the
problem that carries the plan.  Nothing is mutated along the way.  A plan proved
before for the same file, overrides and code is read back instead
(`symctl.proofs.cache`): sympy is then not even imported.
"""

from __future__ import annotations

import dataclasses

from symctl.collect import paused_collection
from symctl.model.problem import Problem, build_problem
from symctl.proofs.cache import load_plan, store_plan
from symctl.spec.expand import FlatProblem


def compile_problem(flat: FlatProblem) -> Problem:
    """Grids, parsed dynamics, index sets and reach plan of a flat problem (ProblemError on
    bad input)."""
    with paused_collection():  # `symctl.collect`
        problem = build_problem(flat)
        plan = load_plan(problem)
        if plan is None:
            from symctl.proofs.reach import plan_reach

            plan = plan_reach(problem)
            store_plan(problem, plan)
        return dataclasses.replace(problem, reach=plan)
