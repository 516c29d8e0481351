"""The throughput benchmark runs end to end (tiny budgets: this checks the script, not the speed)."""

import importlib
import json
import math
import re
import subprocess
import sys

import pytest

from training import ROOT


def assert_population_results(population, results):
    assert set(results) == set(population.CONTESTS)
    for name, contest in population.CONTESTS.items():
        rows = results[name]["rows"]
        assert [row["contest"] for row in rows] == [population.label(size) for size in contest["sizes"]]
        assert rows[0]["speedup"] == 1.0 and rows[0]["call_ratio"] == 1.0
        assert all(math.isfinite(row["seconds"]) and row["seconds"] > 0 for row in rows)
        # Both population sizes make the same groups on 2 workers: the same members' steps.
        assert rows[1]["env_steps"] == rows[2]["env_steps"] > 0
        # A group steps its members side by side: fewer calls than a worker's share of the runs one at a time.
        assert all(row["call_ratio"] > 1.5 for row in rows[1:])


@pytest.mark.slow
def test_population_and_throughput_benchmarks_quick_runs_write_every_contest(tmp_path, monkeypatch):
    # One test for both scripts: throughput.py's population rows are population.py's DQN contest,
    # which (same budget, same rounds) is run once here and handed to both.
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import population
    import throughput

    run_contest, contests_run = population.run_contest, {}

    def run_contest_once(name, episodes=None, repeats=1):
        if (name, episodes, repeats) not in contests_run:
            contests_run[name, episodes, repeats] = run_contest(name, episodes, repeats)
        return contests_run[name, episodes, repeats]

    monkeypatch.setattr(population, "run_contest", run_contest_once)
    # The DQN contest on four runs (the script's logic on a smaller grid; the PG contest's sweeps
    # differ in their overrides only, and its lockstep counting is checked below without processes).
    monkeypatch.setattr(population, "CONTESTS", {
        "dqn": {**population.CONTESTS["dqn"], "sweep": ["seed=0,1,2,3", "method=delight_dqn"], "runs": 4, "sizes": [1, 2, 4]},
    })
    population.main(["--contest", "dqn", "--episodes", "2", "--out", str(tmp_path / "population.json")])
    assert_population_results(population, json.loads((tmp_path / "population.json").read_text()))

    out = tmp_path / "results.json"
    throughput.main(["--quick", "--repeats", "1", "--sweep-repeats", "1", "--population-contests", "dqn", "--out", str(out)])
    assert set(contests_run) == {("dqn", throughput.QUICK["population_episodes"], 1)}
    results = json.loads(out.read_text())
    titles = [title for title, *_ in throughput.CONTESTS]
    assert [c["contest"] for c in results["contests"]][: len(titles)] == titles
    population_rows = results["contests"][len(titles) :]
    assert len(population_rows) == 2 and all("Delightful DQN" in row["contest"] for row in population_rows)
    assert all(len(results["samples"][name]) == 1 for name in ("plain_pg", "pipeline_pg", "plain_dqn", "pipeline_dqn"))
    assert all(len(results["samples"][name]) == 1 for name in throughput.PROCESSES)
    assert len(results["samples"]["sweep_parallel"]) == 1
    for contest in results["contests"]:
        assert math.isfinite(contest["ratio"]) and contest["ratio"] > 0


def test_throughput_benchmark_runs_only_the_contests_asked_for(tmp_path, monkeypatch):
    # An in-process contest (the quick run above runs the whole-process ones).
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import throughput

    out, contest = tmp_path / "results.json", "pipeline_pg16"
    throughput.main(["--quick", "--repeats", "2", "--contests", contest, "--out", str(out)])
    results = json.loads(out.read_text())
    asked = [(title, ours, base) for title, ours, base, _ in throughput.CONTESTS if ours == contest]
    assert [c["contest"] for c in results["contests"]] == [title for title, *_ in asked]
    assert set(results["samples"]) == {name for _, ours, base in asked for name in (ours, base)}
    assert results["populations"] == {}
    assert all(len(values) == 2 for values in results["samples"].values())


