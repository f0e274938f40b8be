"""All tunable settings of lhd in one typed place.

Units: lengths are workspace units (the map is the square [-1, 1]^2; one unit
is 9 m when reporting metres), times of the heat equation are in units^2
(t = sigma^2 / 2), speeds in units per second.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any

WORKSPACE_EXTENT = (-1.0, 1.0)   # both axes
METRES_PER_UNIT = 9.0            # paper: the 2x2 workspace is 18x18 m


class ConfigError(ValueError):
    """Impossible or inconsistent settings."""


def _check(cfg, positive=(), non_negative=(), at_least_one=(), unit=(), optional=()) -> None:
    """Raise ConfigError naming the first field of `cfg` out of its range: `positive` > 0,
    `non_negative` >= 0, `at_least_one` >= 1, `unit` in [0, 1]; the fields named in `optional`
    may also be None (their default rule applies). Returns `cfg`."""
    for names, ok, what in ((positive, lambda v: v > 0, "must be positive"),
                            (non_negative, lambda v: v >= 0, "must be >= 0"),
                            (at_least_one, lambda v: v >= 1, "must be >= 1"),
                            (unit, lambda v: 0 <= v <= 1, "must be in [0, 1]")):
        for name in names:
            value = getattr(cfg, name)
            if value is None and name in optional:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"{name} must be a number, got {value!r}")
            if not ok(value):
                raise ConfigError(f"{name} {what}, got {value}")
    return cfg


def _check_families(cfg) -> None:
    """A data config's families: known names, one weight each, weights >= 0 that do not all vanish."""
    from lhd.scenes.families import FAMILIES
    if len(cfg.families) != len(cfg.family_weights) or not cfg.families:
        raise ConfigError("families and family_weights must have the same, non-zero length")
    unknown = [f for f in cfg.families if f not in FAMILIES]
    if unknown:
        raise ConfigError(f"unknown map family {unknown[0]!r} in families; choose from {', '.join(FAMILIES)}")
    if any(w < 0 for w in cfg.family_weights) or sum(cfg.family_weights) <= 0:
        raise ConfigError(f"family_weights must be >= 0 and not all 0, got {cfg.family_weights}")


@dataclass(frozen=True)
class RobotConfig:
    radius: float = 0.05          # robot disk radius r (units)
    d_safe: float | None = None   # minimum centre distance between robots; None -> 2 r
    heat_margin: float | None = None  # insulators are inflated by radius + heat_margin; None -> min(0.03, 0.6 r)
    inflation_cap: float | None = None  # ... but by at most max(r, this) (units): on a grid map 0.45 cell, so that
                                        # every one-cell passage a robot of r < cell / 2 fits through stays open

    @property
    def safe_distance(self) -> float:
        return 2.0 * self.radius if self.d_safe is None else self.d_safe

    @property
    def margin(self) -> float:
        """The heat margin used (units): heat_margin, or min(0.03, 0.6 r) when None."""
        return min(0.03, 0.6 * self.radius) if self.heat_margin is None else self.heat_margin

    @property
    def inflation(self) -> float:
        """How far the insulators are inflated (units): r + margin, capped at max(r, inflation_cap)."""
        if self.inflation_cap is None:
            return self.radius + self.margin
        return min(self.radius + self.margin, max(self.radius, self.inflation_cap))

    def resolved(self) -> "RobotConfig":
        """The same settings with every None default replaced by the value used."""
        return replace(self, d_safe=self.safe_distance, heat_margin=self.margin)

    def validate(self) -> "RobotConfig":
        if isinstance(self.radius, (int, float)) and not self.radius > 0:
            raise ConfigError(f"robot radius must be positive, got {self.radius}")
        return _check(self, positive=("radius", "d_safe", "inflation_cap"), non_negative=("heat_margin",),
                      optional=("d_safe", "heat_margin", "inflation_cap"))


