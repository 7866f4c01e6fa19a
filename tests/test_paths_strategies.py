"""Path strategies (plugins/csfc_paths): csfc, adaptive-sfc, zigzag, spiral as PathStrategy plugins."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.ndimage import label

from _paths_surfaces import Example1, FakeStrip, Wave, block_mask, request
from csfc_core.contracts.errors import InputError
from csfc_core.contracts.model import Grid, MoveKind
from csfc_core.contracts.registry import default_registry
from csfc_paths._common import active_nodes, node_steps_on_surface
from csfc_paths.spiral import spiral_order
from csfc_paths.zigzag import zigzag_chains

NO_DENSIFY = 1e3  # chord tolerance that inserts nothing, so every CC point is a grid point
FAST = settings(max_examples=50, deadline=None)
STRATEGIES = ["csfc", "adaptive-sfc", "zigzag", "spiral", "hilbert", "iso-scallop"]


def plan(name, surface, grid, options=None, strip=None, tol=NO_DENSIFY):
    return default_registry().load("path", name)().plan(request(surface, grid, options, strip, chord_tolerance=tol))


def check_structure(tp):
    """Kinds, air points, unit normals and tangent unit feed: the Toolpath conventions."""
    air = np.isnan(tp.uv).any(axis=1)
    assert np.array_equal(air, np.isin(tp.kinds, [MoveKind.RAPID, MoveKind.RETRACT]))
    assert tp.kinds[0] == MoveKind.RAPID and tp.kinds[1] == MoveKind.PLUNGE and tp.kinds[-1] == MoveKind.RETRACT
    assert np.all(tp.kinds[1:][tp.kinds[:-1] == MoveKind.RETRACT] == MoveKind.RAPID)
    assert np.all(tp.kinds[1:][tp.kinds[:-1] == MoveKind.RAPID] == MoveKind.PLUNGE)
    assert np.allclose(np.linalg.norm(tp.normals, axis=1), 1.0)
    assert np.allclose(np.linalg.norm(tp.feed, axis=1), 1.0)
    cc = ~air
    assert np.allclose(np.einsum("ij,ij->i", tp.feed[cc], tp.normals[cc]), 0.0, atol=1e-9)
    assert np.all(tp.points[air, 2] == pytest.approx(tp.info["safe_z_mm"]))
    m = tp.metrics()
    assert m["retracts"] == tp.info["pieces"] == tp.info["air_links"] + 1
    ranges = tp.info["piece_ranges"]
    assert len(ranges) == tp.info["pieces"]
    for a, b in ranges:
        assert tp.kinds[a] == MoveKind.PLUNGE and np.all(tp.kinds[a + 1 : b] == MoveKind.FEED)
    feed = tp.kinds[1:] == MoveKind.FEED
    assert m["cutting_length_mm"] == pytest.approx(np.linalg.norm(np.diff(tp.points, axis=0), axis=1)[feed].sum())


def node_index(grid, uv):
    """(i, j) of uniform-grid nodes at parameters uv (asserts they are nodes)."""
    n1, n2 = grid.node_shape
    ij = np.column_stack([uv[:, 0] * (n1 - 1), uv[:, 1] * (n2 - 1)])
    r = np.rint(ij)
    assert np.allclose(ij, r, atol=1e-9)
    return r.astype(int)


# ------------------------------------------------------------- csfc family
@FAST
@given(
    st.integers(2, 14), st.integers(2, 14), st.integers(0, 2**32 - 1), st.integers(0, 4), st.sampled_from(["csfc", "adaptive-sfc"])
)
def test_cover_merge_strategies_visit_every_active_cell_once(n1, n2, seed, holes, name):
    rng = np.random.default_rng(seed)
    s = Wave()
    g = Grid.uniform((0, 1), (0, 1), (n1, n2))
    mask = block_mask(rng, g.cell_shape, holes)
    if not mask.any():
        mask[0, 0] = True
    g = Grid(g.U, g.V, mask)
    tp = plan(name, s, g, strip=FakeStrip(s, direction=(0.3, 1.0, 0.0)))
    check_structure(tp)
    is_cell = tp.cells[:, 0] >= 0
    cells = tp.cells[is_cell]
    # Every cell once; a closed cycle (close_cycle, the default) returns to its first cell at the end.
    assert len(cells) == mask.sum() + tp.info["closed_cycles"]
    assert len(np.unique(cells[:, 0] * 100 + cells[:, 1])) == mask.sum()
    assert mask[cells[:, 0], cells[:, 1]].all()
    assert np.allclose(tp.uv[is_cell], g.cell_centres()[cells[:, 0], cells[:, 1]])
    non_neighbour = 0
    ends = 0
    for a, b in tp.info["piece_ranges"]:
        piece = tp.cells[a:b]
        inner = piece[piece[:, 0] >= 0]
        # Only a piece's first and last point may be off the cell centres: its ends carried to the cell edges.
        assert (piece[1:-1, 0] >= 0).all()
        ends += int(np.count_nonzero(piece[:, 0] < 0))
        step = np.abs(np.diff(inner, axis=0)).sum(axis=1)
        assert np.all((step == 1) | (step == 2))  # edge neighbours, or a diagonal join of two cover pieces
        non_neighbour += int(np.count_nonzero(step == 2))
    assert non_neighbour <= tp.info["cover_pieces"] - tp.info["pieces"]
    assert ends == tp.info["end_points_added"]
    pre = "weighted_" if name == "adaptive-sfc" else ""
    assert tp.info[f"{pre}cycle_length"] == pytest.approx(tp.info[f"{pre}circuit_length"] + tp.info[f"{pre}merge_cost"])
    cells_even = g.cell_shape[0] % 2 == 0 and g.cell_shape[1] % 2 == 0
    if cells_even:  # block-aligned holes: one closed cycle per connected part
        assert tp.info["cover_pieces"] == label(mask)[1]
        assert non_neighbour == 0


def test_csfc_length_is_the_3d_length_of_the_cc_path():
    s = Example1()
    g = Grid.uniform((0, 1), (0, 1), (31, 25))
    tp = plan("csfc", s, g)
    assert tp.info["cc_path_length_mm"] == pytest.approx(tp.metrics()["cutting_length_mm"])
    # A Hamiltonian path through 30 x 24 cells has 719 steps of about one cell.
    assert tp.info["cover_pieces"] == 1 and len(tp) == 30 * 24 + 3  # + rapid, plunge; + the closing step
    open_path = plan("csfc", s, g, {"close_cycle": False})
    assert len(open_path) == 30 * 24 + 2 + 2  # + its two ends carried to the edges of their cells
    assert open_path.info["end_points_added"] == 2


@pytest.mark.parametrize("name", ["csfc", "adaptive-sfc", "hilbert"])
def test_open_cell_paths_end_on_the_edge_of_their_end_cells(name):
    # 7 x 5 cells: no Hamiltonian cycle, so the path is open; its ends are in boundary cells.
    s = Wave()
    g = Grid.uniform((0, 1), (0, 1), (8, 6))
    options = {"refine": False} if name == "hilbert" else {"close_cycle": False}
    tp = plan(name, s, g, options, strip=FakeStrip(s, direction=(0.3, 1.0, 0.0)))
    check_structure(tp)
    a, b = tp.info["piece_ranges"][0]
    for end, before in ((a, a + 1), (b - 1, b - 2)):
        cell = tp.cells[before]
        assert tp.cells[end, 0] == -1 and cell[0] >= 0
        uv, prev = tp.uv[end], tp.uv[before]
        # On the boundary of the domain, straight ahead of the end cell's centre, half a cell on.
        assert min(uv[0], 1 - uv[0], uv[1], 1 - uv[1]) == pytest.approx(0.0, abs=1e-12)
        step = np.array([1 / 7, 1 / 5])
        d = (uv - prev) / step
        assert np.sort(np.abs(d)) == pytest.approx([0.0, 0.5])


def test_start_option_begins_at_the_nearest_cell():
    s = Wave()
    g = Grid.uniform((0, 1), (0, 1), (13, 11))
    tp = plan("csfc", s, g, {"start": [0.52, 0.48], "open_at": "start"})
    first = tp.cells[1]
    centre = g.cell_centres()[first[0], first[1]]
    d = np.linalg.norm(g.cell_centres() - [0.52, 0.48], axis=-1)
    assert np.linalg.norm(centre - [0.52, 0.48]) == pytest.approx(d.min())


def test_adaptive_sfc_runs_along_the_optimal_direction():
    s = Example1()
    g = Grid.uniform((0, 1), (0, 1), (33, 33))

    def share_along_xi(tp):
        c = tp.cells[tp.cells[:, 0] >= 0]
        d = np.abs(np.diff(c, axis=0))
        return np.count_nonzero(d[:, 0] == 1) / len(d)

    along_x = plan("adaptive-sfc", s, g, strip=FakeStrip(s, direction=(1, 0, 0)))
    along_y = plan("adaptive-sfc", s, g, strip=FakeStrip(s, direction=(0, 1, 0)))
    plain = plan("csfc", s, g, {"kinematic_weight": 0.0})  # length alone: no preferred family
    assert share_along_xi(along_x) > 0.85
    assert share_along_xi(along_y) < 0.15
    assert 0.2 < share_along_xi(plain) < 0.8


def test_kinematic_weight_reduces_turns():
    s = Example1()
    g = Grid.uniform((0, 1), (0, 1), (41, 41))
    plain = plan("csfc", s, g, {"kinematic_weight": 0.0})  # the paper's pure length cost
    kin = plan("csfc", s, g, {"kinematic_weight": 1.0})
    assert plan("csfc", s, g).info["turn_cost_mm"] == 0.0  # the default: what the tip travels, here none
    # Flat parts of Example 1 have many equally short trees: the straight ones cost nothing.
    assert kin.info["turns_grid"] < 0.3 * plain.info["turns_grid"]
    # The model counts the closed cycle's turns: the opened path loses those at its two ends.
    assert kin.info["turns_model"] - 2 <= kin.info["turns_grid"] <= kin.info["turns_model"]
    assert kin.info["cc_path_length_mm"] < 1.01 * plain.info["cc_path_length_mm"]


# ------------------------------------------------------------------ zigzag
@FAST
@given(st.integers(1, 12), st.integers(1, 12), st.integers(0, 2**32 - 1), st.floats(0.0, 0.4))
def test_zigzag_chains_visit_every_active_node_once(n, m, seed, hole_share):
    rng = np.random.default_rng(seed)
    cells = rng.random((n, m)) >= hole_share
    if not cells.any():
        cells[0, 0] = True
    pts = np.concatenate([np.indices((n + 1, m + 1)).transpose(1, 2, 0), np.zeros((n + 1, m + 1, 1))], axis=-1)
    chains = zigzag_chains(cells, pts)
    nodes = np.vstack(chains)
    want = np.argwhere(active_nodes(cells))
    assert len(nodes) == len(want)
    assert {tuple(x) for x in nodes.tolist()} == {tuple(x) for x in want.tolist()}
    for c in chains:  # links between tracks stay on the surface
        assert node_steps_on_surface(cells, c[:-1], c[1:]).all()
    if cells.all():
        assert len(chains) == 1


@pytest.mark.parametrize("direction", ["u", "v"])
def test_zigzag_plan_on_full_and_holed_grids(direction):
    s = Example1()
    g = Grid.uniform((0, 1), (0, 1), (16, 12))
    tp = plan("zigzag", s, g, {"direction": direction})
    check_structure(tp)
    ij = node_index(g, tp.uv[~np.isnan(tp.uv[:, 0])])
    assert len(ij) == 16 * 12 and len(np.unique(ij[:, 0] * 100 + ij[:, 1])) == 16 * 12
    assert tp.info["pieces"] == 1
    # Tracks along v keep i constant: the first track is i = 0, j = 0 .. 11.
    first = ij[:12] if direction == "v" else ij[:16]
    if direction == "v":
        assert np.all(first[:, 0] == 0) and np.array_equal(first[:, 1], np.arange(12))
    else:
        assert np.all(first[:, 1] == 0) and np.array_equal(first[:, 0], np.arange(16))
    mask = np.ones(g.cell_shape, bool)
    mask[5:9, 4:7] = False  # a pocket: tracks split in two
    holed = plan("zigzag", s, Grid(g.U, g.V, mask), {"direction": direction})
    check_structure(holed)
    ij = node_index(g, holed.uv[~np.isnan(holed.uv[:, 0])])
    assert len(ij) == active_nodes(mask).sum() == len(np.unique(ij[:, 0] * 100 + ij[:, 1]))
    assert 2 <= holed.info["pieces"] <= 4


def test_zigzag_links_aligned_track_ends_on_the_surface():
    s = Wave()
    g = Grid.uniform((0, 1), (0, 1), (21, 21))
    mask = np.ones(g.cell_shape, bool)
    mask[12:, 9:] = False  # an L-shaped region: the short tracks share the j = 0 end
    tp = plan("zigzag", s, Grid(g.U, g.V, mask))
    assert tp.info["pieces"] <= 2
    surface_links = np.count_nonzero(np.abs(np.diff(node_index(g, tp.uv[~np.isnan(tp.uv[:, 0])])[:, 0])) == 1)
    assert surface_links >= 21 - 2  # all but at most one track change happen on the surface


# ------------------------------------------------------------------ spiral
def test_spiral_order_visits_every_node_once_with_neighbour_steps():
    for n1, n2 in [(1, 1), (1, 6), (6, 1), (2, 2), (5, 5), (4, 7), (9, 4)]:
        o = spiral_order(n1, n2)
        assert len(o) == n1 * n2 == len(np.unique(o[:, 0] * 100 + o[:, 1]))
        assert np.all(np.abs(np.diff(o, axis=0)).sum(axis=1) == 1)
        assert o[0].tolist() == [0, 0]


def spiral_nodes(uv, carried: bool):
    """The CC points of a spiral plan, less the last when the spiral ends at an inside node: that
    track is carried on half its last step (the centre's half step ahead is nobody else's)."""
    uv = uv[~np.isnan(uv[:, 0])]
    if carried:
        np.testing.assert_allclose(uv[-1], uv[-2] + 0.5 * (uv[-2] - uv[-3]), atol=1e-12)
        uv = uv[:-1]
    return uv


@pytest.mark.parametrize("inward", [True, False])
def test_spiral_plan(inward):
    s = Wave()
    g = Grid.uniform((0, 1), (0, 1), (12, 9))
    tp = plan("spiral", s, g, {"inward": inward})
    check_structure(tp)
    ij = node_index(g, spiral_nodes(tp.uv, carried=inward))
    assert len(ij) == 12 * 9 == len(np.unique(ij[:, 0] * 100 + ij[:, 1]))
    assert tp.info["pieces"] == 1
    outer = (ij[:, 0] == 0) | (ij[:, 0] == 11) | (ij[:, 1] == 0) | (ij[:, 1] == 8)
    ring_len = 2 * (12 + 9) - 4
    assert outer[:ring_len].all() if inward else outer[-ring_len:].all()
    mask = np.ones(g.cell_shape, bool)
    mask[3:6, 2:5] = False
    holed = plan("spiral", s, Grid(g.U, g.V, mask), {"inward": inward})
    check_structure(holed)
    ij = node_index(g, spiral_nodes(holed.uv, carried=inward))
    assert len(ij) == active_nodes(mask).sum() == len(np.unique(ij[:, 0] * 100 + ij[:, 1]))


# ------------------------------------------------------------- all of them
def test_all_strategies_are_registered_with_schemas():
    reg = default_registry()
    assert set(STRATEGIES) <= set(reg.names("path"))
    for name in STRATEGIES:
        cls = reg.load("path", name)
        assert "safe_height" in cls.options.names()
        assert cls.description


@pytest.mark.parametrize(
    "name, options, field",
    [
        ("zigzag", {"direction": "w"}, "path.direction"),
        ("csfc", {"open_at": "start"}, "path.open_at"),
        ("csfc", {"kinematic_weight": -1}, "path.kinematic_weight"),
        ("hilbert", {"max_depth": 99}, "path.max_depth"),
        ("spiral", {"safe_height": 0}, "path.safe_height"),
        ("adaptive-sfc", {"bta": 1.0}, "path.bta"),
        ("iso-scallop", {"direction": "w"}, "path.direction"),
        ("iso-scallop", {"overlap": 0.5}, "path.overlap"),
    ],
)
def test_bad_options_name_the_field(name, options, field):
    s = Wave()
    g = Grid.uniform((0, 1), (0, 1), (5, 5))
    with pytest.raises(InputError) as err:
        plan(name, s, g, options)
    assert f"test.toml: {field}:" in str(err.value)


@pytest.mark.parametrize("name", STRATEGIES)
def test_no_active_cell_is_an_input_error(name):
    s = Wave()
    g = Grid.uniform((0, 1), (0, 1), (5, 5))
    with pytest.raises(InputError, match="no active cell"):
        plan(name, s, Grid(g.U, g.V, np.zeros(g.cell_shape, bool)))


@pytest.mark.parametrize("name", STRATEGIES)
def test_every_strategy_gives_a_well_formed_toolpath(name):
    s = Example1()
    g = Grid.uniform((0, 1), (0, 1), (19, 14))
    mask = np.ones(g.cell_shape, bool)
    mask[6:10, 4:8] = False
    tp = plan(name, s, Grid(g.U, g.V, mask), strip=FakeStrip(s, width=5.0), tol=0.05)
    check_structure(tp)
    assert tp.info["strategy"] == name
    highest = max(s.point(g.U, g.V)[..., 2].max(), np.nanmax(tp.points[~np.isnan(tp.uv[:, 0]), 2]))
    assert tp.info["safe_z_mm"] == pytest.approx(highest + 5.0, abs=1e-9)


@pytest.mark.parametrize("name", STRATEGIES)
def test_options_as_a_job_passes_them(name):
    # The job validates plugin options first and passes unset ones as None.
    cls = default_registry().load("path", name)
    options = cls.options.validate({}, source="job.toml", section="path")
    s = Wave()
    tp = plan(name, s, Grid.uniform((0, 1), (0, 1), (6, 5)), options)
    assert tp.info["strategy"] == name


def test_carried_ends_stop_at_the_region_and_its_holes():
    from csfc_core.contracts.region import Region
    from csfc_paths._common import _clip_to_region

    region = Region([[0, 0], [1, 0], [1, 1], [0, 1]], holes=[[[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]]])
    p = np.array([0.3, 0.5])
    assert _clip_to_region(region, p, np.array([0.5, 0.5])) == pytest.approx([0.4, 0.5])  # stops at the hole
    assert _clip_to_region(region, p, np.array([0.2, 0.5])) == pytest.approx([0.2, 0.5])  # inside: all of it
    assert _clip_to_region(region, np.array([0.9, 0.5]), np.array([1.2, 0.5])) == pytest.approx([1.0, 0.5])
    # From outside (a cell that only meets the region): on to the far end of the region's part, not across a hole.
    assert _clip_to_region(region, np.array([-0.1, 0.2]), np.array([0.1, 0.2])) == pytest.approx([0.1, 0.2])
    assert _clip_to_region(region, np.array([-0.1, 1.1]), np.array([0.1, 1.1])) is None
    assert _clip_to_region(region, np.array([0.5, 0.5]), np.array([0.7, 0.5])) is None
