"""Team coordination on the robots' score fields: prioritised planning in space and time.

grid (the cells and moves), potential (each robot's cost-to-go from its field), slots (where
robots sharing an object end), spacetime (one robot among the planned ones), prioritised (the
team), smoothing (shortcuts that keep every clearance). docs/coordination.md says why.
"""
from lhd.coordination.grid import CoordinationGrid, coordination_grid, grid_shape
from lhd.coordination.prioritised import CoordinationResult, prioritised_plan, robot_goals

__all__ = ["CoordinationGrid", "CoordinationResult", "coordination_grid", "grid_shape", "prioritised_plan",
           "robot_goals"]
