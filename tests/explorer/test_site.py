"""The site's data files against the run folders they were built from (no browser here)."""

from __future__ import annotations

import json
import shutil
import threading
import urllib.request

import pytest
from explorer_site import MARIO, read_data, read_index

from cosplay_agents.cli import main
from cosplay_agents.core.records import DecisionRecord
from cosplay_agents.core.trajectory import read_mcap
from cosplay_agents.explorer import SiteError, build_site
from cosplay_agents.explorer.serve import make_server
from cosplay_agents.harness.report.stats import t_ci
from cosplay_agents.harness.report.tables import format_cell
from cosplay_agents.harness.run.records import iter_records, trajectory_path
from cosplay_agents.skills.bank import SkillBank

pytestmark = pytest.mark.slow


def test_index_lists_every_record_and_the_paired_episodes_of_run_b(runs, site):
    index = read_index(site.out)
    records = {r["episode_id"]: r for r in iter_records(runs.a)}
    rows = {e["id"]: e for e in index["episodes"] if e["run"] == 0}
    assert sorted(rows) == sorted(records)
    for episode_id, record in records.items():
        row = rows[episode_id]
        assert (row["agent"], row["game"], row["seat"], row["seed"], row["return"]) == (
            record["agent"],
            record["game"],
            record["seat"],
            record["seed"],
            record["return"],
        )
        steps = read_mcap(trajectory_path(runs.a, episode_id)).steps
        assert row["steps"] == len(steps)
        seat = [s for s in steps if s.agent == record["seat"]]
        counts = (record.get("usage") or {}).get(record["seat"], {}).get("counts")
        if counts:  # the list's fallbacks are the agent's own counter
            assert (row["fallbacks"], row["decisions"]) == (
                counts["fallbacks"],
                counts["decisions"],
            )
            assert row["decisions"] == len(seat)
    # run B's 2048 seed 2 does not exist: only the pairs of B are written
    b_ids = sorted(e["id"] for e in index["episodes"] if e["run"] == 1)
    assert b_ids == sorted(r["episode_id"] for r in iter_records(runs.b))
    assert [r["label"] for r in index["runs"]] == ["run-a", "run-b"]


def test_table_cells_are_the_report_cells_and_link_their_episodes(runs, site):
    index = read_index(site.out)
    keys = {e["id"]: e["key"] for e in index["episodes"] if e["run"] == 0}
    main_table = next(t for t in index["tables"] if t["name"] == "main")
    records = [r for r in iter_records(runs.a) if r["game"] == "2048" and r["agent"] == "scripted"]
    row = next(r for r in main_table["rows"] if r["label"] == "scripted")
    cell = row["cells"]["2048"]
    assert cell["text"] == format_cell(t_ci([r["return"] for r in records]), 1)
    assert sorted(cell["episodes"]) == sorted(keys[r["episode_id"]] for r in records)
    avalon = next(t for t in index["tables"] if t["name"] == "avalon")
    record = next(
        r for r in iter_records(runs.a) if r["game"] == "avalon" and r["agent"] == "scripted"
    )
    role = record["outcome"]["role"]
    scripted = next(r for r in avalon["rows"] if r["label"] == "scripted")
    assert scripted["cells"][role]["episodes"] == [keys[record["episode_id"]]]
    assert scripted["cells"][role]["text"] == f"{100.0 * record['outcome']['won']:.1f}"


def test_episode_file_holds_every_step_and_every_call(runs, site):
    index = read_index(site.out)
    row = next(
        e
        for e in index["episodes"]
        if e["run"] == 0 and "cosplay" in e["id"] and e["game"] == "avalon"
    )
    payload = read_data(site.out, "ep", row["key"])
    trajectory = read_mcap(trajectory_path(runs.a, row["id"]))
    assert [(s["t"], s["seat"], s["text"], s["action"], s["reward"]) for s in payload["steps"]] == [
        (s.t, s.agent, s.text, s.action_name, s.reward) for s in trajectory.steps
    ]
    for shown, step in zip(payload["steps"], trajectory.steps, strict=True):
        record = DecisionRecord.from_extras(step.extras)
        if record is None:
            assert shown["d"] is None
            continue
        assert [c["messages"] for c in shown["d"]["calls"]] == [c.messages for c in record.calls]
        assert [c["completion"] for c in shown["d"]["calls"]] == [
            c.completion for c in record.calls
        ]
        assert ("action" in shown["d"]["fallbacks"]) == record.fallback
        assert shown["d"]["intention"] == record.intention


