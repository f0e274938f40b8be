"""Baseline planners of the paper's Table II, each behind lhd's Planner interface and judged by
lhd.planning.validation.validate_plan like lhd itself: `eecbs` (grid MAPF on a 32 x 32 grid: the
official EECBS binary when given, else a disc-aware focal CBS on PyPI pymapf) and `ompl`
(RRT-Connect in the team's joint space, prioritised RRT* in space-time, PyPI ompl)."""