@dataclass(frozen=True)
class HeatConfig:
    num_levels: int = 20          # L noise levels (paper: 20)
    sigma_min: float = 0.02       # smallest sigma (units)
    sigma_max: float = 1.0        # largest sigma (units)
    # time stepping of lhd.heat.solver.SplitHeatSolver (its docstring says why each method where)
    first_substeps: int = 2       # backward-Euler steps from t = 0 to the first level
    exact_from_cells: float = 0.7 # later levels with sigma >= this many cells: exact 1-D steps in Strang splitting
    smooth_from_sigma: float = 0.33  # levels with sigma >= this (units): backward Euler again
    substeps: int = 1             # backward-Euler steps per level after the first
    split_substeps: int = 2       # Strang steps per split level of sigma in [band_from_cells, band_to_cells)
    split_substeps_outside: int = 1  # Strang steps per split level outside that band
    band_from_cells: float = 2.5
    band_to_cells: float = 8.0

    def validate(self) -> "HeatConfig":
        _check(self, positive=("sigma_min", "sigma_max", "smooth_from_sigma"),
               non_negative=("exact_from_cells", "band_from_cells", "band_to_cells"),
               at_least_one=("num_levels", "substeps", "split_substeps", "split_substeps_outside", "first_substeps"))
        if not self.sigma_min <= self.sigma_max:
            raise ConfigError(f"need 0 < sigma_min <= sigma_max, got {self.sigma_min}, {self.sigma_max}")
        if not self.band_from_cells <= self.band_to_cells:
            raise ConfigError(f"need band_from_cells <= band_to_cells, got {self.band_from_cells}, {self.band_to_cells}")
        return self


@dataclass(frozen=True)
class SamplerConfig:
    steps_per_level: int = 16     # K annealed Langevin steps per level (Algorithm 1)
    settle_steps: int = 150       # extra steps at sigma_min while any robot is still away from its goal
    step_scale: float = 0.3       # alpha_t = step_scale * sigma_t  (alpha_t proportional to sigma_t)
    noise_scale: float = 0.05     # noise std = noise_scale * alpha_t, capped at noise_cap
    noise_cap: float = 0.002      # units per step
    max_step: float = 0.02        # trust region: largest score displacement per step (units)
    pursuit: float = 0.5          # robots not yet arrived move at least pursuit * max_step along the score
    d_margin_factor: float = 1.35 # d_margin = factor * d_safe (paper: slightly larger than d_safe)
    barrier_gain: float = 0.0025  # inter-robot displacement gain * (x_i - x_j) / d^2 (units^2; 0: no guidance)
    yield_weight: float = 0.35    # share of a pair's repulsion taken by the higher-priority robot
    swirl: float = 0.6            # tangential (right-hand) share of repulsion that breaks head-on symmetry
    arrive_tol: float | None = None  # a robot counts as arrived within this distance; None -> goal_eps / 2
    settle_tol: float | None = None  # settling goes on until every robot is within this; None -> goal_eps / 5
    stall_steps: int = 10         # two travelling robots face to face, both still this many steps: a deadlock
    retreat_steps: int = 15       # ... the lower-priority one backs away along -s this many steps (0: never)
    goal_eps: float = 0.05        # success: final distance to goal <= goal_eps
    max_speed: float = 0.5        # units/s, for time stamps of the waypoints
    restarts: int = 1             # a pass that leaves a robot not arrived is run again (new noise), up to this many times
    restart_max_robots: int = 16  # ... for teams of at most this many (a second pass costs a whole one: 0.13 s at 30)
    step_cap: float = 2.0         # a whole step (drift + guidance + noise) is at most step_cap * max_step long
    shield_slack: float = 1.02    # the shields keep robots step-wise at least shield_slack * r from obstacles
                                  # and shield_slack * d_safe apart (the validator checks r and d_safe)
    trust_region: bool = True     # cap the drift at max_step and the step at step_cap * max_step (off: Eq. 4 as is)
    obstacle_shield: bool = True  # hold back steps that would touch an obstacle (off: the validator will see it)
    pair_shield: bool = True      # hold back the lower-priority robot of a pair that would come closer than d_safe
    tail_pursuit: bool = False    # the pursuit floor only in the field's far tail, sigma^2 |s| > tail_ratio sigma
    anneal_field: bool = True     # the drift reads the level's field (Eq. 3); False: always the smallest level's
                                  # (Varadhan: its direction is the geodesic one), the schedule then sets the noise
    tail_ratio: float = 0.5       # ... (near the level's mode the drift is Gaussian; a floor there makes robots orbit it)

    @property
    def arrival_tolerance(self) -> float:
        """arrive_tol used (units): arrive_tol, or goal_eps / 2 when None."""
        return self.goal_eps / 2 if self.arrive_tol is None else self.arrive_tol

    @property
    def settle_tolerance(self) -> float:
        """settle_tol used (units): settle_tol, or goal_eps / 5 when None."""
        return self.goal_eps / 5 if self.settle_tol is None else self.settle_tol

    def resolved(self) -> "SamplerConfig":
        """The same settings with every None default replaced by the value used."""
        return replace(self, arrive_tol=self.arrival_tolerance, settle_tol=self.settle_tolerance)

    def validate(self) -> "SamplerConfig":
        positive = ("step_scale", "max_step", "goal_eps", "max_speed")
        non_negative = ("barrier_gain", "settle_steps", "noise_scale", "noise_cap", "swirl", "pursuit", "retreat_steps", "restarts",
                        "restart_max_robots")
        optional = ("arrive_tol", "settle_tol")
        _check(self, positive=positive + optional, non_negative=non_negative,
               at_least_one=("steps_per_level", "stall_steps"), unit=("yield_weight",),
               optional=optional)
        if self.d_margin_factor < 1.0:
            raise ConfigError("d_margin_factor must be >= 1 (d_margin slightly larger than d_safe)")
        if not self.tail_ratio > 0:
            raise ConfigError(f"tail_ratio must be positive, got {self.tail_ratio}")
        if self.step_cap < 1.0 or self.shield_slack < 1.0:
            raise ConfigError(f"step_cap and shield_slack must be >= 1, got {self.step_cap}, {self.shield_slack}")
        return self


