"""The throughput benchmark runs end to end (tiny budgets: this checks the script, not the speed)."""

import json
import math

import pytest

from training import ROOT


@pytest.mark.slow
def test_throughput_benchmark_quick_run_writes_every_contest(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import throughput

    out = tmp_path / "results.json"
    throughput.main(["--quick", "--repeats", "2", "--sweep-repeats", "1", "--population-contests", "dqn", "--out", str(out)])
    results = json.loads(out.read_text())
    titles = [title for title, *_ in throughput.CONTESTS]
    assert [c["contest"] for c in results["contests"]][: len(titles)] == titles
    population_rows = results["contests"][len(titles) :]
    assert len(population_rows) == 2 and all("Delightful DQN" in row["contest"] for row in population_rows)
    assert all(len(results["samples"][name]) == 2 for name in ("plain_pg", "pipeline_pg", "plain_dqn", "pipeline_dqn"))
    assert all(len(results["samples"][name]) == 2 for name in throughput.PROCESSES)
    assert len(results["samples"]["sweep_parallel"]) == 1
    for contest in results["contests"]:
        assert math.isfinite(contest["ratio"]) and contest["ratio"] > 0


@pytest.mark.slow
def test_population_benchmark_quick_run_times_every_contender(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import population

    out = tmp_path / "population.json"
    population.main(["--episodes", "2", "--out", str(out)])
    results = json.loads(out.read_text())
    assert set(results) == set(population.CONTESTS)
    for name, contest in population.CONTESTS.items():
        rows = results[name]["rows"]
        assert [row["contest"] for row in rows] == [population.label(size) for size in contest["sizes"]]
        assert rows[0]["speedup"] == 1.0
        assert all(math.isfinite(row["seconds"]) and row["seconds"] > 0 for row in rows)


def test_cartpole_slots_benchmark_times_each_way_for_each_size(monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import cartpole_slots

    monkeypatch.setattr(cartpole_slots, "STEPS", 60)
    monkeypatch.setattr(cartpole_slots, "REPEATS", 1)
    cartpole_slots.main()
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert [int(row.split("|")[1]) for row in rows] == [1, 2, 4, 8, 16] * 2  # CartPole, then Acrobot
    assert all(float(cell) > 0 for row in rows for cell in row.strip("| ").split("|")[1:])


def test_profile_steps_times_every_component_of_a_pg_and_a_dqn_run():
    # In its own process: the script wraps library functions for good.
    import subprocess
    import sys

    command = [sys.executable, str(ROOT / "benchmarks" / "profile_steps.py"), "--episodes", "4", "--dqn-episodes", "12"]
    result = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert result.returncode == 0, result.stderr
    pg, dqn = result.stdout.split("method=delight_dqn")
    for label in ("policy forward (logits, NumPy)", "loss forward", "backward", "Adam step"):
        assert label in pg
    for label in ("acting (Q forward, epsilon-greedy)", "replay add"):
        assert label in dqn


def test_startup_benchmark_times_each_command(monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import startup

    medians = startup.main(["--repeats", "1"])
    assert set(medians) == {"train.py, 1 DQN episode", "plain_dqn.py, 1 episode", "import torch"}
    assert all(value > 0 for value in medians.values())
    assert "| train.py, 1 DQN episode |" in capsys.readouterr().out
