"""The report: statistics on synthetic runs, figures, messages, and a real sweep end to end."""

import json
import subprocess
import sys

import numpy as np
import pytest

from torchrl_delight.study.report import bootstrap_ci, find_runs, report, rolling_mean
from torchrl_delight.study.report.stats import Cell, winner
from torchrl_delight.study.runlog import BASE_COLUMNS
from training import ROOT, metrics, summary, train_command, train_in_process

PNG = b"\x89PNG\r\n\x1a\n"


def fake_run(root, env, method, seed, final, eta=1.0, normalize=False, shaping="none", episodes=60, columns=None, **options):
    """A finished run's directory; ``columns`` adds metrics columns with constant values, ``options`` method settings."""
    family = "dqn" if "dqn" in method else "ppo" if method == "ppo" else "pg"
    gate = "none" if method.startswith(("reinforce", "dqn", "ppo")) else "sigmoid"
    run_dir = root / env / method / f"eta={eta}" / f"norm={normalize}" / f"seed={seed}"
    run_dir.mkdir(parents=True)
    column = "mean50_length" if env in ("cartpole", "acrobot", "mountaincar") else "mean50_return"
    rng = np.random.default_rng(seed)
    header = [*BASE_COLUMNS, *(columns or {}), "wall_seconds"]
    lines = [",".join(header)]
    for episode in range(1, episodes + 1):
        value = final * episode / episodes
        row = {k: str((columns or {}).get(k, 0.5)) for k in header}
        row.update(episode=str(episode), env_steps=str(200 * episode), mean50_return=str(value), mean50_length=str(value),
                   gate_mean=str(0.5 + 0.1 * rng.standard_normal()), entropy="0.6")
        lines.append(",".join(row[k] for k in header))
    (run_dir / "metrics.csv").write_text("\n".join(lines) + "\n")
    config = {"env": {"name": env, "reward_shaping": shaping},
              "method": {"name": method, "family": family, "gate": gate, "normalize_advantage": normalize, **options}}
    (run_dir / "summary.json").write_text(json.dumps({
        "env": env, "method": method, "eta": eta, "seed": seed, "episodes": episodes, "env_steps": 1,
        "wall_seconds": 1.0, "final_mean50_return": final if column == "mean50_return" else -1.0,
        "final_mean50_length": final if column == "mean50_length" else 1.0, "config": config,
    }))
    return run_dir


def synthetic_runs(root):
    for seed, (gated, vanilla) in enumerate([(400, 100), (410, 110), (420, 120), (430, 130), (440, 140)]):
        fake_run(root, "cartpole", "dpg", seed, gated)
        fake_run(root, "cartpole", "reinforce", seed, vanilla)
    for seed, (gated, vanilla) in enumerate([(90, 95), (100, 85), (110, 105)]):
        fake_run(root, "acrobot", "dpg", seed, gated)
        fake_run(root, "acrobot", "reinforce", seed, vanilla)
    for seed, (gated, vanilla) in enumerate([(150, 110), (160, 100), (170, 105)]):  # lower is better
        fake_run(root, "mountaincar", "delight_dqn", seed, gated, shaping="speed_height_goal")
        fake_run(root, "mountaincar", "dqn", seed, vanilla, shaping="speed_height_goal")
    return root


@pytest.fixture
def synthetic(tmp_path):
    return synthetic_runs(tmp_path / "runs")


@pytest.fixture(scope="module")
def synthetic_report(tmp_path_factory):
    """The report of the synthetic runs (read, not changed, by the tests that take it)."""
    root = tmp_path_factory.mktemp("synthetic")
    return report([synthetic_runs(root / "runs")], root / "out"), root / "out"


def test_bootstrap_ci_properties():
    assert bootstrap_ci([3.0]) == (3.0, 3.0, 3.0)
    assert bootstrap_ci([2.0, 2.0, 2.0]) == (2.0, 2.0, 2.0)
    values = np.random.default_rng(1).normal(10, 2, size=400)
    mean, low, high = bootstrap_ci(values)
    assert mean == pytest.approx(values.mean())
    half_width = 1.96 * values.std(ddof=1) / np.sqrt(len(values))
    assert low == pytest.approx(mean - half_width, abs=0.05) and high == pytest.approx(mean + half_width, abs=0.05)
    assert bootstrap_ci([1.0, 5.0])[1:] == (1.0, 5.0) or 1.0 <= bootstrap_ci([1.0, 5.0])[1] < bootstrap_ci([1.0, 5.0])[2] <= 5.0


