"""Flags derived from a documented config: name, type, default and help come from the field."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from cosplay_agents.core.config_flags import Flags, documented


@dataclass
class _Settings:
    """A config like a run's.

    Attributes:
        name: what the run is called.
        steps: how many steps (the whole budget,
            over several lines).
        rate: a step's size, ``lr`` in :class:`~torch.optim.AdamW`.
        horizon: episode cap (default: the env's own).
        out: where results go.
        skills: False runs without skills.
        verbose: print more.
        seeds: seeds to play.
        tags: free labels.
        extra: built another way.

    Raises:
        ValueError: never; the section above ends here.
    """

    name: str
    steps: int = 4
    rate: float = 0.5
    horizon: int | None = None
    out: Path = Path("runs")
    skills: bool = True
    verbose: bool = False
    seeds: tuple[int, ...] = (1, 2)
    tags: tuple[str, ...] = ()
    extra: dict[str, int] = field(default_factory=dict)


def _parser(flags: Flags) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="demo")
    flags.add_to(parser)
    return parser


def _help_of(parser: argparse.ArgumentParser, dest: str) -> str:
    return next(a.help for a in parser._actions if a.dest == dest) or ""


def test_entries_are_read_from_the_attributes_section_as_plain_text() -> None:
    docs = documented(_Settings)
    assert docs["steps"] == "how many steps (the whole budget, over several lines)."
    assert docs["rate"] == "a step's size, lr in AdamW."
    assert set(docs) == {"name", "steps", "rate", "horizon", "out", "skills", "verbose",
                         "seeds", "tags", "extra"}  # fmt: skip


def test_a_flag_takes_its_name_type_default_and_help_from_the_field() -> None:
    parser = _parser(Flags(_Settings, exclude=("extra",)))
    args = parser.parse_args(["--name", "x"])
    assert vars(args) == {"name": "x", "steps": 4, "rate": 0.5, "horizon": None,
                          "out": Path("runs"), "skills": True, "verbose": False,
                          "seeds": (1, 2), "tags": ()}  # fmt: skip
    given = parser.parse_args(["--name", "x", "--steps", "7", "--rate", "0.25", "--out", "o"])
    assert (given.steps, given.rate, given.out) == (7, 0.25, Path("o"))
    steps_help = "how many steps (the whole budget, over several lines) (default: 4)"
    assert _help_of(parser, "steps") == steps_help
    assert _help_of(parser, "seeds") == "seeds to play (default: 1,2)"
    # a text that states its own default keeps it; None, False and () are not shown
    assert _help_of(parser, "horizon") == "episode cap (default: the env's own)"
    assert _help_of(parser, "tags") == "free labels"


def test_a_required_field_is_a_required_flag(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        _parser(Flags(_Settings, exclude=("extra",))).parse_args([])
    assert "the following arguments are required: --name" in capsys.readouterr().err


def test_bools_are_switches_and_an_optional_int_takes_an_int_or_stays_none() -> None:
    parser = _parser(Flags(_Settings, exclude=("extra",)))
    args = parser.parse_args(["--name", "x", "--no-skills", "--verbose", "--horizon", "9"])
    assert (args.skills, args.verbose, args.horizon) == (False, True, 9)
    assert _help_of(parser, "skills") == "False runs without skills"
    assert "--skills" not in parser.format_help() and "--no-skills" in parser.format_help()


def test_a_tuple_takes_several_values_and_comes_back_a_tuple() -> None:
    flags = Flags(_Settings, exclude=("extra",))
    args = _parser(flags).parse_args(["--name", "x", "--tags", "a", "b", "--seeds", "5"])
    values = flags.values(args)
    assert (values["tags"], values["seeds"]) == (("a", "b"), (5,))
    assert _Settings(**values, extra={}) == _Settings("x", seeds=(5,), tags=("a", "b"))


def test_a_bad_value_is_a_usage_error_naming_the_flag(capsys: pytest.CaptureFixture[str]) -> None:
    parser = _parser(Flags(_Settings, exclude=("extra",)))
    with pytest.raises(SystemExit):
        parser.parse_args(["--name", "x", "--horizon", "soon"])
    assert "argument --horizon: invalid int value: 'soon'" in capsys.readouterr().err

    def even(text: str) -> int:
        if int(text) % 2:
            raise argparse.ArgumentTypeError(f"{text} is odd; give an even number")
        return int(text)

    custom = _parser(Flags(_Settings, only=("steps", "rate"), parsers={"steps": even}))
    with pytest.raises(SystemExit):
        custom.parse_args(["--steps", "3"])
    assert "argument --steps: 3 is odd; give an even number" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        custom.parse_args(["--steps", "x"])  # a ValueError shows the parameter's name
    assert "argument --steps: invalid steps value: 'x'" in capsys.readouterr().err


def test_prefix_only_and_unset_select_and_rename_flags() -> None:
    flags = Flags(_Settings, prefix="run_", only=("name", "rate"), unset={"name": "the date"})
    parser = _parser(flags)
    assert parser.parse_args([]).run_name is None  # unset: not required any more
    assert _help_of(parser, "run_name") == "what the run is called (default: the date)"
    assert flags.values(parser.parse_args(["--run-rate", "2"])) == {"name": None, "rate": 2.0}


def test_a_field_no_flag_can_read_is_refused_not_guessed() -> None:
    with pytest.raises(TypeError, match=r"_Settings.extra: no flag reads .*exclude it"):
        _parser(Flags(_Settings))
    with pytest.raises(ValueError, match=r"no parameter\(s\) \['step'\]"):
        Flags(_Settings, exclude=("step",)).add_to(argparse.ArgumentParser())


def test_an_undocumented_field_has_no_flag() -> None:
    @dataclass
    class Bare:
        """No attributes section."""

        size: int = 1

    with pytest.raises(ValueError, match="Bare.size is not documented"):
        _parser(Flags(Bare))


def test_a_function_gives_flags_from_its_keyword_parameters_and_args_section() -> None:
    def score(run: str, *, limit: int | None = None, device: str = "cpu") -> None:
        """Score a run.

        Args:
            run: the run folder.
            limit: documents per task.
            device: where the model runs.
        """

    flags = Flags(score, exclude=("run",))
    parser = _parser(flags)
    assert flags.values(parser.parse_args(["--limit", "3"])) == {"limit": 3, "device": "cpu"}
    assert _help_of(parser, "device") == "where the model runs (default: cpu)"
