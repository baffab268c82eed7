"""Diplomacy's ``rgb_array`` map: exact pixels for known boards, frames that follow the game.

The first tests draw from plain dicts (no engine needed); the rest play the real env.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from cosplay_envs.diplomacy import render as rd

OPENING_UNITS = {
    "AUSTRIA": ["A BUD", "A VIE", "F TRI"],
    "ENGLAND": ["F EDI", "F LON", "A LVP"],
    "FRANCE": ["F BRE", "A MAR", "A PAR"],
    "GERMANY": ["F KIE", "A BER", "A MUN"],
    "ITALY": ["F NAP", "A ROM", "A VEN"],
    "RUSSIA": ["A WAR", "A MOS", "F SEV", "F STP/SC"],
    "TURKEY": ["F ANK", "A CON", "A SMY"],
}
HOMES = {p: sorted(u[2:5] for u in units) for p, units in OPENING_UNITS.items()}
SUPPLY_CENTRES = sorted(
    [*(c for cs in HOMES.values() for c in cs), "BEL", "BUL", "DEN", "GRE", "HOL", "NWY"]
    + ["POR", "RUM", "SER", "SPA", "SWE", "TUN"]
)


def px(frame: np.ndarray, location: str, dy: int = 0, dx: int = 0) -> tuple[int, ...]:
    x, y = rd.province_at(location)
    return tuple(int(v) for v in frame[y + dy, x + dx])


def ring(frame: np.ndarray, province: str) -> tuple[int, ...]:
    """The centre of a province's supply-centre ring."""
    return px(frame, province, rd.SC_OFFSET)


def region_colour(frame: np.ndarray, province: str) -> tuple[int, ...]:
    """The commonest colour of a province's region: its fill (or tint)."""
    region = rd.province_regions() == list(rd.PROVINCES).index(province)
    colours, counts = np.unique(frame[: region.shape[0]][region], axis=0, return_counts=True)
    return tuple(int(v) for v in colours[np.argmax(counts)])


def tint(power: str) -> tuple[int, ...]:
    land, colour = np.asarray(rd.LAND), np.asarray(rd.POWER_COLOURS[power])
    return tuple(int(v) for v in np.round(land * (1 - rd.TINT) + colour * rd.TINT))


def test_opening_frame_pixels() -> None:
    frame = rd.diplomacy_frame("S1901M", OPENING_UNITS, HOMES, {}, SUPPLY_CENTRES)
    assert frame.shape == (rd.HEIGHT, rd.WIDTH, 3) == (656, 768, 3)
    assert frame.dtype == np.uint8
    for power, units in OPENING_UNITS.items():
        for unit in units:  # the unit's centre pixel is its power's colour, army or fleet
            assert px(frame, unit[2:]) == rd.POWER_COLOURS[power], unit
        for home in HOMES[power]:
            assert ring(frame, home) == rd.POWER_COLOURS[power], home
            assert region_colour(frame, home) == tint(power), home
    for neutral in ("BEL", "HOL", "SER", "TUN"):
        assert ring(frame, neutral) == rd.NEUTRAL
        assert region_colour(frame, neutral) == rd.LAND
    assert region_colour(frame, "NTH") == rd.WATER and region_colour(frame, "BUR") == rd.LAND
    assert region_colour(frame, "SWI") == rd.IMPASSABLE
    assert px(frame, "BUR") == rd.LAND  # no unit: the fill shows through