def test_table_means_counts_and_winners(synthetic_report):
    result, out = synthetic_report
    rows = {row["task"]: row for row in result["rows"]}
    cartpole = rows["CartPole"]
    assert cartpole["gated"].mean == pytest.approx(420) and cartpole["gated"].n == 5
    assert cartpole["vanilla"].mean == pytest.approx(120) and cartpole["vanilla"].n == 5
    assert 400 <= cartpole["gated"].low < 420 < cartpole["gated"].high <= 440
    assert cartpole["winner"] == "DPG"
    assert rows["Acrobot"]["winner"] == "no separation" and rows["Acrobot"]["gated"].n == 3
    mountaincar = rows["MountainCar (DQN, speed_height_goal)"]
    assert mountaincar["winner"] == "Vanilla"  # shorter episodes are better
    assert winner(Cell(500.0, 500.0, 500.0, 1), Cell(20.0, 10.0, 30.0, 5), True, "pg") == "one seed"
    assert mountaincar["study"] == (102.3, 108.8)
    table = (out / "table.md").read_text()
    assert "| CartPole | Mean50 ep. length (higher is better) | 420.0 ±" in table and "(n=5)" in table
    assert "479 / 490" in table and "| DPG |" in table


def test_figures_are_written(synthetic_report):
    _, out = synthetic_report
    for name in ("curves_cartpole.png", "curves_acrobot.png", "curves_mountaincar.png", "gate_diagnostics.png"):
        data = (out / name).read_bytes()
        assert data.startswith(PNG) and len(data) > 5000, name


def test_eta_sweep_outputs(tmp_path):
    root = tmp_path / "eta"
    for normalize in (False, True):
        for seed in range(3):
            fake_run(root, "cartpole", "reinforce", seed, 200 + seed, normalize=normalize)
            for eta, final in ((0.1, 300), (1.0, 350), (10.0, 250)):
                fake_run(root, "cartpole", "dpg", seed, final + seed + (20 if normalize else 0), eta=eta, normalize=normalize)
    result = report([root], tmp_path / "out")
    entry = result["grid"][("cartpole", "none", True)]
    assert list(entry["etas"]) == [0.1, 1.0, 10.0]
    assert entry["etas"][1.0].mean == pytest.approx(371) and entry["etas"][1.0].n == 3
    assert entry["vanilla"].mean == pytest.approx(201)
    for name in ("eta_sweep.png", "gate_diagnostics_eta.png"):
        assert (tmp_path / "out" / name).read_bytes().startswith(PNG)
    table = (tmp_path / "out" / "eta_sweep.md").read_text()
    row = next(line for line in table.splitlines() if line.startswith("| cartpole | standardised | 10 | 271.0 ±"))
    cells = [cell.strip() for cell in row.strip("|").split("|")]
    versus, gate, spread, entropy = cells[4], float(cells[5]), float(cells[6]), float(cells[8])
    vanilla, vanilla_entropy = cells[9], float(cells[10])
    assert versus == "DPG" and abs(gate - 0.5) < 0.05 and spread == 0.5  # the fake runs' late diagnostics
    assert entropy == vanilla_entropy == 0.6 and vanilla.startswith("201.0 ±")


def test_delightful_dqn_at_several_etas_gets_its_eta_table_beside_dqn(tmp_path):
    root = tmp_path / "dqn"
    for seed in range(3):
        fake_run(root, "cartpole", "dqn", seed, 200 + seed)
        for eta, final in ((0.1, 300), (1.0, 190), (10.0, 201)):
            fake_run(root, "cartpole", "delight_dqn", seed, final + seed, eta=eta)
        fake_run(root, "acrobot", "delight_dqn", seed, 150 + seed)  # one eta only: no sweep there
    report([root], tmp_path / "out")
    rows = (tmp_path / "out" / "dqn_eta_sweep.md").read_text().splitlines()[2:]
    assert [row.split("|")[1:3] for row in rows] == [[" cartpole ", " 0.1 "], [" cartpole ", " 1 "], [" cartpole ", " 10 "]]
    verdicts = [row.split("|")[4].strip() for row in rows]
    assert verdicts == ["D-DQN", "Vanilla", "no separation"]
    assert all(row.split("|")[7].strip().startswith("201.0 ±") for row in rows)
    report([root / "acrobot"], tmp_path / "acrobot_only")
    assert not (tmp_path / "acrobot_only" / "dqn_eta_sweep.md").exists()


SHUFFLED = {"surprisal_pairing": "shuffled"}
MATCHED = {"entropy_bonus": "matched"}
RELATIVE = {"temperature": "relative"}


