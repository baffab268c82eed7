"""Suites are validated in full at load: names, options, env keywords, bounds, encoding, seeds.

Each case is a mistake a user makes by hand; each must be one ``SuiteError`` that starts with
the key (or flag) at fault, before any episode runs.
"""

import pytest

from cosplay_agents.harness.agents import register_agent
from cosplay_agents.harness.suite.load import SuiteError, load_suite, parse_suite

BASE = 'name = "t"\nagents = ["random"]\n[games.tetris]\nepisodes = 2\n'


class Configurable:
    """A ``module:Class`` agent with one option."""

    def __init__(self, seed=None, depth=1):
        self.seed, self.depth = seed, depth


register_agent("sig_only", lambda game, seed=None, depth=1: Configurable(seed, depth), replace=True)


def _load(tmp_path, text):
    path = tmp_path / "s.toml"
    path.write_text(text, encoding="utf-8")
    return load_suite(path)


@pytest.mark.parametrize(
    ("text", "key", "says"),
    [
        # unknown agents and opponents
        ('name = "t"\nagents = ["randon"]\n[games.tetris]\n', "agents[0]", "unknown agent"),
        (
            'name = "t"\nagents = [{name = "nobody"}]\n[games.tetris]\n',
            "agents[0].name",
            "accepted: ",
        ),
        (BASE + "[games.avalon]\nopponents = 'scriptd'\n", "games.avalon.opponents", "unknown"),
        ('opponents = "nope"\n' + BASE, "opponents", "unknown agent"),
        (
            'name = "t"\nagents = ["no.such.module:Thing"]\n[games.tetris]\n',
            "agents[0]",
            "cannot import",
        ),
        # options against the agent's signature (registration without a check; module:Class)
        (
            'name = "t"\nagents = [{name = "sig_only", options = {depht = 2}}]\n[games.tetris]\n',
            "agents[0].options.depht",
            "takes: depth",
        ),
        (
            'name = "t"\nagents = [{name = "tests.harness.test_suite_validation:Configurable",'
            " options = {colour = 1}}]\n[games.tetris]\n",
            "agents[0].options.colour",
            "takes: depth",
        ),
        (
            'name = "t"\nagents = [{name = "random", options = {x = 1}}]\n[games.tetris]\n',
            "agents[0].options.x",
            "takes no options",
        ),
        # env_kwargs against the env's constructor
        (BASE + "env_kwargs = {previw = 3}\n", "games.tetris.env_kwargs.previw", "preview"),
        (
            BASE + "[games.diplomacy]\nenv_kwargs = {max_phase = 3}\n",
            "games.diplomacy.env_kwargs.max_phase",
            "max_phases",
        ),
        (BASE + "env_kwargs = {max_episode_steps = 3}\n", "games.tetris.env_kwargs", "max_steps"),
        # bounds
        (
            BASE.replace("episodes = 2", "episodes = 100000000000"),
            "games.tetris.episodes",
            "100_000",
        ),
        (BASE + "max_steps = 10000000\n", "games.tetris.max_steps", "100_000"),
        (BASE.replace("episodes = 2", "seeds = [4294967296]"), "games.tetris.seeds", "4_294"),
        (BASE.replace("episodes = 2", "seeds = [-1]"), "games.tetris.seeds", "from 0"),
        (BASE + "seed_start = 4294967295\n", "games.tetris.seed_start", "must be <="),
        ("concurrency = 99999999\n" + BASE, "concurrency", "4_096"),
        (
            'name = "t"\nagents = [{name = "random", episodes = 10000000}]\n[games.tetris]\n',
            "agents[0].episodes",
            "100_000",
        ),
    ],
)
def test_bad_suite_is_one_error_naming_the_key(tmp_path, text, key, says):
    with pytest.raises(SuiteError) as info:
        _load(tmp_path, text)
    message = str(info.value)
    assert message.startswith(f"{key}"), message
    assert says in message, message


def test_good_options_and_env_kwargs_load(tmp_path):
    text = (
        'name = "t"\nagents = [{name = "sig_only", options = {depth = 3}}]\n'
        "[games.tetris]\nenv_kwargs = {preview = 2}\n"
    )
    suite = _load(tmp_path, text)
    assert suite.agents[0].options == {"depth": 3}
    assert suite.games[0].env_kwargs == {"preview": 2}


def test_non_utf8_suite_file_is_a_clear_error(tmp_path):
    path = tmp_path / "s.toml"
    path.write_bytes(BASE.encode() + b'description = "caf\xe9"\n')
    with pytest.raises(SuiteError) as info:
        load_suite(path)
    assert str(info.value) == (
        f"suite: {path} is not UTF-8 text (byte 0xe9 at offset {len(BASE) + 18}); "
        "TOML files are UTF-8"
    )


