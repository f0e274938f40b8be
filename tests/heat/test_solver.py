import numpy as np
import pytest
from scipy.linalg import expm

from lhd.config import HeatConfig
from lhd.heat.schedule import HeatSchedule, geometric_sigmas, heat_time
from lhd.heat.solver import SplitHeatSolver, _bessel_table, explicit_euler, reachable_from, segment_kernel
from lhd.heat.oracle import OracleFieldProvider, splat_sources
from lhd.planning.interface import Task
from lhd.geometry.grid import cell_centres, cell_size
from lhd.scenes.geometry import Box
from lhd.scenes.scene import make_scene
from tests.conftest import ALL_VARIANTS, BENCHMARK_FAMILIES, apple_fields
from tests.heat.navigation import navigation_fraction


def neumann_laplacian_1d(n: int) -> np.ndarray:
    adj = np.eye(n, k=1) + np.eye(n, k=-1)
    return np.diag(adj.sum(axis=1)) - adj


@pytest.mark.parametrize("n,tau", [(1, 0.3), (5, 0.2), (17, 3.0), (40, 150.0)])
def test_exact_segment_kernel_is_the_matrix_exponential(n, tau):
    k = segment_kernel(n, tau)
    np.testing.assert_allclose(k, expm(-tau * neumann_laplacian_1d(n)), atol=1e-13)
    np.testing.assert_allclose(k.sum(axis=0), 1.0, atol=1e-12)


@pytest.mark.parametrize("tau", [1e-3, 0.3, 5.0, 150.0, 1e4])
def test_bessel_table_reaches_below_1e300(tau):
    """The 1-D kernel is not cut where the far tail still lives: the table ends below 1e-300 G(0)."""
    table = _bessel_table(tau)
    assert table[0] > 0 and table[-1] < 1e-300 * table[0]


def test_level_steps_choose_the_method_by_sigma_and_diffuse_each_axis_for_the_level_time():
    """Level 0: first_substeps implicit steps. Split levels: each axis diffuses for exactly the
    level's time step, in alternating sweeps, with split_substeps Strang steps for sigma in the
    band and split_substeps_outside outside it. Top levels: implicit."""
    shape = (64, 64)
    dx, dy = cell_size(shape)
    for heat in (HeatConfig(), HeatConfig(substeps=3, split_substeps=3, split_substeps_outside=3,
                                          first_substeps=2, exact_from_cells=1.4)):
        times = HeatSchedule.from_config(heat).times
        plan = SplitHeatSolver(np.zeros(shape, dtype=bool), dx, dy, heat).level_steps(times)
        dt = np.diff(np.r_[0.0, times])
        sigma_cells = np.sqrt(2 * times) / dx
        assert plan[0] == [("implicit", times[0] / heat.first_substeps)] * heat.first_substeps
        kinds = []
        for level in range(1, len(times)):
            ops = [op for op, _ in plan[level]]
            if sigma_cells[level] < heat.exact_from_cells or np.sqrt(2 * times[level]) >= heat.smooth_from_sigma:
                assert plan[level] == [("implicit", dt[level] / heat.substeps)] * heat.substeps
                kinds.append("implicit")
                continue
            for axis in "xy":
                assert sum(h for op, h in plan[level] if op == axis) == pytest.approx(dt[level], rel=1e-12)
            in_band = heat.band_from_cells <= sigma_cells[level] < heat.band_to_cells
            m = heat.split_substeps if in_band else heat.split_substeps_outside
            assert len(ops) == 2 * m + 1 and all(a != b for a, b in zip(ops, ops[1:]))
            kinds.append(m)
        # every level follows the rules above; both methods serve some level of this schedule
        assert "implicit" in kinds and any(k != "implicit" for k in kinds)


def test_implicit_step_keeps_relative_accuracy_in_the_far_tail():
    """Backward Euler on a 1-cell-wide corridor: the far tail ~1e-80 is exact to rounding
    (a dense inverse or a matrix exponential returns noise or zeros there)."""
    ins = np.ones((3, 64), dtype=bool)
    ins[1, 2:62] = False
    dx = cell_size((64, 64))[0]
    solver = SplitHeatSolver(ins, dx, dx, HeatConfig(first_substeps=1))
    u0 = np.zeros((1, 3, 64))
    u0[0, 1, 2] = 1.0
    h = 0.05 * dx ** 2
    assert solver.level_steps([h]) == [[("implicit", h)]]
    out = solver.solve(u0, np.array([h]))[0, 0, 1, 2:62]
    tau = h / dx ** 2
    k = np.linalg.solve(np.eye(60) + tau * neumann_laplacian_1d(60), np.eye(60)[:, 0])
    rho = (1 + 2 * tau - np.sqrt(1 + 4 * tau)) / (2 * tau)
    assert out[-1] < 1e-70 and out.min() > 0
    np.testing.assert_allclose(out[1:40] / out[:39], rho, rtol=1e-9)
    np.testing.assert_allclose(out[:20], k[:20], rtol=1e-9)