def test_control_and_relative_arms_get_their_own_tables(tmp_path):
    root = tmp_path / "eta"
    for seed in range(3):
        fake_run(root, "cartpole", "reinforce", seed, 200 + seed)
        for eta, final in ((0.1, 300), (10.0, 250)):
            fake_run(root, "cartpole", "dpg", seed, final + seed, eta=eta)
            fake_run(root, "cartpole", "dpg_shuffled", seed, final - 100 + seed, eta=eta, **SHUFFLED)
            fake_run(root, "cartpole", "reinforce_entropy", seed, final - 50 + seed, eta=eta, **MATCHED)
        for eta, final in ((0.3, 400), (3.0, 201)):
            fake_run(root, "cartpole", "dpg_relative", seed, final + seed, eta=eta, **RELATIVE)
    fake_run(root, "cartpole", "dpg", 0, 999, eta=1.0)  # the study's table reads its own method only
    result = report([root], tmp_path / "out")
    assert not result["warnings"]  # an arm's runs are not taken for another's at the same eta and seed
    entry = result["grid"][("cartpole", "none", False)]
    assert list(entry["etas"]) == [0.1, 1.0, 10.0] and entry["vanilla"].n == 3
    assert {v: list(cells) for v, cells in entry["variants"].items()} == {
        "entropy_matched": [0.1, 10.0], "relative": [0.3, 3.0], "shuffled": [0.1, 10.0]}
    assert entry["variants"]["shuffled"][0.1].mean == pytest.approx(201)
    assert [(row["gated"].n, row["vanilla"].n) for row in result["rows"]] == [(1, 3)]
    controls = (tmp_path / "out" / "eta_controls.md").read_text().splitlines()
    row = next(line for line in controls if line.startswith("| cartpole | raw | 0.1 |"))
    cells = [cell.strip() for cell in row.strip("|").split("|")]
    assert cells[3].startswith("301.0 ±") and cells[6].startswith("201.0 ±") and cells[8].startswith("251.0 ±")
    assert cells[-2].startswith("201.0 ±")
    relative = (tmp_path / "out" / "relative_temperature.md").read_text()
    assert "| cartpole | raw | 0.3 | 401.0 ±" in relative
    assert "| 0.3 | 1 | 1 | 0 | 0 |" in relative and "| 3 | 1 | 0 | 0 | 1 |" in relative  # 201..203 against 200..202
    for name in ("eta_sweep.png", "gate_spread.png", "relative_temperature.png"):
        data = (tmp_path / "out" / name).read_bytes()
        assert data.startswith(PNG) and len(data) > 5000, name


def test_rolling_mean_skips_episodes_without_an_update():
    values = np.array([np.nan, 1.0, np.nan, 3.0, 5.0])
    np.testing.assert_allclose(rolling_mean(values, 2), [np.nan, 1.0, 1.0, 3.0, 4.0])


def test_incomplete_and_unreadable_runs_are_named_and_the_rest_reported(synthetic, tmp_path, capsys):
    broken = fake_run(synthetic, "cartpole", "dpg", 9, 999)
    (broken / "summary.json").write_text("{not json")
    partial = fake_run(synthetic, "cartpole", "dpg", 8, 999)
    (partial / "summary.json").unlink()
    runs, warnings = find_runs([synthetic])
    assert len(runs) == 22
    assert any(str(broken) in w for w in warnings) and any(str(partial) in w for w in warnings)
    report([synthetic], tmp_path / "out")
    assert str(partial) in capsys.readouterr().err


def test_no_runs_is_a_clear_error(tmp_path):
    result = subprocess.run([sys.executable, "-m", "torchrl_delight.study.report", str(tmp_path), "--out", str(tmp_path / "o")],
                            capture_output=True, text=True, cwd=ROOT)
    assert result.returncode != 0
    assert result.stderr.strip() == f"error: no finished runs under {tmp_path} (looked for run directories with a complete summary.json)"
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_tiny_preset_sweep_then_report(tmp_path):
    sweep = tmp_path / "sweep"
    result = train_command("-m", "+experiment=study", "+cell=cartpole-dpg,cartpole-reinforce", "seed=0,1", "episodes=8",
                           f"hydra.sweep.dir={sweep}", check=False)
    assert result.returncode == 0, result.stderr[-2000:]
    assert len(list(sweep.rglob("summary.json"))) == 4
    out = subprocess.run([sys.executable, "-m", "torchrl_delight.study.report", str(sweep), "--out", str(tmp_path / "out")],
                         capture_output=True, text=True, cwd=ROOT, check=True)
    assert "table.md" in out.stdout
    table = (tmp_path / "out" / "table.md").read_text()
    assert "| CartPole |" in table and table.count("(n=2)") == 2
    assert (tmp_path / "out" / "curves_cartpole.png").read_bytes().startswith(PNG)


