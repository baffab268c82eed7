import pytest

from cosplay_agents.harness.opponents import OpponentSpec
from cosplay_agents.harness.suite.entries import agent_label
from cosplay_agents.harness.suite.load import SuiteError, load_suite, parse_suite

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
    assert specs[0].opponents == {f"player_{i}": OpponentSpec("scripted") for i in range(1, 5)}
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


#: The presets' row labels: written into every record and table, so they never drift.
PRESET_LABELS = {
    "default": [
        "random",
        "scripted",
        "cosplay-smollm2 (base, options)",
        "cosplay-smollm2 (trained: checkpoint tetris)",
    ],
    "smoke": ["random", "scripted", "cosplay (fake LLM)"],
    "paper": ["random", "scripted"],
}


@pytest.mark.parametrize(("preset", "labels"), PRESET_LABELS.items())
def test_preset_row_labels_are_pinned(preset, labels):
    assert [a.label for a in load_suite(preset).agents] == labels


def test_labels_are_built_from_the_agent_fields():
    suite = parse_suite(
        {
            "name": "s",
            "agents": [
                "random",
                {"name": "cosplay", "episodes": 2, "options": {"llm": "fake"}},
                {"name": "scripted", "max_steps": 5},
                {"name": "random", "episodes": 1, "max_steps": 3},
            ],
            "games": {"candy": {}},
        }
    )
    assert [a.label for a in suite.agents] == [
        "random",
        "cosplay (reduced: 2 episodes)",
        "scripted (reduced: 5 steps)",
        "random (reduced: 1 episode, 3 steps)",
    ]
    plain = parse_suite({"name": "p", "agents": ["random"], "games": {"candy": {}}})
    added = plain.override(agents=["random", "cosplay"]).agents  # a row --agents adds
    assert [a.label for a in added] == ["random", "cosplay"]
    assert agent_label("cosplay", llm="openai:m") == "cosplay (openai:m)"
    full = agent_label("cosplay", llm="fake", episodes=1, max_steps=10)
    assert full == "cosplay (fake; reduced: 1 episode, 10 steps)"


OPPONENTS_TOML = """
name = "o"
agents = ["random"]

[opponents]
name = "cosplay"
label = "served opponent"
options = { llm = "openai:served", base_url = "http://127.0.0.1:9/v1" }

[games.tetris]

[games.avalon]
seats = ["player_0"]

[games.avalon.opponents]
name = "cosplay"
options = { llm = "fake", constrained = true }

[games.diplomacy]
seats = ["france"]
"""


def test_opponent_tables_and_the_suite_default_parse(tmp_path):
    suite = load_suite(_write(tmp_path, OPPONENTS_TOML))
    served = OpponentSpec(
        "cosplay", {"llm": "openai:served", "base_url": "http://127.0.0.1:9/v1"}, "served opponent"
    )
    assert suite.opponents == served
    games = {g.game: g.opponents for g in suite.games}
    assert games["avalon"] == OpponentSpec("cosplay", {"llm": "fake", "constrained": True})
    assert games["avalon"].label == "cosplay (fake)"
    assert games["diplomacy"] == served  # the top-level default fills a game naming none
    by_game = {s.game: s.opponents for s in suite.episodes()}
    assert by_game["avalon"] == {f"player_{i}": games["avalon"] for i in range(1, 5)}
    assert all(o == served for o in by_game["diplomacy"].values())
    assert len(by_game["diplomacy"]) == 6


def test_opponent_shorthand_parses_at_both_levels(tmp_path):
    text = 'name = "o"\nagents = ["random"]\nopponents = "random"\n[games.avalon]\n'
    text += "[games.diplomacy]\nopponents = 'scripted'\n"
    suite = load_suite(_write(tmp_path, text))
    assert suite.opponents == OpponentSpec("random")
    assert [g.opponents for g in suite.games] == [OpponentSpec("random"), OpponentSpec("scripted")]
    assert OpponentSpec("random").label == "random"


AVALON = 'name = "t"\nagents = ["random"]\n[games.avalon]\n'


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (AVALON + "[games.avalon.opponents]\nname = 'cosplay'\noptions = { temprature = 0 }\n",
         "games.avalon.opponents.options.temprature: unknown option (accepted:"),
        (AVALON + "[games.avalon.opponents]\nname = 'cosplay'\noptions = { llm = 'gpt4' }\n",
         "games.avalon.opponents.options.llm: unknown backend spec 'gpt4'"),
        (AVALON + "[games.avalon.opponents]\nname = 'cosplay'\noptions = { api_key = 'k' }\n",
         "games.avalon.opponents.options.api_key: keys do not belong in suites"),
        (AVALON + "[games.avalon.opponents]\nname = 'random'\noptions = { llm = 'fake' }\n",
         "games.avalon.opponents.options.llm: agent 'random' takes no options"),
        (AVALON + "[games.avalon.opponents]\nname = 'cosplay'\nepisodes = 2\n",
         "games.avalon.opponents.episodes: unknown key (accepted: label, name, options)"),
        (AVALON + "[games.avalon.opponents]\nlabel = 'x'\n",
         "games.avalon.opponents.name: is required"),
        (AVALON + "[games.avalon.opponents]\nname = 'cosplay'\noptions = 3\n",
         "games.avalon.opponents.options: must be a table, got int"),
        (AVALON + "[opponents]\nname = 'cosplay'\noptions = { top_k = -1 }\n",
         "opponents.options.top_k: must be an integer >= 0, got -1"),
        ("opponents = ''\n" + AVALON, "opponents: must be a non-empty string, got ''"),
    ],
)  # fmt: skip
def test_bad_opponents_fail_at_load_naming_the_key(tmp_path, text, message):
    with pytest.raises(SuiteError) as info:
        load_suite(_write(tmp_path, text))
    assert str(info.value).startswith(message), str(info.value)


