"""`ompl-rrtc`: RRT-Connect (Kuffner and LaValle 2000) in the joint configuration space of the team.

One state is every robot's position (2N dimensions, [-1, 1] each); a state is valid when every
robot keeps r from the obstacles and the border and every pair keeps d_safe; a motion (all
robots moving linearly together) is checked exactly (lhd.baselines.ompl_common.team_clear), not
at sampled points. The first solution is shortcut with OMPL's PathSimplifier in the time left (at
most a second). The path's straight joint segments become synchronised waypoints, time-stamped at
max_speed (each segment as long as its fastest robot needs).
"""
from __future__ import annotations

import time

import numpy as np

from lhd.baselines.base import BaselineFailure, BaselinePlanner
from lhd.baselines.ompl_common import box_space, load_ompl, path_states, set_state, state_array, team_clear
from lhd.planning.interface import Problem


class JointRRTConnectPlanner(BaselinePlanner):
    method = "ompl-rrtc"
    solver = "ompl RRTConnect (joint space)"

    def __init__(self, goal_source: str = "true", time_budget: float = 180.0, range_: float = 0.3, **kw):
        super().__init__(goal_source, time_budget, **kw)
        self.range = range_

    def _space_information(self, ob, problem: Problem):
        n, robot, scene = problem.num_robots, self.config.robot, problem.scene
        space = box_space(ob, [-1.0] * 2 * n, [1.0] * 2 * n)
        si = ob.SpaceInformation(space)

        def valid(state) -> bool:
            p = state_array(state, 2 * n).reshape(n, 2)
            return team_clear(scene, p, p, robot.radius, robot.safe_distance)

        class Motion(ob.MotionValidator):
            def checkMotion(self, s1, s2, *_):
                a, b = state_array(s1, 2 * n).reshape(n, 2), state_array(s2, 2 * n).reshape(n, 2)
                return team_clear(scene, a, b, robot.radius, robot.safe_distance)

        si.setStateValidityChecker(valid)
        si.setMotionValidator(Motion(si))
        si.setup()
        return si

    def solve(self, problem: Problem, goals: np.ndarray, deadline: float, rng: np.random.Generator) -> np.ndarray:
        ob, og = load_ompl()
        if hasattr(ob, "RNG") and hasattr(ob.RNG, "setSeed"):
            ob.RNG.setSeed(int(rng.integers(1, 2 ** 31)))
        si = self._space_information(ob, problem)
        pdef = ob.ProblemDefinition(si)
        start, goal = si.allocState(), si.allocState()
        set_state(start, problem.starts.ravel())
        set_state(goal, np.asarray(goals).ravel())
        if not si.isValid(goal):
            raise BaselineFailure("the joint goal is in collision (an obstacle, the border or two goals too close)")
        pdef.setStartAndGoalStates(start, goal)
        planner = og.RRTConnect(si)
        planner.setRange(self.range)
        planner.setProblemDefinition(pdef)
        planner.setup()
        planner.solve(max(deadline - time.perf_counter(), 0.01))
        if not pdef.hasExactSolution():
            raise BaselineFailure("RRT-Connect found no joint path in the time budget")
        path = pdef.getSolutionPath()
        left = deadline - time.perf_counter()
        if left > 0.05:
            og.PathSimplifier(si).simplify(path, min(left, 1.0))
        return path_states(path, 2 * problem.num_robots).reshape(-1, problem.num_robots, 2)