def test_bank_file_resolves_instances_to_their_episodes(runs, site):
    index = read_index(site.out)
    bank = SkillBank.load(runs.a / "skills" / "2048.json")
    payload = read_data(site.out, "bank", index["banks"][0]["key"])
    assert [s["id"] for s in payload["skill_list"]] == list(bank.skills)
    keys = {e["id"]: e["key"] for e in index["episodes"] if e["run"] == 0}
    for shown, skill in zip(payload["skill_list"], bank.skills.values(), strict=True):
        assert shown["contract"]["add"] == list(skill.contract.add)
        assert shown["protocol"]["plan"] == list(skill.protocol.plan)
        assert [i["site_key"] for i in shown["instances"]] == [
            keys[i.episode_id] for i in skill.instances
        ]
    assert index["banks"][0]["growth"] == [
        {k: getattr(g, k) for k in ("update", "discovered", "active", "merged", "split", "retired")}
        for g in bank.growth
    ]


def test_coevolution_site_has_the_bank_of_every_checkpoint(runs, coevolve_site):
    index = read_index(coevolve_site.out)
    assert [(b["label"], b["iteration"]) for b in index["banks"]] == [
        ("iteration 0", 0),
        ("iteration 1", 1),
    ]
    assert [e["group"] for e in index["episodes"]] == ["rollouts"] * len(index["episodes"])
    assert sorted({e["iteration"] for e in index["episodes"]}) == [0, 1]
    assert [m["iteration"] for m in index["metrics"]] == [0, 1]
    bank = SkillBank.load(runs.coevolve / "checkpoints" / "iter-0001" / "bank.json")
    for skill in bank.skills.values():
        assert index["skill_versions"][skill.skill_id]["b1"] == skill.version


@pytest.mark.skipif(not MARIO, reason="needs the mario extra")
def test_mario_frames_are_written_and_referenced(site):
    index = read_index(site.out)
    row = next(e for e in index["episodes"] if e["game"] == "mario" and e["run"] == 0)
    payload = read_data(site.out, "ep", row["key"])
    assert row["frames"] == len(payload["steps"]) == 4
    for step in payload["steps"]:
        assert step["frame"] == f"frames/{row['key']}/{step['t']}.png"
        assert (site.out / step["frame"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_rebuild_clears_the_old_site_and_refuses_other_folders(runs, tmp_path):
    out = tmp_path / "site"
    build_site(runs.b, out, frames=False)
    (out / "data" / "ep" / "stale.js").write_text("old")
    build_site(runs.b, out, frames=False)
    assert not (out / "data" / "ep" / "stale.js").exists()
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep me")
    with pytest.raises(SiteError, match="is not empty and is not an explorer site"):
        build_site(runs.b, other)
    assert (other / "notes.txt").read_text() == "keep me"


def test_a_damaged_trajectory_costs_its_episode_view_only(runs, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(runs.b, run)
    damaged = sorted((run / "trajectories").glob("*.mcap"))[0]
    damaged.write_bytes(damaged.read_bytes()[:40])
    with pytest.raises(Exception) as failure:  # what the MCAP reader says of it
        read_mcap(damaged)
    result = build_site(run, tmp_path / "out", frames=False)
    assert result.notes == (f"{damaged.stem}: trajectory unreadable ({failure.type.__name__})",)
    row = next(e for e in read_index(result.out)["episodes"] if e["id"] == damaged.stem)
    assert row["has_trajectory"] is False
    assert not (result.out / "data" / "ep" / f"{row['key']}.js").exists()


def test_cli_explore_and_the_server(runs, tmp_path, capsys):
    out = tmp_path / "cli-site"
    assert main(["explore", str(runs.b), "--out", str(out), "--no-frames"]) == 0
    printed = capsys.readouterr().out
    n = len(list(iter_records(runs.b)))
    summary = f"{n} episode(s), 0 skill bank(s), 0 frame(s); open it in a browser"
    assert printed == f"{out / 'index.html'}: {summary}\n"
    assert main(["explore", str(tmp_path / "missing")]) == 2
    server = make_server(out, 0)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        base = f"http://127.0.0.1:{server.server_port}/"
        page = urllib.request.urlopen(base + "index.html", timeout=10).read().decode()
        assert '<script src="data/index.js"></script>' in page
        data = urllib.request.urlopen(base + "data/index.js", timeout=10).read().decode()
        assert json.loads(data[data.index("{") : data.rindex(")")])["runs"][0]["label"] == "run-b"
    finally:
        server.shutdown()
        server.server_close()
