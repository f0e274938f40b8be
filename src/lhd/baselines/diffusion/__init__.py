"""The paper's learned baselines of Table II, written anew from their papers (lhd's own code).

One trajectory model serves all four (model.py: a temporal U-Net over 64 waypoints, conditioned
on the map image and the starts and goals; schedule.py: DDPM with MPD's 25-step exponential
schedule, epsilon prediction), trained on expert trajectories of lhd's oracle planner (data.py,
train.py). The planners (planners.py), each a lhd.baselines.base.BaselinePlanner judged by
validate_plan:

- dm:  the joint model of the team (state 2N), no guidance;
- mpd: the single-robot model with cost guidance in the last reverse steps (costs.py), each robot
       sampled independently plus a distance-based inter-robot cost, the best of a batch kept;
- mmd: conflict-based search over robots with MPD as the low-level planner (search.py);
- smd: the joint model with a projection onto the feasible set at the last reverse steps
       (projection.py: an augmented Lagrangian in PyTorch).

Data flows one way: expert data -> training -> checkpoint -> sampling (+ guidance / search /
projection) -> waypoints (T, N, 2) -> BaselinePlanner (time stamps, validate_plan).
"""