def test_shapes_coasts_and_dislodged_units() -> None:
    units = {"FRANCE": ["A BUR", "F SPA/SC"], "RUSSIA": ["F STP/NC"]}
    frame = rd.diplomacy_frame("F1901R", units, {}, {"GERMANY": ["A BUR"]})
    half = rd.UNIT // 2
    # An army is a full square: its corners are filled; a fleet's triangle leaves them.
    assert px(frame, "BUR", -half, -half) == rd.POWER_COLOURS["FRANCE"]
    assert px(frame, "SPA", -half, -half) != rd.POWER_COLOURS["FRANCE"]
    assert px(frame, "SPA", half - 1, -half) == rd.POWER_COLOURS["FRANCE"]  # the base
    # The coast is written beside the fleet, in ink.
    x, y = rd.province_at("SPA")
    beside = frame[y - 5 : y + 5, x + half + 4 : x + half + 18].reshape(-1, 3)
    assert (beside == rd.INK).all(axis=1).sum() > 10
    # The dislodged German army: smaller, below right, with a red outline.
    dx, dy = rd.UNIT + 2, rd.UNIT - 2
    assert px(frame, "BUR", dy, dx) == rd.POWER_COLOURS["GERMANY"]
    assert px(frame, "BUR", dy - (rd.UNIT - 6) // 2 - 1, dx) == rd.DISLODGED


def test_legend_shows_the_phase_and_frames_are_pure() -> None:
    spring = rd.diplomacy_frame("S1901M", OPENING_UNITS, HOMES)
    again = rd.diplomacy_frame("S1901M", OPENING_UNITS, HOMES)
    fall = rd.diplomacy_frame("F1901M", OPENING_UNITS, HOMES)
    assert np.array_equal(spring, again) and spring is not again
    differs = np.argwhere((spring != fall).any(axis=2))
    map_height = rd.HEIGHT - rd.LEGEND
    assert differs.size and differs[:, 0].min() >= map_height  # only the legend changed
    assert differs[:, 1].max() < 12 + 6 * 8  # within the six phase characters
    spring[:] = 0  # a fresh array each call: the next frame is untouched
    assert np.array_equal(rd.diplomacy_frame("S1901M", OPENING_UNITS, HOMES), again)


def test_names_units_and_rings_of_different_provinces_do_not_overlap() -> None:
    def boxes(province: str) -> list[tuple[int, int, int, int]]:
        x, y = rd.province_at(province)
        width, half = len(province) * 8 - 2, rd.UNIT // 2 + 2  # scale-2 glyphs; the outline
        out = [(x - width // 2, y - 22, x - width // 2 + width, y - 12)]  # the name
        out.append((x - half, y - half, x + half, y + half))  # the unit
        if province in SUPPLY_CENTRES:
            ring = y + rd.SC_OFFSET
            out.append((x - 7, ring - 7, x + 8, ring + 8))
        return out

    names = list(rd.PROVINCES)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            for ax0, ay0, ax1, ay1 in boxes(a):
                for bx0, by0, bx1, by1 in boxes(b):
                    assert not (ax0 < bx1 and bx0 < ax1 and ay0 < by1 and by0 < ay1), (a, b)


@pytest.mark.parametrize(
    ("units", "centres", "message"),
    [
        ({"PRUSSIA": ["A BER"]}, {}, "unknown power 'PRUSSIA'; the powers are AUSTRIA"),
        ({"FRANCE": ["A XYZ"]}, {}, "unknown location 'XYZ'"),
        ({"FRANCE": ["B PAR"]}, {}, "unit 'B PAR' is not 'A <province>' or 'F <province>'"),
        ({}, {"FRANCE": ["PARIS"]}, "unknown location 'PARIS'"),
    ],
)
def test_bad_input_names_what_is_wrong(units: dict, centres: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        rd.diplomacy_frame("S1901M", units, centres)


# ---------------------------------------------------------------------- on the real engine
def _engine_env(**kwargs):
    pytest.importorskip("diplomacy")
    from cosplay_envs import diplomacy_v0  # noqa: PLC0415  (needs the engine)

    return diplomacy_v0.env(render_mode="rgb_array", negotiation_rounds=0, **kwargs)


def _finish_turn(env, actions: dict[str, str]) -> None:
    """Give every acting power its orders ("" for the rest) until the phase resolves."""
    start = env.unwrapped.phases_processed
    while env.agents and env.unwrapped.phases_processed == start:
        _, _, terminated, truncated, _ = env.last()
        env.step(None if terminated or truncated else actions.get(env.agent_selection, ""))


@pytest.mark.diplomacy
def test_regions_touch_exactly_where_the_engine_says_provinces_are_adjacent() -> None:
    env = _engine_env()
    from cosplay_envs.diplomacy.board import province_graph  # noqa: PLC0415

    graph = province_graph(env.unwrapped._game.map.loc_abut)
    assert set(graph) == set(rd.PROVINCES)
    labels, names = rd.province_regions(), list(rd.PROVINCES)
    touching = set()
    for a, b in ((labels[:, 1:], labels[:, :-1]), (labels[1:], labels[:-1])):
        edge = a != b
        touching |= {
            tuple(sorted((names[i], names[j]))) for i, j in zip(a[edge], b[edge], strict=True)
        }
    assert touching == {tuple(sorted((p, n))) for p, ns in graph.items() for n in ns}
    kinds = {"WATER": "W", "SHUT": "S", "LAND": "L", "COAST": "L"}
    assert {p: kinds[env.unwrapped._game.map.area_type(p)] for p in names} == {
        p: kind for p, (_, _, kind) in rd.PROVINCES.items()
    }


@pytest.mark.diplomacy
def test_env_frame_of_the_opening_and_a_scripted_capture() -> None:
    env = _engine_env()
    env.reset(seed=0)
    assert "rgb_array" in env.metadata["render_modes"]
    frame = env.render()
    assert np.array_equal(
        frame, rd.diplomacy_frame("S1901M", OPENING_UNITS, HOMES, {}, SUPPLY_CENTRES)
    )
    units = {
        "FRANCE": ["A BUR"],
        "GERMANY": ["A KIE", "A MUN", "A RUH"],
    }
    centres = {"FRANCE": ["PAR"], "GERMANY": ["BER", "KIE", "MUN"]}
    env.reset(seed=0, options={"state": {"phase": "F1901M", "units": units, "centers": centres}})
    before = env.render()
    assert px(before, "BUR") == rd.POWER_COLOURS["FRANCE"] and ring(before, "HOL") == rd.NEUTRAL
    german = "A MUN - BUR\nA RUH S A MUN - BUR\nA KIE - HOL"
    _finish_turn(env, {"germany": german, "france": "A BUR H"})
    assert env.unwrapped._phase == "F1901R"
    retreat = env.render()  # France's army is dislodged; HOL is not German until autumn ends
    assert px(retreat, "BUR") == rd.POWER_COLOURS["GERMANY"]
    assert px(retreat, "BUR", rd.UNIT - 2, rd.UNIT + 2) == rd.POWER_COLOURS["FRANCE"]
    assert px(retreat, "HOL") == rd.POWER_COLOURS["GERMANY"] and ring(retreat, "HOL") == rd.NEUTRAL
    _finish_turn(env, {"france": "A BUR R PAR"})
    assert env.unwrapped._phase == "W1901A"
    after = env.render()
    assert ring(after, "HOL") == rd.POWER_COLOURS["GERMANY"]
    assert region_colour(after, "HOL") == tint("GERMANY")
    assert px(after, "PAR") == rd.POWER_COLOURS["FRANCE"]
    assert px(after, "BUR", rd.UNIT - 2, rd.UNIT + 2) != rd.POWER_COLOURS["FRANCE"]


@pytest.mark.diplomacy
def test_env_frames_are_deterministic_and_copies() -> None:
    frames = []
    for _ in range(2):
        env = _engine_env()
        env.reset(seed=3)
        _finish_turn(env, {"france": "A PAR - BUR", "germany": "A MUN - RUH", "italy": "A VEN H"})
        frames.append(env.render())
    assert np.array_equal(*frames)
    assert px(frames[0], "BUR") == rd.POWER_COLOURS["FRANCE"]
    frames[0][:] = 0
    assert np.array_equal(env.render(), frames[1])  # the cached frame was not touched


@pytest.mark.diplomacy
def test_render_test_passes_in_every_mode() -> None:
    pytest.importorskip("diplomacy")
    from pettingzoo.test import render_test  # noqa: PLC0415

    from cosplay_envs import diplomacy_v0  # noqa: PLC0415

    assert diplomacy_v0.raw_env.metadata["render_modes"] == ["human", "ansi", "rgb_array"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        render_test(lambda render_mode=None: diplomacy_v0.env(render_mode=render_mode))
    par = diplomacy_v0.parallel_env(render_mode="rgb_array")
    par.reset(seed=0)
    assert par.render().shape == (656, 768, 3)
    with pytest.raises(ValueError, match="render_mode must be one of"):
        diplomacy_v0.env(render_mode="rgb")


@pytest.mark.diplomacy
def test_restore_brings_back_the_phase_frame() -> None:
    env = _engine_env()
    env.reset(seed=0)
    spring = env.render()
    snap = env.unwrapped.snapshot()
    _finish_turn(env, {"france": "A PAR - BUR"})
    assert px(env.render(), "BUR") == rd.POWER_COLOURS["FRANCE"]
    env.unwrapped.restore(snap)
    assert np.array_equal(env.render(), spring)