@dataclass(frozen=True)
class CoordinationConfig:
    """How the team is coordinated on its score fields (lhd.coordination; docs/coordination.md).

    method "langevin": the paper's annealed Langevin sampler with its barrier (lhd.planning.sampler);
    "prioritised": prioritised planning in space and time on a grid of the workspace, each robot's
    cost-to-go the navigation potential of its own score field, then smoothed (lhd.coordination)."""
    method: str = "prioritised"
    cell: float = 0.0625          # grid cell (units; 32 x 32 on the paper's maps), rounded to whole field cells
                                  # that divide the field grid (a grid map: its own cells)
    field_weight: float = 0.5     # a move against the field's direction costs up to 1 + 2 field_weight its length
    wait_cost: float = 0.5        # a wait step costs this many cells of path
    heuristic_weight: float = 2.0  # weighted A*: the cost-to-go counts this many times (1: plain A*)
    search: str = "sipp"          # one robot's search: "sipp" (safe intervals) or "astar" (every (cell, step))
    ordering: str = "in-the-way"  # first ordering: "in-the-way" (goals on fewer others' paths first) or "longest"
    restarts: int = 40            # orderings tried (a robot that found no path goes first next time)
    budget_s: float = 5.0         # wall-time budget of the search (s); then the best ordering found is kept
    repair_s: float = 5.0         # then the neighbourhood repair of robots still without a plan (s; 0: none)
    max_expansions: int = 10000   # space-time A* states expanded per robot before it gives up
    start_penalty: float = 4.0     # cells of path: a move onto the start of a robot planned later costs this much more
    final_expansions: int = 100000  # a robot still without a plan after the orderings: one deeper search, last
    horizon: float = 4.0          # a robot's plan may take at most horizon x (its path + N) steps
    slack: float = 1.02           # robots are kept slack * d_safe apart, and slack * r from obstacles
    slot_depth_weight: float = 20.0  # a shared object's slot d off an instance's centre costs this x d of path
                                    # (robots take instance centres first: Table III 12 x 1 at 25, 0.958 vs 0.875 with 1)
    wall_band: float = 0.05       # estimated obstacles: moves within this of their edge cost up to 2x (units)
    estimated_margin: float = 0.0156  # obstacles seen in the image (learned) are kept this much further (units:
                                      # half a cell of the network's 64 x 64 grid)
    smooth: bool = True           # shortcut each path where the straight line keeps every clearance
    fallback: bool = True         # prioritised: a robot left without a plan -> the Langevin sampler also runs,
                                  # the team with more robots at their goals is kept

    def validate(self) -> "CoordinationConfig":
        if self.method not in COORDINATION_METHODS:
            raise ConfigError(f"coordination must be one of {', '.join(COORDINATION_METHODS)}, got {self.method!r}")
        _check(self, positive=("cell", "budget_s", "horizon"), non_negative=("field_weight", "wait_cost", "restarts",
                                                                          "repair_s", "estimated_margin", "wall_band",
                                                                          "slot_depth_weight", "final_expansions", "start_penalty"),
               at_least_one=("max_expansions",))
        if self.search not in ("sipp", "astar"):
            raise ConfigError(f"search must be sipp or astar, got {self.search!r}")
        if self.ordering not in ("in-the-way", "longest"):
            raise ConfigError(f"ordering must be in-the-way or longest, got {self.ordering!r}")
        if self.slack < 1.0 or self.heuristic_weight < 1.0:
            raise ConfigError(f"slack and heuristic_weight must be >= 1, got {self.slack}, {self.heuristic_weight}")
        return self