def test_empty_map_score_is_gaussian():
    """(1) sigma >= 3 cells, cells within 2 sigma of the source, > 3 sigma from the border:
    score matches -(x - x0) / sigma^2 within 5% (median relative error)."""
    shape = (64, 64)
    ins = np.zeros(shape, dtype=bool)
    dx, dy = cell_size(shape)
    schedule = HeatSchedule.from_config(HeatConfig())
    x0 = np.array([0.013, -0.021])           # off the cell centres: the splat is bilinear
    solver = SplitHeatSolver(ins, dx, dy)
    provider = OracleFieldProvider()
    scene = make_scene([], shape)
    f = provider.fields(scene, [Task(goal=tuple(x0))])
    c = cell_centres(shape)
    r = c - x0
    dist = np.linalg.norm(r, axis=-1)
    border = np.minimum(1 - np.abs(c[..., 0]), 1 - np.abs(c[..., 1]))
    checked = 0
    for lvl, sigma in enumerate(schedule.sigma):
        if sigma < 3 * dx:
            continue
        sel = (dist < 2 * sigma) & (dist > 0.5 * dx) & (border > 3 * sigma) & ~f.insulated
        if sel.sum() < 4:
            continue
        expected = -r[sel] / sigma ** 2
        err = np.linalg.norm(f.score[lvl, 0][sel] - expected, axis=-1) / np.linalg.norm(expected, axis=-1)
        assert np.median(err) < 0.05, (lvl, sigma, np.median(err))
        checked += 1
    assert checked >= 4
    assert solver.switch_level(schedule.times) < len(schedule)


