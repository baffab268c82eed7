"""The site in a real browser (headless system Chromium through Playwright), from file://.

Every test opens the page from disk, as a user would, navigates by clicks and keys, checks
what is shown against the run folder's records, MCAP files and banks, and saves a screenshot
(to a temporary folder, or $COSPLAY_EXPLORER_SHOTS).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from explorer_site import MARIO, read_index

from cosplay_agents.core.records import DecisionRecord
from cosplay_agents.core.trajectory import read_mcap
from cosplay_agents.explorer import compare_runs, load_run
from cosplay_agents.explorer.compare_text import comparison_payload
from cosplay_agents.harness.report.stats import t_ci
from cosplay_agents.harness.report.tables import format_cell
from cosplay_agents.harness.run.records import iter_records, trajectory_path
from cosplay_agents.skills.bank import SkillBank

pytestmark = pytest.mark.slow


@pytest.fixture
def page(browser: Any) -> Iterator[Any]:
    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    tab = context.new_page()
    errors: list[str] = []
    tab.on("pageerror", lambda exc: errors.append(str(exc)))
    tab.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    yield tab
    context.close()
    assert errors == []


def _open(page: Any, out: Path, route: str, view: str) -> None:
    page.goto(f"{out.as_uri()}/index.html#{route}")
    _ready(page, view)


def _ready(page: Any, view: str) -> None:
    page.wait_for_function(f"document.body.dataset.ready === {view!r}", timeout=15_000)


def _shot(page: Any, shots: Path, name: str) -> None:
    page.screenshot(path=str(shots / f"{name}.png"), full_page=True)


def _step(page: Any) -> int:
    return int(page.get_attribute(".step h2", "data-step"))


def test_overview_cells_are_the_records_and_open_their_episodes(runs, site, page, shots):
    _open(page, site.out, "/", "overview")
    records = sorted(
        (r for r in iter_records(runs.a) if r["game"] == "2048" and r["agent"] == "scripted"),
        key=lambda r: r["episode_id"],
    )
    cell = page.locator("figure[data-table=main] tr", has_text="scripted").locator(
        "td[data-col='2048']"
    )
    assert cell.inner_text() == format_cell(t_ci([r["return"] for r in records]), 1)
    assert page.locator("[data-plot=main] svg a.barlink").count() >= 2
    _shot(page, shots, "overview")
    cell.locator("a").click()
    _ready(page, "cell")
    assert page.locator("a.eplink").all_inner_texts() == [r["episode_id"] for r in records]
    _shot(page, shots, "cell-list")


def test_episode_view_shows_each_step_and_call_and_answers_the_keys(runs, site, page, shots):
    index = read_index(site.out)
    row = next(
        e
        for e in index["episodes"]
        if e["run"] == 0 and e["game"] == "avalon" and "cosplay" in e["id"]
    )
    steps = read_mcap(trajectory_path(runs.a, row["id"])).steps
    _open(page, site.out, f"/episode/{row['key']}", "episode")
    assert page.locator("ol.transcript li").count() == len(steps)
    assert (
        page.locator("ol.transcript li")
        .first.inner_text()
        .startswith(f"0 {steps[0].agent}: {steps[0].action_name}")
    )
    assert page.inner_text("pre.observation") == steps[0].text
    decided = [s for s in steps if DecisionRecord.from_extras(s.extras) is not None]
    assert decided, "the decision agent made no decision in this episode"
    while _step(page) != decided[0].t:
        page.keyboard.press("ArrowRight")
    record = DecisionRecord.from_extras(decided[0].extras)
    prompts = page.locator("details.call").first.locator("pre.prompt").all_inner_texts()
    assert prompts == [m["content"] for m in record.calls[0].messages]
    assert (
        page.locator("details.call").first.locator("pre.reply").inner_text()
        == record.calls[0].completion
    )
    badge = page.locator(".step h2 .badge.bad")
    assert badge.count() == (1 if record.fallback or record.intention_source == "fallback" else 0)
    _shot(page, shots, "episode-avalon")
    page.keyboard.press("End")
    assert _step(page) == steps[-1].t
    page.keyboard.press("Home")
    assert _step(page) == steps[0].t
    fallbacks = [s.t for s in decided if DecisionRecord.from_extras(s.extras).fallback]
    later = [t for t in fallbacks if t > steps[0].t]
    if later:
        page.keyboard.press("f")
        assert _step(page) == later[0] and page.locator(".step h2 .badge.bad").count() == 1
    page.click("button[data-seat='player_0']")
    seat_steps = [s.t for s in steps if s.agent == "player_0"]
    shown = page.locator(".timeline .tick:not(.hidden)")
    assert [int(t) for t in shown.evaluate_all("els => els.map(e => e.dataset.t)")] == seat_steps
    page.keyboard.press("Home")
    page.keyboard.press("ArrowRight")
    assert [_step(page)] == seat_steps[1:2]  # the seat's second step, skipping the others'
    assert page.evaluate("location.hash").startswith(f"#/episode/{row['key']}?t=")


@pytest.mark.skipif(not MARIO, reason="needs the mario extra")
def test_mario_episode_shows_the_emulator_frame(site, page, shots):
    index = read_index(site.out)
    row = next(
        e
        for e in index["episodes"]
        if e["run"] == 0 and e["game"] == "mario" and "cosplay" in e["id"]
    )
    _open(page, site.out, f"/episode/{row['key']}?t=2", "episode")
    page.wait_for_function(
        "document.querySelector('img.frame') && document.querySelector('img.frame').complete"
    )
    size = page.eval_on_selector("img.frame", "img => [img.naturalWidth, img.naturalHeight]")
    assert (
        size == [256, 240]
        and page.get_attribute("img.frame", "src") == f"frames/{row['key']}/2.png"
    )
    _shot(page, shots, "episode-mario")


def test_bank_view_shows_the_skills_and_opens_an_instance_segment(runs, site, page, shots):
    bank = SkillBank.load(runs.a / "skills" / "2048.json")
    _open(page, site.out, "/bank/b0", "bank")
    assert page.locator("table.skills tr[data-skill]").evaluate_all(
        "els => els.map(e => e.dataset.skill)"
    ) == list(bank.skills)
    skill = next(iter(bank.skills.values()))
    detail = page.locator(f"section.skill[data-skill='{skill.skill_id}']")
    assert skill.name in detail.locator("h2").inner_text()
    adds = (
        detail.locator("dt", has_text="adds").locator("xpath=following-sibling::dd[1]").inner_text()
    )
    assert adds == (", ".join(skill.contract.add) or "(nothing)")
    assert detail.locator("table.instances tbody tr").count() == len(skill.instances)
    _shot(page, shots, "bank")
    instance = skill.instances[0]
    detail.locator("a.seglink").first.click()
    _ready(page, "episode")
    assert page.locator(".timeline .tick.seg").count() == instance.end - instance.start
    steps = read_mcap(trajectory_path(runs.a, instance.episode_id)).steps
    assert _step(page) == steps[instance.start].t
    assert page.inner_text("h1") == instance.episode_id
    _shot(page, shots, "bank-segment")


def test_coevolution_bank_at_every_iteration(runs, coevolve_site, page, shots):
    _open(page, coevolve_site.out, "/", "overview")
    assert page.locator("section", has_text="Training").locator("svg.plot").count() == 1
    page.click("header a:has-text('Skill bank')")
    _ready(page, "bank")
    assert page.locator("[data-bank]").all_inner_texts() == ["iteration 0", "iteration 1"]
    page.click("[data-bank=b0]")
    _ready(page, "bank")
    assert page.inner_text("h1") == "Skill bank: iteration 0 (2048)"
    bank = SkillBank.load(runs.coevolve / "checkpoints" / "iter-0000" / "bank.json")
    assert page.locator("table.skills tr[data-skill]").count() == len(bank.skills)
    _shot(page, shots, "bank-iterations")


def test_compare_view_is_the_cli_comparison_with_both_episodes_linked(runs, site, page, shots):
    index = read_index(site.out)
    comp = compare_runs(load_run(runs.a), load_run(runs.b))
    keys = [{e["id"]: e["key"] for e in index["episodes"] if e["run"] == n} for n in (0, 1)]
    expected = comparison_payload(comp, keys[0], keys[1])
    _open(page, site.out, "/compare/1", "compare")
    rows = page.locator("table.compare tbody tr")
    assert rows.count() == len(expected["groups"])
    for i, group in enumerate(expected["groups"]):
        cells = rows.nth(i).locator("td").all_inner_texts()
        assert cells[:4] == [group["game"], group["agent"], group["metric"], str(group["n"])]
        assert cells[6:] == [
            group["diff"],
            group["interval"],
            group["fallbacks_a"],
            group["fallbacks_b"],
        ]
    assert page.text_content("pre.compare-text") == expected["text"]
    settings = page.locator("ul.settings li").all_inner_texts()
    assert any(s.startswith("max_steps: A 12 | B 10") for s in settings)
    _shot(page, shots, "compare")
    first = expected["groups"][0]["pairs"][0]
    details = page.locator("details.pairs").first
    details.locator("summary").click()
    details.locator("tbody tr").first.locator("td").nth(3).locator("a").click()
    _ready(page, "episode")
    assert page.inner_text("h1") == next(
        e["id"] for e in index["episodes"] if e["key"] == first["b"]
    )