def test_interrupted_sweep_completes_on_rerun_without_redoing_finished_runs(tmp_path, capsys):
    # The rerun of `train.py -m seed=0,1,2 episodes=20 checkpoint_every=10 resume=auto`: its three jobs, in
    # the directories the sweep names them (resume and checkpoint_every are not part of the name).
    sweep = tmp_path / "sweep"
    finished = train_in_process(sweep / "episodes=20,seed=0", "seed=0", "episodes=20")
    finished_bytes = (sweep / "episodes=20,seed=0" / "metrics.csv").read_bytes()
    # seed=1 was interrupted right after its checkpoint at episode 10
    interrupted = sweep / "episodes=20,seed=1"
    train_in_process(interrupted, "seed=1", "episodes=10", "checkpoint_every=10")
    (interrupted / "summary.json").unlink()
    capsys.readouterr()
    for seed in (0, 1, 2):
        train_in_process(sweep / f"episodes=20,seed={seed}", f"seed={seed}", "episodes=20", "checkpoint_every=10", "resume=auto")
    assert capsys.readouterr().out.count("already finished") == 1
    assert (sweep / "episodes=20,seed=0" / "metrics.csv").read_bytes() == finished_bytes
    assert summary(sweep / "episodes=20,seed=0")["wall_seconds"] == finished["wall_seconds"]
    assert [int(r["episode"]) for r in metrics(interrupted)] == list(range(1, 21))
    reference = tmp_path / "reference"
    train_in_process(reference, "seed=1", "episodes=20")
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_seconds"} for r in rows]  # noqa: E731
    assert strip(metrics(interrupted)) == strip(metrics(reference))
    assert summary(sweep / "episodes=20,seed=2")["episodes"] == 20


@pytest.mark.slow
def test_submitit_local_launcher_runs_a_sweep(tmp_path):
    result = train_command("-m", "seed=0,1", "episodes=5", "hydra/launcher=submitit_local",
                           f"hydra.sweep.dir={tmp_path}", "hydra.launcher.timeout_min=5")
    assert result.returncode == 0, result.stderr[-2000:]
    assert {summary(p.parent)["seed"] for p in tmp_path.rglob("summary.json")} == {0, 1}


def test_the_same_run_found_twice_counts_once(synthetic, tmp_path):
    copy = tmp_path / "copy"
    fake_run(copy, "cartpole", "dpg", 0, 400)
    runs, warnings = find_runs([synthetic, copy])
    assert sum(r.env == "cartpole" and r.gated for r in runs) == 5
    assert any("same setting and seed" in w for w in warnings)


def test_the_continuous_study_gets_three_arms_curves_and_surprisal_figures(tmp_path):
    root = tmp_path / "continuous"
    for seed in range(3):
        for method, final in (("dpg", -900), ("reinforce", -400), ("ppo", -200)):
            columns = {} if method == "ppo" else {"surprisal_negative_fraction": 0.1, "surprisal_clipped_fraction": 0.01}
            fake_run(root, "pendulum", method, seed, final + 10 * seed, normalize=True, columns=columns)
    result = report([root], tmp_path / "out")
    table = (tmp_path / "out" / "continuous.md").read_text()
    row = next(line for line in table.splitlines() if line.startswith("| pendulum |"))
    cells = [cell.strip() for cell in row.strip("|").split("|")]
    assert cells[1].startswith("-890.0 ±") and cells[3].startswith("-190.0 ±")
    assert cells[4:7] == ["REINFORCE", "PPO", "PPO"]
    assert not any(row["task"].startswith("Pendulum") for row in result["rows"])  # not a Table 3 row
    for name in ("continuous_curves.png", "continuous_surprisal.png"):
        data = (tmp_path / "out" / name).read_bytes()
        assert data.startswith(PNG) and len(data) > 5000, name


def test_runs_with_a_summary_alone_count_in_the_tables_and_stay_out_of_the_figures(synthetic, tmp_path, capsys):
    for run_dir in sorted(synthetic.rglob("summary.json"))[:4]:  # a clean checkout holds summaries only
        (run_dir.parent / "metrics.csv").unlink()
    result = report([synthetic], tmp_path / "out")
    assert len(result["runs"]) == 22 and sum(not run.rows for run in result["runs"]) == 4
    assert "note: 4 of 22 runs have no metrics.csv" in capsys.readouterr().err
    assert (tmp_path / "out" / "curves_cartpole.png").read_bytes().startswith(PNG)
