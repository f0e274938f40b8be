"""The methods a benchmark compares, by name; each is a Planner (plan(problem, seed) -> Plan).

lhd-learned, lhd-oracle: HeatDiffusionPlanner on the learned field (the shipped checkpoint or
--checkpoint) and on the exact heat field, with the default coordination; lhd-learned:METHOD and
lhd-oracle:METHOD name it (METHOD langevin or prioritised, lhd.config.CoordinationConfig). Baselines, each with its goal source as a suffix
(-true: the object's true position; -grounding: lhd's grounding head, lhd.baselines.goals):
eecbs-* (the paper's 32 x 32 grid), eecbs-safe-* (a grid whose cells keep point-agent plans
d_safe apart, lhd.baselines.eecbs.safe_grid_size), ompl-rrtc-* (joint RRT-Connect), ompl-prrt-* (prioritised RRT*), and the trajectory-diffusion
baselines dm-*, mpd-*, mmd-*, smd-* (lhd.baselines.diffusion; group diffusion). Ablation rows:
lhd-oracle/ROW and lhd-learned/ROW for ROW in ABLATIONS (sampler switches off; no-heat-kernel*: the
same sampler on an obstacle-free Gaussian kernel, oracle only). Group names expand: lhd, coordination (the four named), eecbs,
ompl, baselines, ablation, all (lhd and the baselines). lhd-learned@PATH: the learned field of the
checkpoint at PATH (table4's rows). A learned method's name may end in #N: the learned field on N
test-time views of the image (lhd-learned#4, lhd-learned@minilm-64-robust#4; `lhd bench --views N`),
a row of its own.

One `MethodSet` per process builds each method on first use and shares the learned network
between lhd-learned and the grounding goal extraction.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from lhd.baselines.goals import GOAL_SOURCES
from lhd.config import COORDINATION_METHODS, VIEWS

LHD = ("lhd-learned", "lhd-oracle")
# lhd with its coordination named: lhd-learned:prioritised, lhd-oracle:langevin, ... (the plain names take the default)
COORDINATED = tuple(f"{base}:{c}" for base in LHD for c in COORDINATION_METHODS)
DIFFUSION_KINDS = ("dm", "mpd", "mmd", "smd")      # lhd.baselines.diffusion
BASELINE_KINDS = ("eecbs", "eecbs-safe", "ompl-rrtc", "ompl-prrt") + DIFFUSION_KINDS
BASELINES = tuple(f"{k}-{g}" for k in BASELINE_KINDS for g in GOAL_SOURCES)
# ablation rows: (kernel, SamplerConfig switches); "gaussian": the obstacle-free kernel (lhd.evaluation.bench.gaussian).
# The paper's two rows, as lhd without its safety layers would be: no heat kernel (and no obstacle shield),
# no inter-robot guidance (and no pair shield or retreat); then each heuristic alone.
ABLATIONS = {"full": ("heat", {}),
             "no-heat-kernel": ("gaussian", {}), "no-heat-kernel-no-shield": ("gaussian", {"obstacle_shield": False}),
             "no-guidance": ("heat", {"barrier_gain": 0.0}),
             "no-robot-coordination": ("heat", {"barrier_gain": 0.0, "pair_shield": False, "retreat_steps": 0}),
             "no-trust-region": ("heat", {"trust_region": False}), "no-obstacle-shield": ("heat", {"obstacle_shield": False}),
             "no-pair-shield": ("heat", {"pair_shield": False}), "no-pursuit": ("heat", {"pursuit": 0.0}),
             "no-swirl": ("heat", {"swirl": 0.0}), "no-noise": ("heat", {"noise_scale": 0.0}),
             "no-retreat": ("heat", {"retreat_steps": 0}), "no-settling": ("heat", {"settle_steps": 0}),
             "no-second-pass": ("heat", {"restarts": 0})}
ABLATION_METHODS = tuple(f"{base}/{a}" for base in LHD for a in ABLATIONS
                         if not (ABLATIONS[a][0] == "gaussian" and base == "lhd-learned"))
METHODS = LHD + COORDINATED + BASELINES + ABLATION_METHODS
GROUPS = {"lhd": LHD, "coordination": COORDINATED, "eecbs": tuple(m for m in BASELINES if m.startswith("eecbs-")),
          "ompl": tuple(m for m in BASELINES if m.startswith("ompl-")),
          "eecbs-safe": ("eecbs-safe-true", "eecbs-safe-grounding"),
          "ompl-rrtc": ("ompl-rrtc-true", "ompl-rrtc-grounding"),
          "ompl-prrt": ("ompl-prrt-true", "ompl-prrt-grounding"), "baselines": BASELINES,
          **{k: (f"{k}-true", f"{k}-grounding") for k in DIFFUSION_KINDS},
          "diffusion": tuple(m for m in BASELINES if m.split("-")[0] in DIFFUSION_KINDS),
          "ablation": ABLATION_METHODS, "all": LHD + BASELINES}
EXTRA: dict = {}       # name -> factory(MethodOptions) -> Planner: methods added by a caller (tests)


class MethodError(ValueError):
    """An unknown method name."""


def split_views(name: str) -> tuple[str, int]:
    """(method name without its #N suffix, N test-time views of the learned field; 1 without one)."""
    base, sep, tail = name.rpartition("#")
    if not sep:
        return name, 1
    if tail not in {str(v) for v in VIEWS} or not is_learned(base):
        raise MethodError(f"{name!r}: #N (views 1, 2, 4 or 8) applies to the lhd-learned methods only")
    return base, int(tail)


def is_learned(name: str) -> bool:
    """Whether a method plans on the learned field (lhd-learned, :METHOD, /ROW, @PATH, #N)."""
    return name.split("#")[0].split("/")[0].split("@")[0].split(":")[0] == "lhd-learned"


def with_views(name: str, views: int) -> str:
    """The name of `name` on `views` test-time views: learned methods get #N (none for 1), others stay."""
    if not is_learned(name) or views == 1:
        return name
    return f"{split_views(name)[0]}#{views}"


@dataclass(frozen=True)
class MethodOptions:
    time_budget: float = 180.0          # seconds a baseline may plan one case (the cutoff)
    eecbs: str | None = None            # the official EECBS binary (else LHD_EECBS, else the stand-in)
    checkpoint: str | None = None       # learned field checkpoint (default: the shipped one)
    prrt_chunk: float = 1.0             # RRT* refinement chunk (s)
    diffusion: str | None = None        # the diffusion baselines' checkpoint folder (default: the shipped one)


def expand_methods(names) -> list[str]:
    """Method names with groups expanded and commas split, in order, each once."""
    out: list[str] = []
    for raw in names:
        for name in filter(None, (s.strip() for s in str(raw).split(","))):
            group = GROUPS.get(name, (name,))
            for m in group:
                bare = split_views(m)[0]
                if bare not in METHODS and bare not in EXTRA and not bare.startswith("lhd-learned@"):
                    known = ", ".join(list(METHODS) + list(EXTRA) + list(GROUPS))
                    raise MethodError(f"unknown method {m!r} (known: {known})")
                if m not in out:
                    out.append(m)
    return out


@lru_cache(maxsize=None)
def _fingerprint(directory: str) -> str:
    from lhd.model.checkpoint import weights_fingerprint
    return weights_fingerprint(directory)


def result_settings(name: str, options: MethodOptions) -> dict:
    """What a method's rows depend on beyond its name and problem: the cutoff; the learned network's
    weights (a fingerprint: lhd-learned*, and the -grounding baselines' goals); the EECBS binary;
    the diffusion baselines' checkpoints; RRT*'s chunk. A row keeps these, and a resumed run with
    other ones is refused (lhd.evaluation.bench.runner.check_settings) instead of taking the old
    rows as its own."""
    out: dict = {"cutoff_s": float(options.time_budget)}
    if name in EXTRA:
        return out
    bare = split_views(name)[0]
    if is_learned(bare) or bare.endswith("-grounding"):
        from lhd.planning.learned import checkpoint_path
        given = bare.partition("@")[2] if bare.startswith("lhd-learned@") else options.checkpoint
        out["checkpoint"] = _fingerprint(str(checkpoint_path(given).resolve()))
    kind = bare.rpartition("-")[0] if bare in BASELINES else ""
    if kind in ("eecbs", "eecbs-safe"):
        from lhd.baselines.mapf import FocalCBS                # the 32 x 32 stand-in: ECBS, then a fallback (2026-12-25)
        stand_in = "stand-in" if kind == "eecbs-safe" else f"stand-in {FocalCBS.name}"
        out["eecbs"] = str(Path(options.eecbs).resolve()) if options.eecbs else stand_in
    if kind in DIFFUSION_KINDS:
        from lhd.baselines.diffusion.planners import SHIPPED
        out["diffusion"] = _fingerprint(str(Path(options.diffusion or SHIPPED).resolve()))
    if kind == "ompl-prrt":
        out["prrt_chunk_s"] = float(options.prrt_chunk)
    return out


class MethodSet:
    """Builds and caches the methods of one process."""

    def __init__(self, options: MethodOptions):
        self.options = options
        self._planners: dict = {}
        self._learned: dict = {}        # views -> the learned field of options.checkpoint
        self.warmed: set = set()

    def learned_provider(self, views: int = 1):
        if views not in self._learned:
            from lhd.planning.learned import LearnedFieldProvider
            self._learned[views] = LearnedFieldProvider(self.options.checkpoint, views=views)
        return self._learned[views]

    def get(self, name: str):
        if name not in self._planners:
            self._planners[name] = self._build(name)
        return self._planners[name]

    def _build(self, name: str):
        from lhd.planning.heat_planner import HeatDiffusionPlanner
        opt = self.options
        if name in EXTRA:
            return EXTRA[name](opt)
        name, views = split_views(name)
        if name == "lhd-learned":
            return HeatDiffusionPlanner(self.learned_provider(views))
        if name == "lhd-oracle":
            return HeatDiffusionPlanner()
        if name in COORDINATED:
            from lhd.config import PlannerConfig
            base, _, method = name.partition(":")
            provider = self.learned_provider(views) if base == "lhd-learned" else None
            return HeatDiffusionPlanner(provider, PlannerConfig().with_coordination(method))
        if name in ABLATION_METHODS:
            return self._ablation(name, views)
        if name.startswith("lhd-learned@"):
            from lhd.planning.learned import LearnedFieldProvider
            return HeatDiffusionPlanner(LearnedFieldProvider(name.partition("@")[2], views=views))
        kind, _, source = name.rpartition("-")
        if name not in BASELINES:
            raise MethodError(f"unknown method {name!r}")
        from lhd.baselines.goals import GroundingGoals
        kw = {"goal_source": source, "time_budget": opt.time_budget,
              "grounding": GroundingGoals(self.learned_provider()) if source == "grounding" else None}
        if kind in ("eecbs", "eecbs-safe"):
            from lhd.baselines.eecbs import EECBSPlanner
            return EECBSPlanner(binary=opt.eecbs, safe_grid=kind == "eecbs-safe", **kw)
        if kind in DIFFUSION_KINDS:
            from lhd.baselines.diffusion import planners
            cls = {"dm": planners.DMPlanner, "mpd": planners.MPDPlanner, "mmd": planners.MMDPlanner,
                   "smd": planners.SMDPlanner}[kind]
            return cls(checkpoints=opt.diffusion, **kw)
        if kind == "ompl-rrtc":
            from lhd.baselines.ompl_joint import JointRRTConnectPlanner
            return JointRRTConnectPlanner(**kw)
        from lhd.baselines.ompl_prioritised import PrioritisedRRTStarPlanner
        return PrioritisedRRTStarPlanner(chunk=opt.prrt_chunk, **kw)

    def _ablation(self, name: str, views: int = 1):
        """lhd with one heuristic of the sampler switched off, or on the Gaussian kernel.

        Always the Langevin coordination (the paper's sampler, lhd.planning.sampler): the switches are
        its stages, and the default prioritised coordination replaces it by a space-time grid search
        (lhd.coordination), under which every row would plan as the full planner."""
        from dataclasses import replace
        from lhd.config import PlannerConfig, SamplerConfig
        from lhd.planning.heat_planner import HeatDiffusionPlanner
        base, _, row = name.partition("/")
        kernel, switches = ABLATIONS[row]
        config = PlannerConfig(sampler=replace(SamplerConfig(), **switches)).with_coordination("langevin")
        if kernel == "gaussian":
            from lhd.evaluation.bench.gaussian import GaussianFieldProvider
            return HeatDiffusionPlanner(GaussianFieldProvider(), config)
        provider = self.learned_provider(views) if base == "lhd-learned" else None
        return HeatDiffusionPlanner(provider, config)

    def warm(self, name: str, problem) -> None:
        """Untimed set-up before a method's first case (or a map's, for the oracle): model loading,
        the first network call, the oracle's per-map solver set-up, the grounding head's first call."""
        planner = self.get(name)
        provider = getattr(planner, "provider", None)
        if provider is not None and provider.capabilities.warm_up:
            if (name, problem.scene.fingerprint) not in self.warmed:
                planner.warm_up(problem.scene)         # the provider's, and lhd's coordination grid
                self.warmed.add((name, problem.scene.fingerprint))
            return
        if hasattr(planner, "warm_models") and (name, problem.num_robots) not in self.warmed:
            planner.warm_models(problem)                        # the diffusion baselines' networks, per team size
            self.warmed.add((name, problem.num_robots))
        if name in self.warmed:
            return
        self.warmed.add(name)
        if is_learned(name):
            planner.plan(problem, seed=0)
        elif getattr(planner, "grounding", None) is not None:
            planner.grounding(problem)