def test_population_benchmark_counts_the_busiest_processs_env_step_calls(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import population

    lengths = {"a": [10, 30], "b": [20, 5], "c": [7, 7]}
    for name, episodes in lengths.items():
        (tmp_path / name).mkdir()
        rows = "".join(f"{e},{n}\n" for e, n in enumerate(episodes, 1))
        (tmp_path / name / "metrics.csv").write_text("episode,length\n" + rows)
    # One run per process: 79 steps, shared by the two workers.
    assert population.busiest_calls(tmp_path, lockstep_episodes=True) == {"env_steps": 79, "busiest_calls": 39.5}
    (tmp_path / ".population").mkdir()
    groups = [[{"run_dir": str(tmp_path / "a")}, {"run_dir": str(tmp_path / "b")}], [{"run_dir": str(tmp_path / "c")}]]
    (tmp_path / ".population" / "batch-0-1.json").write_text(json.dumps({"groups": groups}))
    # Lockstep episodes: a and b take max(10, 20) + max(30, 5) rounds; otherwise as many as a's 40 steps.
    assert population.busiest_calls(tmp_path, lockstep_episodes=True) == {"env_steps": 79, "busiest_calls": 50}
    assert population.busiest_calls(tmp_path, lockstep_episodes=False) == {"env_steps": 79, "busiest_calls": 40}


def test_cartpole_slots_benchmark_times_each_way_for_each_size(tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import cartpole_slots

    monkeypatch.setattr(cartpole_slots, "STEPS", 60)
    monkeypatch.setattr(cartpole_slots, "REPEATS", 1)
    cartpole_slots.main(["--out", str(tmp_path / "slots.json")])
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert [int(row.split("|")[1]) for row in rows] == [1, 2, 4, 8, 16] * 2  # CartPole, then Acrobot
    assert all(float(cell) > 0 for row in rows for cell in row.strip("| ").split("|")[1:])


@pytest.mark.slow  # a process of its own
def test_profile_steps_times_every_component_of_a_pg_and_a_dqn_run(tmp_path):
    # In its own process: the script wraps library functions for good.
    import subprocess
    import sys

    command = [sys.executable, str(ROOT / "benchmarks" / "profile_steps.py"), "--episodes", "4", "--dqn-episodes", "12",
               "--out", str(tmp_path / "profile.json")]
    result = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert result.returncode == 0, result.stderr
    pg, dqn = result.stdout.split("method=delight_dqn")
    # CartPole's episodes are collected by one compiled call (its policy, draws, dynamics and writes)
    for label in ("episodes, compiled (policy, env, writes)", "loss forward", "backward", "Adam step"):
        assert label in pg
    for label in ("acting (Q forward, epsilon-greedy)", "replay add"):
        assert label in dqn


@pytest.mark.slow  # a process of its own
def test_profile_steps_times_a_population_group_and_its_first_member_alone(tmp_path):
    import subprocess
    import sys

    command = [sys.executable, str(ROOT / "benchmarks" / "profile_steps.py"), "--group", "pg", "--group-episodes", "3",
               "--out", str(tmp_path / "profile.json")]
    result = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert result.returncode == 0, result.stderr
    reports = [block for block in result.stdout.split("\n\n") if block.startswith("method=dpg episodes=3,")]
    group, alone = (block.split("\n") for block in reports)
    assert group[0].count("seed=") == 8 and "us/round" in group[1]
    assert any(line.startswith("episodes, compiled") for line in group)
    assert alone[0].count("seed=") == 1 and "us/step" in alone[1]
    # A group's rounds: at least its longest member's steps, at most all its members' steps.
    calls = int(group[0].split(" env-step calls")[0].split()[-1])
    steps = int(group[0].split(" env steps:")[0].split()[-1])
    assert steps / 8 <= calls <= steps


@pytest.mark.slow  # three whole processes
def test_startup_benchmark_times_each_command(tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import startup

    medians = startup.main(["--repeats", "1", "--out", str(tmp_path / "startup.json")])
    assert set(medians) == {"train.py, 1 DQN episode", "plain_dqn.py, 1 episode", "import torch"}
    assert all(value > 0 for value in medians.values())
    assert "| train.py, 1 DQN episode |" in capsys.readouterr().out


@pytest.mark.slow  # builds cheetah-run's actor (dm_control)
def test_pandas_probe_benchmark_counts_the_actors_from_any_calls_and_times_both_sides(tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import pandas_probe

    results = pandas_probe.main(["--rounds", "2", "--out", str(tmp_path / "probe.json")])
    if not results:  # pandas installed: nothing to record
        assert "pandas is installed here" in capsys.readouterr().out
        return
    assert json.loads((tmp_path / "probe.json").read_text()) == results
    assert results["from_any_calls_a_step"] >= 1  # the actor's TensorDictModules write through it
    assert all(len(values) == 2 and min(values) > 0 for sides in results["samples"].values() for values in sides.values())
    assert "pandas" not in sys.modules  # put back as it was
    assert "| the actor's collection, an env step (us) |" in capsys.readouterr().out


@pytest.mark.slow  # builds cheetah-run's actor (dm_control) twice
def test_acting_draw_benchmark_times_both_sampling_steps_on_equal_batches(tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import acting_draw

    from torchrl_delight.study.trainers.actor_learner import RescoredActor

    own = RescoredActor.draw
    results = acting_draw.main(["--rounds", "2", "--out", str(tmp_path / "draw.json")])
    assert json.loads((tmp_path / "draw.json").read_text()) == results
    assert results["batches_equal"] is True  # the two steps act alike
    assert all(len(values) == 2 and min(values) > 0 for values in results["samples_us"].values())
    assert RescoredActor.draw is own  # put back
    assert "| cheetah-run, inline, 256 steps a round |" in capsys.readouterr().out


def test_ppo_update_benchmark_times_both_arms_with_and_without_the_speed_paths(tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import ppo_update

    from torchrl_delight.study.trainers import losses, ppo

    ppo_update.main(["--members", "1", "2", "--steps", "128", "--epochs", "1", "--rounds", "1", "--out", str(tmp_path / "p.json")])
    rows = [line.split("|")[1:-1] for line in capsys.readouterr().out.splitlines() if line.startswith("| ppo")]
    assert [(arm.strip(), int(members)) for arm, members, *_ in rows] == [("ppo", 1), ("ppo", 2), ("ppo_dg", 1), ("ppo_dg", 2)]
    assert all(float(share) > 0 for *_, share in rows)
    assert ppo.estimate_gae is losses.estimate_gae  # put back after each timed update


def test_collection_benchmark_times_both_paths_on_both_tasks(tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import collection

    ratios = collection.main(["--members", "1", "3", "--rounds", "1", "--batches", "2", "--out", str(tmp_path / "c.json")])
    assert set(ratios) == {f"{task} {members}" for task in collection.TASKS for members in (1, 3)}
    rows = [line.split("|")[1:-1] for line in capsys.readouterr().out.splitlines() if line.startswith("| ") and "-v1" in line]
    assert len(rows) == 4 and all(float(cell) > 0 for row in rows for cell in row[2:])


def test_dqn_update_benchmark_puts_the_weight_gradient_back(tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import dqn_update

    from torchrl_delight.study import modules

    medians = dqn_update.main(["--rows", "wgrad", "--rounds", "1", "--updates", "2", "--out", str(tmp_path / "d.json")])
    assert len([name for name in medians if " / " in name]) == 2 and all(value > 0 for value in medians.values())
    assert modules.weight_gradient is not dqn_update.autograd_order


def test_pg_update_benchmark_times_every_piece_and_puts_the_study_code_back(tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import pg_update

    from torchrl_delight.study import modules
    from torchrl_delight.study.trainers import losses

    recursion, weight_gradient = losses.reverse_recursion, modules.weight_gradient
    results = pg_update.main(["--members", "2", "--envs", "2", "--rounds", "1", "--updates", "2", "--pieces", "--out", str(tmp_path / "g.json")])
    rows = {name for name in results[2] if not name.endswith(" / library") and name != "shape"}
    assert rows == {"library", "study", *pg_update.PIECES, "weight gradients in autograd's order"}
    assert losses.reverse_recursion is recursion and modules.weight_gradient is weight_gradient


@pytest.mark.slow  # two whole sweeps
def test_presets_benchmark_times_a_slice_from_both_checkouts(tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import presets

    monkeypatch.setattr(presets, "SLICES", {"study": ["+cell=cartpole-dpg,cartpole-reinforce", "seed=0", "episodes=2"]})
    out = tmp_path / "presets.json"
    results = presets.main(["--baseline", str(ROOT), "--out", str(out)])
    assert json.loads(out.read_text()) == results
    samples = results["study"]["samples"]
    # Both sides ran the same slice: one run per cell, the same command, the same env steps.
    assert [s["runs"] for s in samples["ours"] + samples["baseline"]] == [2, 2]
    assert samples["ours"][0]["env_steps"] == samples["baseline"][0]["env_steps"] > 0
    assert results["study"]["ratio"] == pytest.approx(samples["ours"][0]["seconds"] / samples["baseline"][0]["seconds"])
    assert "| study: `+cell=cartpole-dpg,cartpole-reinforce seed=0 episodes=2` |" in capsys.readouterr().out


def test_presets_benchmark_refuses_a_baseline_that_is_not_a_checkout(tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import presets

    with pytest.raises(SystemExit):
        presets.main(["--baseline", str(tmp_path)])
    assert capsys.readouterr().err == f"error: argument --baseline: {tmp_path} is not allowed: no train.py there; give the root of a checkout\n"


# Every benchmark script refuses a bad argument in one line (exit status 2) before any work
# starts: (its arguments, what the line must name). Parsing comes first in each script's main,
# so calling main with them runs nothing.
BENCHMARKS = ROOT / "benchmarks"
SCRIPTS = sorted(p.stem for p in BENCHMARKS.glob("*.py") if 'if __name__ == "__main__"' in p.read_text())
REPEATS_0 = "argument --repeats: 0 is not allowed: must be an integer >= 1"
BAD_ARGUMENTS = {
    "acting_draw": [(["--rounds", "0"], "--rounds: 0 is not allowed: must be an integer >= 1"),
                    (["--out", "draw.csv"], "draw.csv is not allowed")],
    "actor_learner": [(["--updates", "0"], "--updates: 0 is not allowed: must be an integer >= 1"),
                      (["--backends", "threads"], "invalid choice: 'threads'"),
                      (["--out", "/no/such/dir/actor_learner.json"], "must be a .json file in an existing directory")],
    "cartpole_slots": [(["--repeats", "3"], "unrecognized arguments: --repeats 3"), (["--out", "x.csv"], "x.csv is not allowed")],
    "collection": [(["--rounds", "0"], "--rounds: 0 is not allowed: must be an integer >= 1"),
                   (["--members", "8", "-1"], "--members: -1 is not allowed")],
    "compare_runs": [(["/no/such/dir", "."], "reference: /no/such/dir is not allowed: must be an existing directory")],
    "dqn_update": [(["--updates", "0"], "--updates: 0 is not allowed"), (["--rows", "nope"], "invalid choice: 'nope'")],
    "envpool_lunarlander": [(["16"], "unrecognized arguments: 16")],
    "jax_peer": [(["pg", "--episodes", "0", "--members", '[{"seed": 0, "eta": 1}]'], "--episodes: 0 is not allowed"),
                 (["pg", "--episodes", "3", "--members", "[]"], "--members: [] is not allowed: must be a non-empty JSON list"),
                 (["pg", "--episodes", "3", "--members", '[{"seed": 0, "eta": 0}]'], "is not allowed"),
                 (["ppo", "--episodes", "3", "--members", "[]"], "invalid choice: 'ppo'")],
    "jax_population": [(["--repeats", "0"], REPEATS_0), (["--episodes", "-3"], "--episodes: -3 is not allowed")],
    "kondo_update": [(["--repeats", "0"], "--repeats: 0 is not allowed: must be an integer >= 1"),
                     (["--fractions", "0.1", "1.5"], "--fractions: 1.5 is not allowed: must be a number in (0, 1]"),
                     (["--cases", "cnn"], "invalid choice: 'cnn'")],
    "pandas_probe": [(["--rounds", "0"], "--rounds: 0 is not allowed: must be an integer >= 1"),
                     (["--out", "probe.csv"], "probe.csv is not allowed")],
    "pg_update": [(["--envs", "0"], "--envs: 0 is not allowed"), (["--members", "two"], "--members: 'two' is not allowed: must be an integer")],
    "plain_dqn": [(["0"], "episodes: 0 is not allowed"), (["300", "-5"], "learning_starts: -5 is not allowed: must be an integer >= 0")],
    "plain_pg": [(["0"], "episodes: 0 is not allowed"), (["ten"], "'ten' is not allowed: must be an integer")],
    "population": [(["--repeats", "0"], REPEATS_0), (["--contest", "ppo"], "invalid choice: 'ppo'"),
                   (["--episodes", "0"], "--episodes: 0 is not allowed")],
    "ppo_update": [(["--epochs", "0"], "--epochs: 0 is not allowed"), (["--env", "nowhere"], "invalid choice: 'nowhere'")],
    "presets": [(["--baseline", str(ROOT), "--repeats", "0"], REPEATS_0), (["--baseline", "/no/such/dir"], "no train.py there")],
    "profile_steps": [(["--group-episodes", "0"], "--group-episodes: 0 is not allowed"), (["--dqn-episodes", "-1"], "-1 is not allowed")],
    "reversal_policy": [(["--rounds", "0"], "--rounds: 0 is not allowed"), (["--length", "10", "-1"], "--length: -1 is not allowed"),
                        (["--out", "reversal.csv"], "reversal.csv is not allowed")],
    "startup": [(["--repeats", "0"], REPEATS_0), (["--out", "/no/such/dir/startup.json"], "must be a .json file in an existing directory")],
    "tables": [(["--markdown"], "unrecognized arguments: --markdown")],
    "throughput": [(["--sweep-repeats", "0"], "--sweep-repeats: 0 is not allowed"), (["--repeats", "-2"], "--repeats: -2 is not allowed")],
}


def test_every_benchmark_script_has_its_bad_arguments_checked():
    assert sorted(BAD_ARGUMENTS) == SCRIPTS


@pytest.mark.parametrize("script,argv,named", [(s, a, n) for s, cases in BAD_ARGUMENTS.items() for a, n in cases])
def test_a_benchmark_refuses_a_bad_argument_in_one_line_before_any_work(script, argv, named, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    module = importlib.import_module(script)
    entry = getattr(module, "main", module.parse_args)  # plain_pg and plain_dqn parse first in their __main__ block
    with pytest.raises(SystemExit) as refused:
        entry(argv)
    assert refused.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and named in err, err


@pytest.mark.parametrize("script", ["population.py", "jax_population.py", "startup.py"])
def test_repeats_0_is_refused_as_a_command(script):
    # The cases, as typed: these scripts import no torch, so this is quick.
    result = subprocess.run([sys.executable, str(BENCHMARKS / script), "--repeats", "0"], capture_output=True, text=True,
                            cwd=ROOT, timeout=60)
    assert (result.returncode, result.stdout, result.stderr) == (2, "", f"error: {REPEATS_0}\n")


# The performance tables (docs/performance.md, README.md) are made by benchmarks/tables.py from
# the committed JSON: the committed files must be what it makes.
@pytest.fixture
def tables(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    return importlib.import_module("tables")


def test_the_committed_tables_are_what_the_committed_json_gives(tables):
    for path in tables.FILES:
        text = path.read_text()
        assert tables.rewrite(text) == text, f"{path.name}'s tables differ from the JSON: run python benchmarks/tables.py"
    shown = [name for path in tables.FILES for name in tables.marked(path.read_text())]
    assert sorted(shown) == sorted(tables.TABLES)  # every table registered appears once


def test_no_table_names_a_commit(tables):
    for name in tables.TABLES:
        assert not re.search(r"commit [0-9a-f]{7}", tables.render(name)), name
    assert not re.search(r"\b[0-9a-f]{7,40}\b", tables.render("readme"))


def test_a_table_is_headed_by_its_command_and_date_and_says_when_its_json_is_missing(tables, tmp_path, monkeypatch):
    measured = json.loads((BENCHMARKS / "startup.json").read_text())["measured"]
    assert tables.render("startup").startswith(f"`{measured['command']}`, {measured['date']}:\n")
    monkeypatch.setattr(tables, "HERE", tmp_path)
    assert tables.render("startup") == "This table awaits its benchmark's run: `python benchmarks/startup.py --repeats 3`.\n"


def test_tables_check_names_a_stale_table_and_the_command_rewrites_it(tables, tmp_path, monkeypatch, capsys):
    doc = tmp_path / "performance.md"
    doc.write_text("Prose kept.\n\n<!-- table:startup -->\n| old | figures |\n<!-- /table:startup -->\nMore prose.\n")
    monkeypatch.setattr(tables, "FILES", (doc,))
    monkeypatch.setattr(tables, "ROOT", tmp_path)
    assert tables.main(["--check"]) == 1
    assert "performance.md (startup)" in capsys.readouterr().err
    assert tables.main([]) == 0 and tables.main(["--check"]) == 0
    text = doc.read_text()
    assert text.startswith("Prose kept.\n\n<!-- table:startup -->\n`python benchmarks/startup.py") and text.endswith(
        "<!-- /table:startup -->\nMore prose.\n") and "| old |" not in text


def test_kondo_update_benchmark_times_every_contender_and_refuses_bad_settings(tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import kondo_update

    out = tmp_path / "kondo.json"
    results = kondo_update.main(["--batch", "64", "--repeats", "1", "--updates", "1", "--fractions", "1", "0.1",
                                 "--out", str(out)])
    assert json.loads(out.read_text()) == results
    rows = results["cases"]["mlp"]["rows"]
    assert [row["contender"] for row in rows] == [
        "DG", "DG, plain torch", "Kondo 1", "Kondo 0.1", kondo_update.SCORING, "DG on 0.1 of the batch"]
    assert rows[0]["wall_ratio_to_dg"] == rows[0]["cpu_ratio_to_dg"] == 1.0
    assert all(row["wall_ms"] > 0 and row["cpu_ms"] > 0 for row in rows)
    assert rows[3]["keep_fraction"] == 0.1
    assert rows[3]["cpu_floor"] == pytest.approx(rows[4]["cpu_ratio_to_dg"] + rows[5]["cpu_ratio_to_dg"])
    assert rows[2]["cpu_floor"] == pytest.approx(rows[4]["cpu_ratio_to_dg"] + 1)
    assert "| Kondo 0.1 |" in capsys.readouterr().out
    # The study's token-reversal transformer the same way.
    assert set(results["cases"]) == {"mlp", "reversal"}
    for case in results["cases"].values():
        assert [row["contender"] for row in case["rows"]] == [row["contender"] for row in rows]
    for flag, value, message in [("--repeats", "0", "0 is not allowed: must be an integer >= 1"),
                                 ("--updates", "-2", "-2 is not allowed: must be an integer >= 1"),
                                 ("--batch", "0", "0 is not allowed: must be an integer >= 1"),
                                 ("--fractions", "0", "0 is not allowed: must be a number in (0, 1]")]:
        with pytest.raises(SystemExit):
            kondo_update.main([flag, value, "--out", str(tmp_path / "refused.json")])
        assert f"argument {flag}: {message}" in capsys.readouterr().err
    assert not (tmp_path / "refused.json").exists()