COORDINATION_METHODS = ("langevin", "prioritised")
VIEWS = (1, 2, 4, 8)         # the learned field's test-time views: subgroups of the square's 8 symmetries


@dataclass(frozen=True)
class PlannerConfig:
    robot: RobotConfig = field(default_factory=RobotConfig)
    heat: HeatConfig = field(default_factory=HeatConfig)
    sampler: SamplerConfig = field(default_factory=SamplerConfig)
    coordination: CoordinationConfig = field(default_factory=CoordinationConfig)

    def validate(self) -> "PlannerConfig":
        self.robot.validate(), self.heat.validate(), self.sampler.validate(), self.coordination.validate()
        return self

    def to_dict(self) -> dict[str, Any]:
        """Every setting with the values used (None defaults resolved: d_safe, heat_margin,
        arrive_tol, settle_tol; inflation_cap None means no cap), and robot.inflation, how far the
        insulators were inflated (units), as plan.json records them."""
        resolved = replace(self, robot=self.robot.resolved(), sampler=self.sampler.resolved())
        d = {f.name: {g.name: getattr(getattr(resolved, f.name), g.name)
                      for g in fields(getattr(resolved, f.name))} for f in fields(resolved)}
        d["robot"]["inflation"] = self.robot.inflation
        return d

    def with_robot_radius(self, radius: float) -> "PlannerConfig":
        return replace(self, robot=replace(self.robot, radius=radius))

    def with_coordination(self, method: str) -> "PlannerConfig":
        return replace(self, coordination=replace(self.coordination, method=method))


# -- learned score network ---------------------------------------------------------------------
@dataclass(frozen=True)
class ModelConfig:
    """The temporal U-Net (lhd.model.unet). Channels per resolution 64 -> 32 -> 16 -> 8 cells."""
    channels: tuple[int, ...] = (24, 48, 64, 96)
    head_width: int = 64          # per-position MLP that reads the field at a level sigma
    embed_dim: int = 64           # sinusoidal level embedding width
    heads: int = 4                # attention heads (cross- and bottleneck self-attention)
    text_encoder: str = "minilm"  # name in lhd.text.encoders.ENCODERS
    text_dim: int = 384           # width of the encoder's token embeddings
    max_tokens: int = 16          # instruction tokens kept (padding is masked)
    field_cap: float = 4.0        # |sigma * score| of the targets is capped here (network output scale)
    input_norm: str = "none"      # "image": each image standardised (mean 0, std 1 over its pixels and
                                  # channels) before the stem (lhd.model.unet.normalise_image); "none": x in [0, 1]
    goal_context: int = 0         # width of the grounding keys' context branch over the three finest levels
                                  # (lhd.model.unet.goal_context_branch); 0: the 1x1 key alone
    object_head: int = 0          # width of the class-agnostic object head (lhd.model.unet.object_head): the
                                  # goal map is grounding AND object; 0: no head, the grounding alone

    def validate(self) -> "ModelConfig":
        if len(self.channels) < 2 or any(c < 4 or c % 4 for c in self.channels):
            raise ConfigError(f"channels must list >= 2 widths, each a positive multiple of 4, got {self.channels}")
        _check(self, positive=("field_cap",), at_least_one=("head_width", "embed_dim", "heads", "text_dim", "max_tokens"))
        _check(self, non_negative=("goal_context", "object_head"))
        if self.input_norm not in INPUT_NORMS:
            raise ConfigError(f"input_norm must be one of {', '.join(INPUT_NORMS)}, got {self.input_norm!r}")
        if self.embed_dim % 2:
            raise ConfigError(f"embed_dim must be even, got {self.embed_dim}")
        if any(c % self.heads for c in self.channels):
            raise ConfigError(f"every channel width must divide by heads={self.heads}: {self.channels}")
        return self


