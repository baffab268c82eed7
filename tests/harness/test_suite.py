import pytest

from cosplay_agents.harness.suite import SuiteError, load_suite, parse_suite

BASE = 'name = "t"\nagents = ["random"]\n[games.tetris]\nepisodes = 2\n'


def _write(tmp_path, text):
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "key"),
    [
        (BASE + "episods = 3\n", "games.tetris.episods"),
        (BASE.replace('["random"]', "[]"), "agents"),
        (BASE + "[games.chess]\n", "games.chess"),
        (BASE + "max_steps = 0\n", "games.tetris.max_steps"),
        (BASE + "opponents = 'random'\n", "games.tetris.opponents"),
        (BASE + "[games.avalon]\nseats = ['player_9']\n", "games.avalon.seats"),
        (BASE + "[games.candy]\nseeds = [1, 1]\n", "games.candy.seeds"),
        (BASE + "[games.candy]\nseeds = [1]\nepisodes = 2\n", "games.candy.seeds"),
        ("concurency = 3\n" + BASE, "concurency"),
        ("concurrency = 0\n" + BASE, "concurrency"),
        ("trajectories = 'yes'\n" + BASE, "trajectories"),
        ('name = "t"\nagents = [{label = "x"}]\n[games.tetris]\n', "agents[0].name"),
        ('name = "t"\nagents = [{name = "a", colour = 1}]\n[games.tetris]\n', "agents[0].colour"),
        ('name = "t"\nagents = ["random", "random"]\n[games.tetris]\n', "agents"),
        ('name = "bad name"\nagents = ["random"]\n[games.tetris]\n', "name"),
        ('name = "t"\nagents = ["random"]\n', "games"),
    ],
)
def test_bad_suite_names_the_key(tmp_path, text, key):
    with pytest.raises(SuiteError) as info:
        load_suite(_write(tmp_path, text))
    assert str(info.value).startswith(f"{key}:"), str(info.value)


def test_invalid_toml_and_missing_preset(tmp_path):
    with pytest.raises(SuiteError, match="not valid TOML"):
        load_suite(_write(tmp_path, "agents = [\n"))
    with pytest.raises(SuiteError, match="presets"):
        load_suite("no-such-preset")


@pytest.mark.parametrize("preset", ["smoke", "default", "paper"])
def test_presets_load(preset):
    suite = load_suite(preset)
    assert suite.name == preset
    assert {g.game for g in suite.games} == {
        "2048",
        "tetris",
        "candy",
        "mario",
        "avalon",
        "diplomacy",
    }


def test_paper_protocol_counts():
    suite = load_suite("paper").override(agents=["scripted"])
    per_game = {}
    for spec in suite.episodes():
        per_game[spec.game] = per_game.get(spec.game, 0) + 1
    # 16 rollouts per single-player game; 10 per seat: Avalon 50, Diplomacy 70 (as the paper)
    assert per_game == {
        "2048": 16,
        "tetris": 16,
        "candy": 16,
        "mario": 16,
        "avalon": 50,
        "diplomacy": 70,
    }


def test_episode_ids_and_seeds_deterministic():
    suite = parse_suite(
        {"name": "s", "agents": ["random"], "games": {"avalon": {"episodes": 2, "seed_start": 5}}}
    )
    specs = list(suite.episodes())
    assert len(specs) == 10 == suite.count()
    assert specs[0].episode_id == "s--random--avalon--player_0--s5"
    assert specs[0].opponents == {f"player_{i}": "scripted" for i in range(1, 5)}
    assert len({s.episode_id for s in specs}) == 10
    assert len({s.policy_seed for s in specs}) == 10
    again = list(suite.episodes())
    assert [(s.episode_id, s.policy_seed, s.fingerprint()) for s in specs] == [
        (s.episode_id, s.policy_seed, s.fingerprint()) for s in again
    ]


def test_overrides():
    suite = load_suite("smoke").override(
        agents=["random"], games=["tetris", "cosplay/2048-v0"], episodes=3, seed_start=10
    )
    assert [g.game for g in suite.games] == ["tetris", "2048"]
    assert all(g.seeds == (10, 11, 12) for g in suite.games)
    assert suite.override(seeds=[4, 2]).games[0].seeds == (4, 2)
    with pytest.raises(SuiteError, match="^--games:"):
        suite.override(games=["chess"])
    with pytest.raises(SuiteError, match="^--concurrency:"):
        suite.override(concurrency=0)


def test_agent_tables_with_label_and_budget():
    suite = parse_suite(
        {
            "name": "s",
            "agents": ["random", {"name": "random", "label": "random (reduced)", "episodes": 1}],
            "games": {"candy": {"episodes": 3}},
        }
    )
    agents = [s.agent for s in suite.episodes()]
    assert agents == ["random"] * 3 + ["random (reduced)"]
