"""The shared contracts of cosplay_agents.core: seeds, the adapter map, the decision record."""

from __future__ import annotations

import pytest

from cosplay_agents.core import (
    DECISION_SCHEMA,
    DEFAULT_ADAPTERS,
    FUNCTIONS,
    AdapterMap,
    CallRecord,
    DecisionRecord,
    RecordSchemaError,
    SampledTokens,
    derive_seed,
    parse_seeds,
)


def test_parse_seeds_reads_lists_and_inclusive_ranges_in_order() -> None:
    assert parse_seeds("0-3,10") == [0, 1, 2, 3, 10]
    assert parse_seeds(" 7 , 2-2 ") == [7, 2]


@pytest.mark.parametrize(
    ("text", "message"),
    [("", "bad seed ''"), ("a", "bad seed 'a'"), ("5-2", "bad seed range '5-2'"),
     ("1,-3", "bad seed '-3'"), ("1-x", "bad seed '1-x'")],
)  # fmt: skip
def test_parse_seeds_rejects_bad_lists_naming_the_part(text: str, message: str) -> None:
    with pytest.raises(ValueError, match=message) as info:
        parse_seeds(text)
    assert "e.g. 0-15 or 3,5,8" in str(info.value)


def test_derive_seed_is_stable_and_separates_parts() -> None:
    assert derive_seed(3, "player_1") == derive_seed(3, "player_1")
    assert derive_seed(3, "player_1") != derive_seed(3, "player_2")
    assert derive_seed("ab", "c") != derive_seed("a", "bc")
    assert 0 <= derive_seed("x") < 2**31


def test_default_map_has_one_adapter_per_function_in_paper_order() -> None:
    assert FUNCTIONS == ("retrieval", "action", "segmentation", "contract", "curator")
    assert DEFAULT_ADAPTERS.names() == (
        "skill_retrieval", "action_taking", "segmentation", "contract", "curator"
    )  # fmt: skip
    assert DEFAULT_ADAPTERS.adapter_for("action") == "action_taking"


def test_a_merged_variant_is_another_map() -> None:
    merged = AdapterMap.merged("shared")
    assert merged.names() == ("shared",)
    assert {merged.adapter_for(f) for f in FUNCTIONS} == {"shared"}
    partial = AdapterMap.from_mapping({"segmentation": None, "contract": None, "curator": None})
    assert partial.names() == ("skill_retrieval", "action_taking")
    assert partial.adapter_for("curator") is None


def test_adapter_map_errors_name_the_functions() -> None:
    with pytest.raises(ValueError, match="unknown adapter function 'skill'"):
        DEFAULT_ADAPTERS.adapter_for("skill")
    with pytest.raises(ValueError, match=r"unknown adapter function\(s\) \['policy'\]"):
        AdapterMap.from_mapping({"policy": "x"})
    with pytest.raises(ValueError, match="non-empty name"):
        AdapterMap(action="  ")


def _record() -> DecisionRecord:
    tokens = SampledTokens([1, 2], [3], [-0.5], "action_taking", 2)
    call = CallRecord("action", [{"role": "user", "content": "go"}], "ACTION: 1",
                      "action_taking", "m", None, 5, 3, tokens)  # fmt: skip
    return DecisionRecord("cosplay", "2048", 4, skill="S1", fallback=True, calls=[call])


def test_decision_record_round_trips_through_its_json_form() -> None:
    record = _record()
    data = record.as_dict()
    assert data["decision_schema"] == DECISION_SCHEMA == 1
    assert data["calls"][0]["training"]["completion_ids"] == [3]
    assert DecisionRecord.from_extras(data) == record


def test_steps_without_a_record_read_as_none() -> None:
    assert DecisionRecord.from_extras({}) is None
    assert DecisionRecord.from_extras({"intention": "x"}) is None


def test_records_of_another_schema_or_missing_fields_are_refused() -> None:
    data = _record().as_dict()
    with pytest.raises(RecordSchemaError, match="schema 2; this cosplay reads schema 1"):
        DecisionRecord.from_extras({**data, "decision_schema": 2})
    del data["game"]
    with pytest.raises(RecordSchemaError, match=r"lacks required field\(s\) \['game'\]"):
        DecisionRecord.from_extras(data)