INPUT_NORMS = ("none", "image")
AUGMENTS = ("none", "paper", "robust", "strong", "camera", "camera-clean", "camera-lookalike", "camera-hard", "camera-sharp",
            "camera-touch", "camera-deblur")


@dataclass(frozen=True)
class DataConfig:
    """Training examples: random layouts x object kinds with exact heat targets (lhd.training.data)."""
    layouts: int = 2000           # random layouts (each gives `kinds_per_layout` examples)
    kinds_per_layout: int = 2
    resolution: int = 64
    families: tuple[str, ...] = ("drop_region", "conveyor", "room", "shelf", "empty")
    family_weights: tuple[float, ...] = (0.24, 0.24, 0.24, 0.24, 0.04)
    max_objects: int = 12
    duplicate_prob: float = 0.35  # a kind appears twice
    sealed_prob: float = 0.25     # one of the duplicates is sealed in a walled pocket
    validation_layouts: int = 48  # the fixed unseen layouts (a separate seed stream)
    shard_size: int = 64          # examples per cached shard file
    workers: int = 2              # processes for generation

    def validate(self) -> "DataConfig":
        _check_families(self)
        if self.resolution < 16 or self.resolution % 8:
            raise ConfigError(f"resolution must be a multiple of 8 and >= 16, got {self.resolution}")
        if self.max_objects < 2:
            raise ConfigError("max_objects must be >= 2")
        return _check(self, at_least_one=("layouts", "kinds_per_layout", "validation_layouts", "shard_size"),
                      unit=("duplicate_prob", "sealed_prob"))