def test_shorthand_keeps_the_old_episode_ids_and_fingerprints():
    """Values computed before opponents had options: old run folders must still resume."""
    suite = parse_suite(
        {
            "name": "s",
            "agents": ["random"],
            "games": {
                "avalon": {"episodes": 2, "seed_start": 5},
                "diplomacy": {"opponents": "random", "seats": ["france"]},
            },
        }
    )
    specs = list(suite.episodes())
    assert (specs[0].episode_id, specs[0].fingerprint()) == (
        "s--random--avalon--player_0--s5",
        "8b4cc6587f77c10e",
    )
    assert (specs[-1].episode_id, specs[-1].fingerprint()) == (
        "s--random--diplomacy--france--s0",
        "81d2185b5ee3efaf",
    )
    smoke = {s.episode_id: s.fingerprint() for s in load_suite("smoke").episodes()}
    assert smoke["smoke--cosplay_fake_LLM_--avalon--player_1--s0"] == "a660ec63d7e84b4c"
    assert smoke["smoke--cosplay_fake_LLM_--diplomacy--france--s0"] == "db3e45a01b0b4921"
    # the same opponent spelled as a table without options is the same episode
    table = parse_suite(
        {
            "name": "s",
            "agents": ["random"],
            "games": {
                "avalon": {"episodes": 2, "seed_start": 5, "opponents": {"name": "scripted"}}
            },
        }
    )
    assert next(table.episodes()).fingerprint() == "8b4cc6587f77c10e"
    # options (not the label) change the fingerprint, never the episode id
    llm = {"name": "cosplay", "label": "x", "options": {"llm": "fake"}}
    other = {"name": "cosplay", "label": "y", "options": {"llm": "fake:other"}}
    a, b, c = (
        next(
            parse_suite(
                {"name": "s", "agents": ["random"],
                 "games": {"avalon": {"episodes": 2, "seed_start": 5, "opponents": o}}}
            ).episodes()
        )
        for o in (llm, {**llm, "label": "z"}, other)
    )  # fmt: skip
    assert a.episode_id == b.episode_id == c.episode_id == specs[0].episode_id
    assert a.fingerprint() == b.fingerprint() != c.fingerprint() != "8b4cc6587f77c10e"


def test_opponent_overrides(tmp_path):
    suite = load_suite(_write(tmp_path, OPPONENTS_TOML))
    served = suite.opponents
    flags = {"llm": "openai:m2", "base_url": "http://127.0.0.1:7/v1"}
    changed = suite.override(opponent_options=flags)
    games = {g.game: g.opponents for g in changed.games}
    # another backend drops the old one's settings; the label follows the new options
    assert games["avalon"] == OpponentSpec("cosplay", {"constrained": True, **flags})
    assert games["diplomacy"] == OpponentSpec("cosplay", flags)
    assert games["diplomacy"].label == "cosplay (openai:m2)"
    assert games["tetris"] == OpponentSpec("scripted")  # single-player: untouched
    # a bare --opponents naming the game's own agent keeps its options; another replaces it
    same = {g.game: g.opponents for g in suite.override(opponents="cosplay").games}
    assert same["diplomacy"] == served
    other = suite.override(opponents="random", games=["avalon", "diplomacy", "candy"])
    assert [g.opponents for g in other.games][:2] == [OpponentSpec("random")] * 2
    assert other.opponents == OpponentSpec("random")
    added = suite.override(games=["avalon", "diplomacy"]).override(games=["diplomacy"])
    assert added.games[0].opponents == served


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"opponent_options": {"llm": "openai:m"}},
         "--opponent-llm: agent 'scripted' takes no options; these flags need an LLM opponent, "
         "e.g. --opponents cosplay"),
        ({"opponents": "random", "opponent_options": {"base_url": "http://h/v1"}},
         "--opponent-base-url: agent 'random' takes no options"),
        ({"opponents": "cosplay", "opponent_options": {"base_url": "http://h/v1"}},
         "--opponent-base-url: applies to llm = 'openai:MODEL', not 'smollm2'"),
        ({"opponents": "cosplay", "opponent_options": {"llm": "gpt4"}},
         "--opponent-llm: unknown backend spec 'gpt4'"),
        ({"games": ["2048"], "opponent_options": {"llm": "openai:m"}},
         "--opponent-llm: the suite has no multi-player game (avalon, diplomacy) to seat them"),
        ({"opponents": ""}, "--opponents: must be a non-empty string"),
    ],
)  # fmt: skip
def test_bad_opponent_flags_name_the_flag(kwargs, message):
    with pytest.raises(SuiteError) as info:
        parse_suite(
            {"name": "t", "agents": ["random"], "games": {"2048": {}, "avalon": {}}}
        ).override(**kwargs)
    assert str(info.value).startswith(message), str(info.value)
