"""demonet-planner-reach: planners over the reachability of the learned net (dfs-tree, bfs, astar)."""

from __future__ import annotations

from demonet import Implementation, hookimpl
from demonet.contract.interfaces import PartialGoals

from .search import AStarPlanner, BfsPlanner, DfsTreePlanner

__all__ = ["AStarPlanner", "BfsPlanner", "DfsTreePlanner"]


@hookimpl
def demonet_planner_implementations() -> list[Implementation]:
    return [
        Implementation("dfs-tree", lambda options: DfsTreePlanner(),
                       "the paper's method: whole reachability tree, DFS, every path, first shortest",
                       provides=(PartialGoals,)),
        Implementation("bfs", lambda options: BfsPlanner(),
                       "breadth-first over the reachability graph: every shortest plan", provides=(PartialGoals,)),
        Implementation("astar", lambda options: AStarPlanner(),
                       "A*: grounded scenes over bit-set markings with a token-group landmark bound; other nets with "
                       "a marking-equation bound and stubborn sets", provides=(PartialGoals,)),
    ]