@dataclass(frozen=True)
class TrainConfig:
    """Everything `lhd train` needs; read from a JSON file of the same shape (lhd.training.loop)."""
    model: ModelConfig = field(default_factory=ModelConfig)
    data: DataConfig = field(default_factory=DataConfig)
    heat: HeatConfig = field(default_factory=HeatConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    data_dir: str = "data/generated/default"
    objective: str = "points"     # "points": DSM at positions drawn from u_t; "dense": every cell weighted by u_t
    points_per_level: int = 32    # positions per level and example ("points")
    uniform_share: float = 0.25   # share of positions drawn uniformly over the grid (off the heat's support)
    distractor_share: float = 0.0  # share drawn from the heat of another object of the same layout: where the
                                   # field must lead away (a sink there sends robots to the wrong object)
    obstacle_weight: float = 0.5  # weight of the auxiliary obstacle-segmentation loss
    goal_weight: float = 0.5      # weight of the auxiliary grounding loss (where the instructed object is)
    object_weight: float = 0.5    # weight of the object head's loss (with model.object_head > 0: where any icon is)
    grounding_alone_weight: float = 0.0  # with the object head: the grounding's own loss before the gate, times
                                         # this and goal_weight (0: only the gated map is trained, and the
                                         # grounding may spill where the object head vetoes)
    lookalike_weight: float = 0.0  # extra weight of the grounding loss on the look-alikes' pixels (clutter in an
                                   # object's colour, a robust augment's): hard negatives, 1 + this per pixel,
                                   # in the grounding loss and the object head's
    batch_size: int = 16
    steps: int = 4000
    lr: float = 2e-3
    warmup_steps: int = 100
    weight_decay: float = 0.0
    grad_clip: float = 1.0
    checkpoint_every: int = 250
    validate_every: int = 500
    validation_cases: int = 4     # small planning-success check at each validation
    log_every: int = 10
    seed: int = 0
    max_minutes: float | None = None  # stop (and checkpoint) after this wall time
    prefetch: int = 2             # batches made ahead in a second process (0: in the training process); the
                                  # same batches either way (lhd.training.stream)
    init_from: str | None = None  # start from this checkpoint's weights (fine-tuning; fresh optimizer, step 0)
    augment: str = "paper"        # "none": the 8 symmetries only (the paper's "w/o Aug." rows of Table IV);
                                  # "paper": brightness, contrast, noise, grayscale, inversion; "robust": also
                                  # floor textures, clutter, icon colours, illumination, blur, JPEG; "strong": the
                                  # same, more often and stronger; "camera": "strong" on the data's fine pictures
                                  # half the time; "camera-clean": "camera", a quarter of the images left as
                                  # rendered; "camera-lookalike": "camera-clean" with more clutter, more of it
                                  # in the objects' colours; "camera-hard": "camera-lookalike" with look-alikes
                                  # in unjittered colours and discs of an icon's size among them; "camera-sharp":
                                  # "camera-hard" with 35 % of the pictures free of blur, noise and JPEG;
                                  # "camera-touch": "camera-sharp" with clutter touching the icons' halos;
                                  # "camera-deblur": "camera-touch" with blur more often, half of it then
                                  # deconvolved as the planner's deblurring does
                                  # (lhd.training.batches.AUGMENT_LEVELS)
    instructions: str = "templates"  # "templates": the benchmark's TEMPLATES; "wide": also WIDER_TEMPLATES
                                     # (lhd.scenes.instructions; never the held-out paraphrases)

    def validate(self) -> "TrainConfig":
        self.model.validate(), self.data.validate(), self.heat.validate(), self.robot.validate()
        if self.augment not in AUGMENTS:
            raise ConfigError(f"augment must be one of {', '.join(AUGMENTS)}, got {self.augment!r}")
        if self.instructions not in ("templates", "wide"):
            raise ConfigError(f"instructions must be 'templates' or 'wide', got {self.instructions!r}")
        if self.objective not in ("points", "dense"):
            raise ConfigError(f"objective must be 'points' or 'dense', got {self.objective!r}")
        _check(self, positive=("lr", "grad_clip", "max_minutes"), non_negative=("warmup_steps", "weight_decay", "seed",
                                                                                "prefetch", "object_weight",
                                                                                "grounding_alone_weight"),
               at_least_one=("batch_size", "steps", "points_per_level", "checkpoint_every", "validate_every",
                             "log_every"), optional=("max_minutes",))
        if self.lookalike_weight < 0:
            raise ConfigError(f"lookalike_weight must be >= 0, got {self.lookalike_weight}")
        if self.lookalike_weight > 0 and self.augment in ("none", "paper"):
            raise ConfigError(f"lookalike_weight needs an augment that draws look-alikes (not {self.augment!r})")
        if self.grounding_alone_weight > 0 and not self.model.object_head:
            raise ConfigError("grounding_alone_weight needs model.object_head > 0 (without the head the grounding "
                              "is the goal map, trained already)")
        if not 0 <= self.uniform_share < 1:
            raise ConfigError(f"uniform_share must be in [0, 1), got {self.uniform_share}")
        if not 0 <= self.distractor_share < 1 - self.uniform_share:
            raise ConfigError(f"distractor_share must be in [0, 1 - uniform_share), got {self.distractor_share}")
        return self

    def to_dict(self) -> dict[str, Any]:
        return _as_dict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "TrainConfig":
        return _from_dict(cls, d, "train config")


# -- trajectory-diffusion baselines (lhd.baselines.diffusion: DM, MPD, MMD, SMD) ---------------
@dataclass(frozen=True)
class TrajectoryModelConfig:
    """The baselines' temporal U-Net over a waypoint sequence and its DDPM (MPD's recipe).

    robots N: the state is 2N per waypoint (1: the single-robot model of MPD and MMD; 3, 6, 9: the
    joint model of DM and SMD). channels per resolution horizon -> horizon/2 -> ...; the map image
    (resolution^2 RGB) and the N starts and goals condition every block.
    """
    robots: int = 1
    horizon: int = 64             # waypoints (x, y) per robot, start and goal included
    channels: tuple[int, ...] = (16, 32, 64)
    embed_dim: int = 64           # sinusoidal step embedding width
    cond_dim: int = 128           # width of the condition (step + map + ends) fed to every block
    resolution: int = 64          # map image side (pixels)
    local_features: int = 0       # F map features read at each robot's waypoints (0: the global code only)
    steps: int = 25               # diffusion steps K
    beta_start: float = 1e-4      # exponential schedule: beta_k geometric from beta_start to beta_end
    beta_end: float = 1.0         # (clipped at 0.999 so that every step stays invertible)

    def validate(self) -> "TrajectoryModelConfig":
        levels = len(self.channels)
        if levels < 2 or self.horizon % (2 ** (levels - 1)):
            raise ConfigError(f"horizon {self.horizon} must divide by 2^(levels-1) for channels {self.channels}")
        if any(c % 8 for c in self.channels):
            raise ConfigError(f"every channel width must be a multiple of 8 (GroupNorm), got {self.channels}")
        if self.resolution % 16:
            raise ConfigError(f"resolution must be a multiple of 16, got {self.resolution}")
        if not 0 < self.beta_start < self.beta_end <= 1:
            raise ConfigError(f"need 0 < beta_start < beta_end <= 1, got {self.beta_start}, {self.beta_end}")
        return _check(self, non_negative=("local_features",),
                      at_least_one=("robots", "horizon", "embed_dim", "cond_dim", "steps"))


@dataclass(frozen=True)
class ExpertDataConfig:
    """Expert trajectories for the baselines (lhd.baselines.diffusion.data): random layouts of the
    families (never a benchmark variant; seed stream 3, apart from the score network's 0 and 1 and the
    unseen test layouts' 2), one oracle-planned team per team size, kept only when validate_plan
    passes every robot."""
    layouts: int = 2000
    families: tuple[str, ...] = ("drop_region", "conveyor", "room", "shelf", "empty")
    family_weights: tuple[float, ...] = (0.225, 0.225, 0.225, 0.225, 0.1)
    teams: tuple[int, ...] = (3, 6, 9)
    resolution: int = 64
    shard_size: int = 50          # layouts per cached shard file
    seed: int = 0

    def validate(self) -> "ExpertDataConfig":
        _check_families(self)
        if not self.teams or any(n < 1 for n in self.teams):
            raise ConfigError(f"teams must list team sizes >= 1, got {self.teams}")
        return _check(self, at_least_one=("layouts", "shard_size", "resolution"), non_negative=("seed",))


@dataclass(frozen=True)
class TrajectoryTrainConfig:
    """`lhd baselines train`: epsilon prediction, Adam, the 8 symmetries of the square as augmentation
    (and a random robot order for a joint model)."""
    model: TrajectoryModelConfig = field(default_factory=TrajectoryModelConfig)
    data: ExpertDataConfig = field(default_factory=ExpertDataConfig)
    steps: int = 6000
    batch_size: int = 32          # MPD's
    lr: float = 1e-3              # linear warm-up, then cosine decay to 10 % (lhd.training.loop.learning_rate)
    warmup_steps: int = 200
    val_fraction: float = 0.05    # share of the layouts held out for the validation loss
    log_every: int = 100
    checkpoint_every: int = 500
    seed: int = 0

    def validate(self) -> "TrajectoryTrainConfig":
        self.model.validate()
        self.data.validate()
        if self.model.robots > 1 and self.model.robots not in self.data.teams:
            raise ConfigError(f"a joint model of {self.model.robots} robots needs that team size in data.teams "
                              f"{self.data.teams}")
        return _check(self, positive=("lr",), non_negative=("warmup_steps", "seed"), unit=("val_fraction",),
                      at_least_one=("steps", "batch_size", "log_every", "checkpoint_every"))

    def to_dict(self) -> dict[str, Any]:
        return _as_dict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "TrajectoryTrainConfig":
        return _from_dict(cls, d, "baseline train config")


HIGH_LEVELS = ("cbs", "ecbs")


@dataclass(frozen=True)
class DiffusionPlannerConfig:
    """Inference of the diffusion baselines (lhd.baselines.diffusion.planners). Lengths in units.

    MPD: the last guide_fraction of the reverse steps take guide_steps gradient steps on
    obstacle + smoothness (+ inter-robot, for a team) costs; samples per call, the best kept.
    MMD: CBS over robots with MPD below; a conflict becomes the soft cost
    sum_t max(0, rho - |q_t - c|), rho = rho_factor r, over +-window waypoints.
    SMD: the joint sample projected at the last project_steps reverse steps (and the output) by an
    augmented Lagrangian (al_iterations outer updates, al_rho growing by al_growth).
    """
    samples: int = 50             # MPD's scripts: 50; MMD's low level: 64 (mmd_samples)
    mmd_samples: int = 64
    guide_fraction: float = 0.25  # MPD: 25 % of the steps; MMD's settings: 50 % (mmd_guide_fraction)
    mmd_guide_fraction: float = 0.5
    guide_steps: int = 3
    guide_lr: float = 0.5         # gradient step on the costs (a Gauss-Newton step for the squared hinges)
    max_guide_step: float = 0.03  # per waypoint per gradient step (units)
    clearance_margin: float = 0.01  # the costs keep r + margin from obstacles and d_safe + margin between robots
    obstacle_weight: float = 1.0
    smooth_weight: float = 0.05
    robot_weight: float = 1.0
    constraint_weight: float = 1.0
    rho_factor: float = 2.4       # MMD: rho = 2.4 r
    window: int = 3               # MMD: constraint window, waypoints either side of the conflict
    high_level: str = "cbs"       # "cbs" or "ecbs" (focal search on the number of conflicts)
    mmd_renoise: int = 3          # a replanned robot: its path noised 3 steps and denoised 3 (MMD's "x"
                                  # variants, xCBS / xECBS); 0: sampled from scratch
    focal_weight: float = 1.5
    project_steps: int = 5        # SMD
    al_iterations: int = 100
    al_inner: int = 5             # gradient steps of the inner minimisation per multiplier update
    al_rho: float = 5.0
    al_growth: float = 1.05
    al_tol: float = 1e-3
    speed_limit: float = 0.15     # SMD: |p_(t+1) - p_t| <= speed_limit (units per waypoint)

    def validate(self) -> "DiffusionPlannerConfig":
        if self.high_level not in HIGH_LEVELS:
            raise ConfigError(f"high_level must be one of {', '.join(HIGH_LEVELS)}, got {self.high_level!r}")
        return _check(self, positive=("guide_lr", "max_guide_step", "rho_factor", "al_rho", "al_tol", "speed_limit"),
                      non_negative=("clearance_margin", "obstacle_weight", "smooth_weight", "robot_weight",
                                    "constraint_weight", "guide_steps", "window", "project_steps", "al_inner",
                                    "mmd_renoise"),
                      unit=("guide_fraction", "mmd_guide_fraction"),
                      at_least_one=("samples", "mmd_samples", "al_iterations", "focal_weight", "al_growth"))


def _as_dict(obj) -> Any:
    if hasattr(obj, "__dataclass_fields__"):
        return {f.name: _as_dict(getattr(obj, f.name)) for f in fields(obj)}
    if isinstance(obj, tuple):
        return list(obj)
    return obj


def _from_dict(cls, d: Any, where: str):
    """Build a (nested) frozen config dataclass from a dict, naming unknown keys and bad types."""
    if not isinstance(d, dict):
        raise ConfigError(f"{where}: expected an object, got {type(d).__name__}")
    known = {f.name: f for f in fields(cls)}
    unknown = sorted(set(d) - set(known))
    if unknown:
        raise ConfigError(f"{where}: unknown setting(s) {', '.join(unknown)}; known: {', '.join(known)}")
    kwargs = {}
    defaults = cls()
    for name, value in d.items():
        current = getattr(defaults, name)
        if hasattr(current, "__dataclass_fields__"):
            kwargs[name] = _from_dict(type(current), value, f"{where}.{name}")
        elif isinstance(current, tuple):
            if not isinstance(value, list):
                raise ConfigError(f"{where}.{name}: expected a list, got {value!r}")
            kind = type(current[0]) if current else None        # every tuple setting holds one kind
            number = kind is float and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
            if kind is not None and not number and not all(type(v) is kind for v in value):
                raise ConfigError(f"{where}.{name}: expected a list of {kind.__name__}, got {value!r}")
            kwargs[name] = tuple(float(v) for v in value) if number else tuple(value)
        elif isinstance(current, bool) or (current is not None and isinstance(current, (int, float, str))):
            if isinstance(current, float) and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            if type(value) is not type(current):
                raise ConfigError(f"{where}.{name}: expected {type(current).__name__}, got {value!r}")
            kwargs[name] = value
        else:
            kwargs[name] = value
    return replace(defaults, **kwargs)
