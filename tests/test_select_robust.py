"""tools/select_robust.py: the selection rule of docs/models.md ranks snapshots as it says."""

from pathlib import Path

import pytest
from scripts import load_script


@pytest.fixture
def select_robust():
    return load_script("tools/select_robust.py")


def suite_rows(nominal_fall, middle, combined=280.0):
    """run_suite's rows: nominal, then (mean, fall rate) per middle level, then combined."""
    rows = [{"condition": "nominal", "middle": False, "mean": 300.0, "fall_rate": nominal_fall}]
    rows += [
        {"condition": f"level {i}", "middle": True, "mean": mean, "fall_rate": falls}
        for i, (mean, falls) in enumerate(middle)
    ]
    return [*rows, {"condition": "combined", "middle": False, "mean": combined, "fall_rate": 0.0}]


ROWS = {
    # Tied on the middle fall rate (0.05) with target_0020000; its worst middle level is lower.
    # Counting the nominal row as a middle level would make it the choice.
    "actor_0020000.pt": suite_rows(0.0, [(250.0, 0.1), (290.0, 0.0)]),
    "target_0020000.pt": suite_rows(1.0, [(290.0, 0.0), (260.0, 0.1)], combined=270.0),
    # Walks best on average and falls most.
    "actor_0040000.pt": suite_rows(0.0, [(300.0, 0.2), (300.0, 0.2)]),
    # Before --from-step: never scored.
    "actor_0010000.pt": suite_rows(0.0, [(300.0, 0.0), (300.0, 0.0)]),
}


def test_the_lowest_middle_fall_rate_wins_then_the_best_worst_level(
    select_robust, monkeypatch, tmp_path, capsys
):
    for name in [*ROWS, "checkpoint.pt", "actor_final.pt"]:
        (tmp_path / name).touch()
    rows = select_robust.target_rows()[:4]  # as many as suite_rows gives
    scored = []

    def run_row(policy, model, row, episodes, seed):
        assert (policy, episodes, seed) == ("td3", 3, 7)
        scored.append(Path(model).name)
        return ROWS[Path(model).name][rows.index(row)]

    monkeypatch.setattr(select_robust, "target_rows", lambda: rows)
    monkeypatch.setattr(select_robust, "run_row", run_row)
    args = [str(tmp_path), "--episodes", "3", "--seed", "7", "--from-step", "15000", "--jobs", "1"]
    assert select_robust.main(args) == 0
    out, err = capsys.readouterr()
    in_order = ["actor_0020000.pt", "actor_0040000.pt", "target_0020000.pt"]
    assert scored == [name for name in in_order for _ in rows]
    assert out.splitlines() == [
        "step,actor,nominal,middle_mean,middle_min,middle_fall_rate,combined",
        "20000,actor,300.0,270.0,250.0,0.05,280.0",
        "40000,actor,300.0,300.0,300.0,0.2,280.0",
        "20000,target,300.0,275.0,260.0,0.05,270.0",
    ]
    assert err.strip() == "# chosen: target at step 20000"


def test_a_folder_without_snapshots_is_an_error(select_robust, tmp_path, capsys):
    (tmp_path / "checkpoint.pt").touch()
    assert select_robust.main([str(tmp_path)]) == 2
    assert "no actor_N.pt or target_N.pt" in capsys.readouterr().err


def test_the_next_tier_grades_its_levels_and_the_combined_row(select_robust):
    def row(condition, mean, falls, middle=False, next_tier=False):
        return {"condition": condition, "mean": mean, "fall_rate": falls, "middle": middle,
                "next_tier": next_tier}  # fmt: skip

    rows = [
        row("nominal", 320.0, 0.0),
        row("command delay", 200.0, 0.3, middle=True),  # 20 ms: not the tier's level
        row("command delay", 260.0, 0.1, next_tier=True),
        row("control rate", 280.0, 0.0, next_tier=True),
        row("combined", 240.0, 0.2),
    ]
    tier = select_robust.summarize(Path("target_0050000.pt"), rows, next_tier=True)
    assert (tier["middle_min"], tier["middle_fall_rate"], tier["middle_mean"]) == (
        240.0,
        0.1,
        260.0,
    )
    middle = select_robust.summarize(Path("target_0050000.pt"), rows)
    assert (middle["middle_min"], middle["middle_fall_rate"]) == (200.0, 0.3)
    assert select_robust.TIER_FIELDS[3:6] == ("tier_mean", "tier_min", "tier_fall_rate")
    steady = {"middle_min": 250.0, "middle_fall_rate": 0.0}
    fast = {"middle_min": 280.0, "middle_fall_rate": 0.02}
    assert select_robust.choose([steady, fast], next_tier=True) is fast
    assert select_robust.choose([steady, fast]) is steady