@pytest.mark.parametrize(
    ("labels", "pair"),
    [
        (["my agent", "my_agent"], "'my agent' (agents[0]) and 'my_agent' (agents[1])"),
        (["a/b", "x", "a:b"], "'a/b' (agents[0]) and 'a:b' (agents[2])"),
    ],
)
def test_labels_giving_the_same_episode_ids_are_refused(labels, pair):
    agents = [{"name": "random", "label": label} for label in labels]
    with pytest.raises(SuiteError) as info:
        parse_suite({"name": "t", "agents": agents, "games": {"tetris": {}}})
    assert str(info.value).startswith(f"agents: agents {pair} map to the same episode ids")


def test_distinct_labels_give_distinct_episode_ids():
    agents = [{"name": "random", "label": label} for label in ("my agent", "my-agent", "My_agent")]
    suite = parse_suite({"name": "t", "agents": agents, "games": {"tetris": {"episodes": 2}}})
    ids = [spec.episode_id for spec in suite.episodes()]
    assert len(ids) == len(set(ids)) == 6


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (
            {"seeds": [3, 5, 8], "episodes": 2},
            "--seeds, --episodes: give either --seeds or --episodes/--seed-start",
        ),
        (
            {"seeds": [3, 5], "seed_start": 1},
            "--seeds, --seed-start: give either --seeds or --episodes/--seed-start",
        ),
        ({"seeds": [3, 3, 3]}, "--seeds: seeds must be distinct; 3 appears twice"),
        ({"episodes": 0}, "--episodes: must be an integer from 1 to 100_000, got 0"),
        ({"seed_start": -4}, "--seed-start: must be an integer from 0 to 4_294_967_295, got -4"),
        ({"agents": ["nobody"]}, "--agents: unknown agent 'nobody'"),
        ({"opponents": "nobody"}, "--opponents: unknown agent 'nobody'"),
        ({"max_steps": 10**9}, "--max-steps: must be an integer from 1 to 100_000"),
    ],
)
def test_cli_overrides_mean_what_they_say_or_are_refused(flags, message):
    with pytest.raises(SuiteError) as info:
        load_suite("smoke").override(**flags)
    assert str(info.value).startswith(message), str(info.value)


def test_cli_seeds_are_used_exactly():
    suite = load_suite("smoke").override(seeds=[8, 3, 5], games=["tetris"], agents=["random"])
    assert [s.seed for s in suite.episodes()] == [8, 3, 5]
    suite = load_suite("smoke").override(episodes=2, seed_start=7, games=["tetris"])
    assert {s.seed for s in suite.episodes()} == {7, 8}


def test_cli_seed_range_backwards_is_a_usage_error(capsys):
    from cosplay_agents.cli import main

    with pytest.raises(SystemExit) as info:
        main(["bench", "--suite", "smoke", "--seeds", "5-2"])
    assert info.value.code == 2
    assert "bad seed range '5-2'" in capsys.readouterr().err


EPISODES = "games.candy.episodes: must be an integer from 1 to 100_000, got "


@pytest.mark.parametrize(
    ("games", "message"),
    [
        ({"candy": {"episodes": -3}}, EPISODES + "-3"),
        ({"candy": {"episodes": 2.0}}, EPISODES + "2.0"),  # strict: no coercion
        ({"candy": {"episodes": "2"}}, EPISODES + "'2'"),
        ({"candy": {"episodes": True}}, EPISODES + "True"),
        (
            {"candy": {"seeds": [1, -2]}},
            "games.candy.seeds[1]: must be an integer from 0 to 4_294_967_295, got -2",
        ),
        (
            {"candy": {"seeds": [1, 2, 1]}},
            "games.candy.seeds: seeds must be distinct; 1 appears twice",
        ),
        ({"tetris": 3}, "games.tetris: must be a table, got int"),
        ({}, "games: must be a table of at least one game table, e.g. [games.tetris], got {}"),
    ],
)
def test_schema_errors_say_what_the_key_accepts(games, message):
    with pytest.raises(SuiteError) as info:
        parse_suite({"name": "t", "agents": ["random"], "games": games})
    assert str(info.value) == message


def test_every_schema_violation_is_named_in_one_error():
    data = {"name": "t", "agents": [{"name": "random", "colour": 1}], "concurrency": 0,
            "games": {"candy": {"episodes": 0}}}  # fmt: skip
    with pytest.raises(SuiteError) as info:
        parse_suite(data)
    assert str(info.value) == (
        "agents[0].colour: unknown key (accepted: episodes, games, label, max_steps, name, "
        "options); concurrency: must be an integer from 1 to 4_096, got 0; "
        "games.candy.episodes: must be an integer from 1 to 100_000, got 0"
    )
    with pytest.raises(SuiteError, match=r"^agents: is required \(a non-empty list of agent"):
        parse_suite({"name": "t", "games": {"tetris": {}}})