@pytest.mark.slow
@pytest.mark.parametrize("family", BENCHMARK_FAMILIES)
def test_field_is_a_navigation_function_on_every_variant(family):
    """(2) lower half of the levels, smallest included: following the normalised score with
    half-cell steps from each reachable free cell reaches a source, never enters the obstacles
    inflated by r, and travels at most 1.5x the geodesic distance, for >= 99% of cells."""
    for fam, variant in ALL_VARIANTS:
        if fam != family:
            continue
        scene, f = apple_fields(fam, variant)
        for lvl in range(len(f.sigma) // 2):
            frac, info = navigation_fraction(f.score[lvl, 0].astype(float), f.insulated, f.reachable[0],
                                             f.sources[0], scene.clearance, 0.05, float(f.sigma[lvl]))
            assert frac >= 0.99, (fam, variant, lvl, info)


def test_no_score_component_into_a_wall_beyond_discretisation():
    """(3) a wall across the whole map leaves a rectangle of free cells, where the exact
    semi-discrete heat kernel is the product of 1-D Neumann kernels. At the free cells next
    to the wall, the score component into the wall matches the exact one to within the
    discretisation scale dx / (2 sigma^2) plus 5% of the field, at every level."""
    scene = make_scene([Box(0.0, -0.3, 2.0, 0.12)])
    provider = OracleFieldProvider()
    x0 = (0.21, 0.05)
    f = provider.fields(scene, [Task(goal=x0)])
    ins = f.insulated
    free = ~ins
    free_rows = free.any(axis=1)
    r0 = int(np.argmax(free_rows))
    r1 = r0 + int(np.argmin(free_rows[r0:])) - 1   # the source's side: a rectangle of free cells
    cols = np.flatnonzero(free.any(axis=0))
    c0, c1 = cols.min(), cols.max()
    assert free[r0:r1 + 1, c0:c1 + 1].all() and ins[r1 + 1, c0:c1 + 1].all()
    dx = cell_size(ins.shape)[0]
    src = splat_sources(np.array([x0]), ins)[r0:r1 + 1, c0:c1 + 1]
    wall_row = r1 - r0                          # last free row of the rectangle, next to the wall
    for lvl, sigma in enumerate(f.sigma):
        tau = heat_time(sigma) / dx ** 2
        ky = segment_kernel(r1 - r0 + 1, float(tau))
        kx = segment_kernel(c1 - c0 + 1, float(tau))
        u = ky @ src @ kx.T
        logu = np.log(u)
        exact_into = -0.5 * (logu[wall_row] - logu[wall_row - 1]) / dx   # -y component, face average
        ours_into = -f.score[lvl, 0][r1, c0:c1 + 1, 1]
        tol = 0.5 * dx / sigma ** 2 + 0.05 * np.abs(f.score[lvl, 0][r1, c0:c1 + 1]).max()
        assert np.all(ours_into <= np.maximum(exact_into, 0) + tol), (lvl, (ours_into - exact_into).max(), tol)


def test_total_heat_is_conserved():
    """(4) every level holds exactly the heat that was put in."""
    for fam, variant in ALL_VARIANTS[::5]:
        scene, f = apple_fields(fam, variant)
        provider = OracleFieldProvider()
        solver = provider._solver(scene)
        u0 = np.stack([splat_sources(np.array([[0.1, 0.2], [-0.6, -0.5]]), solver.insulated),
                       splat_sources(f.sources[0], solver.insulated)])
        u = solver.solve(u0, provider.schedule.times)
        np.testing.assert_allclose(u.sum(axis=(2, 3)), 1.0, atol=1e-12)
        assert np.all(u[:, :, solver.insulated] == 0)


def test_far_tail_is_positive_everywhere_reachable_at_the_smallest_level():
    for fam, variant in ALL_VARIANTS[::4]:
        scene, f = apple_fields(fam, variant)
        provider = OracleFieldProvider()
        solver = provider._solver(scene)
        u = solver.solve(splat_sources(f.sources[0], solver.insulated)[None], provider.schedule.times)
        reach = f.reachable[0]
        assert np.all(u[:, 0][:, reach] > 0), (fam, variant)
        assert u[0, 0][reach].min() < 1e-60          # a real tail, not a clamp (the predecessor: 1e-9)


def test_sealed_source_contributes_nothing_outside_its_pocket():
    # a closed box (pocket) in the middle: one apple inside, one outside
    walls = [Box(0.0, 0.45, 0.9, 0.1), Box(0.0, -0.45, 0.9, 0.1), Box(0.45, 0.0, 0.1, 1.0), Box(-0.45, 0.0, 0.1, 1.0)]
    scene = make_scene(walls)
    provider = OracleFieldProvider()
    inside, outside = (0.0, 0.0), (0.75, 0.75)
    both = provider.solve_sources(scene, [np.array([inside, outside])])
    alone = provider.solve_sources(scene, [np.array([outside])])
    pocket = provider.solve_sources(scene, [np.array([inside])])
    ins = provider.insulated(scene)
    out_region = alone[1][0]
    assert out_region.any() and not (out_region & pocket[1][0]).any()
    np.testing.assert_allclose(both[0][:, 0][:, out_region], alone[0][:, 0][:, out_region], rtol=1e-4, atol=1e-3)
    # the pocket's heat stays in the pocket: the outside-only source set never reaches inside
    assert not alone[1][0][~ins & pocket[1][0]].any()


def test_explicit_baseline_shows_the_predecessors_checkerboard():
    shape = (32, 32)
    ins = np.zeros(shape, bool)
    u0 = np.zeros(shape)
    u0[16, 16] = 1
    dx = cell_size(shape)[0]
    sigma = 2.0 * dx                                   # 8 steps: the heat stays off the border
    u = explicit_euler(u0, ins, dx, heat_time(np.array([sigma])))
    parity = (np.add.outer(np.arange(32), np.arange(32)) % 2).astype(bool)
    n_steps = int(round(heat_time(sigma) / (dx * dx / 4)))
    zero_parity = parity if n_steps % 2 == 0 else ~parity
    assert np.all(u[0][zero_parity] == 0)             # half the cells exactly zero


def test_schedule():
    s = geometric_sigmas(0.02, 1.0, 20)
    assert s[0] == pytest.approx(0.02) and s[-1] == pytest.approx(1.0)
    assert np.allclose(np.diff(np.log(s)), np.log(50) / 19)
    assert heat_time(0.2) == pytest.approx(0.02)
    with pytest.raises(ValueError):
        HeatSchedule.from_config(HeatConfig(sigma_min=0.5, sigma_max=0.1))


def test_reachable_from_marks_only_the_connected_component():
    ins = np.zeros((8, 8), bool)
    ins[:, 4] = True
    src = np.zeros((1, 8, 8))
    src[0, 2, 1] = 1
    r = reachable_from(src, ins)[0]
    assert r[:, :4].all() and not r[:, 4:].any()


def test_the_field_cache_never_drops_a_source_set_the_same_call_still_needs():
    from lhd.heat.oracle import OracleFieldProvider
    from lhd.planning.interface import Task
    from lhd.scenes.scene import make_scene
    scene = make_scene([], (32, 32), ())
    provider = OracleFieldProvider(cache_size=3)
    goals = [Task(goal=(0.1 * i - 0.5, 0.2)) for i in range(5)]
    fields = provider.fields(scene, goals[:2])
    assert fields.score.shape[1] == 2
    fields = provider.fields(scene, goals)                  # 5 source sets through a cache of 3
    assert fields.score.shape[1] == 5 and len(provider._cache) == 3


def test_the_smallest_level_alone_is_the_full_solve_at_that_level():
    from lhd.heat.oracle import OracleFieldProvider
    from lhd.planning.interface import Task
    from lhd.scenes.geometry import Box
    from lhd.scenes.scene import make_scene
    scene = make_scene([Box(0.0, 0.0, 0.2, 1.2)], (32, 32), ())
    goals = [Task(goal=(0.5, 0.2)), Task(goal=(-0.5, -0.3))]
    one = OracleFieldProvider().fields(scene, goals, levels=1)
    full = OracleFieldProvider().fields(scene, goals)
    assert one.score.shape[0] == 1 and len(one.sigma) == 1 and full.score.shape[0] > 1
    np.testing.assert_allclose(one.score[0], full.score[0], rtol=1e-9, atol=1e-9)
    assert one.sigma[0] == full.sigma[0]
    provider = OracleFieldProvider()
    provider.fields(scene, goals)                           # cached with every level: serves fewer
    again = provider.fields(scene, goals, levels=1)
    assert again.score.shape[0] == 1 and len(provider._cache) == 2
    np.testing.assert_array_equal(again.score[0], full.score[0])
