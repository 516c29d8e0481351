"""The PPO-loop report (ppo_loop.md and its figures) from summaries alone, and the compact curve and
late diagnostics every run's summary.json carries (RunBook.finish), after a resume too."""

import json
import math

import numpy as np
import pytest
from training import metrics, summary, train_in_process

from torchrl_delight.study.report import report
from torchrl_delight.study.report.ppo_loop import Arm, verdict
from torchrl_delight.study.report.stats import Cell, bootstrap_ci
from torchrl_delight.study.runlog import CURVE_POINTS, compact_record, summary_text, write_summary

PNG = b"\x89PNG\r\n\x1a\n"
SEEDS = range(5)
# (method, eta, epochs) -> final mean50 return at seed s: base + 10 s (PPO's epochs are 10 here).
ARMS = {
    ("ppo", 1.0, 10): 500.0,
    ("ppo_dg", 1.0, 10): 300.0,   # below PPO: its interval [320, 340] vs PPO's [520, 540]
    ("ppo_dg", 0.01, 10): 505.0,  # overlaps PPO's: a tie
    ("ppo_pg", 1.0, 10): 100.0,
    ("ppo_dg", 1.0, 1): 800.0,
    ("ppo_dg", 0.01, 1): 790.0,
    ("ppo_pg", 1.0, 1): 795.0,
}


def fake_loop_run(root, env, method, eta, epochs, seed, final, episodes=120, length=100, diagnostics=True):
    """A finished PPO-loop run with metrics rows and the summary RunBook.finish writes for them:
    mean50 return rising linearly to ``final``, gate_mean 0.5 (DG only), staleness growing with epochs."""
    run_dir = root / env / method / f"epochs={epochs}" / f"eta={eta}" / f"seed={seed}"
    run_dir.mkdir(parents=True)
    gated = method == "ppo_dg"
    rows = []
    for episode in range(1, episodes + 1):
        row = {"episode": episode, "env_steps": episode * length, "return": final, "length": length,
               "mean50_return": final * episode / episodes, "mean50_length": length,
               "gate_mean": 0.5 if gated else math.nan, "gate_std": 0.2 if gated else math.nan,
               "entropy": 1.0, "loss_critic": 0.1, "loss_actor" if method != "ppo" else "loss_objective": -0.1}
        if diagnostics:
            row.update(staleness_mean=0.01 * epochs, staleness_max=0.1 * epochs)
        rows.append({key: str(value) for key, value in row.items()})
    config = {"env": {"name": env, "reward_shaping": "none"},
              "method": {"name": method, "family": "ppo" if method == "ppo" else "ppo_pg",
                         "gate": "sigmoid" if gated else "none", "normalize_advantage": True, "epochs": epochs}}
    write_summary(run_dir, {
        "env": env, "env_id": env, "method": method, "eta": eta, "seed": seed, "episodes": episodes,
        "env_steps": episodes * length, "wall_seconds": 1.0, "final_mean50_return": final,
        "final_mean50_length": float(length), "config": config, **compact_record(rows),
    })
    return run_dir


@pytest.fixture
def loop_sweep(tmp_path):
    root = tmp_path / "ppo_loop"
    for env in ("pendulum", "halfcheetah"):
        shift = 0.0 if env == "pendulum" else 1000.0  # halfcheetah: every arm +1000, same verdicts
        for (method, eta, epochs), base in ARMS.items():
            for seed in SEEDS:
                fake_loop_run(root, env, method, eta, epochs, seed, base + shift + 10 * seed)
    return root


def _table(text, first_cell):
    """The rows of the markdown table whose header starts with ``first_cell`` (header included), as cells."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(f"| {first_cell} |"))
    rows = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        if not line.startswith("|---"):
            rows.append([cell.strip() for cell in line.strip("|").split("|")])
    return rows


def test_the_table_has_each_arm_its_ci_verdicts_margins_and_counts(loop_sweep, tmp_path):
    result = report([loop_sweep], tmp_path / "out")
    text = (tmp_path / "out" / "ppo_loop.md").read_text()
    assert not (tmp_path / "out" / "continuous.md").exists()  # the loop's PPO runs are not the continuous study's
    header, *rows = _table(text, "Task")
    assert header == ["Task", "env steps", "PPO", "DG η=1", "DG η=0.01", "vanilla",
                      "DG η=1, 1 epoch", "DG η=0.01, 1 epoch", "vanilla, 1 epoch"]
    pendulum = dict(zip(header, next(row for row in rows if row[0] == "pendulum")))
    assert pendulum["env steps"] == "12,000"
    mean, low, high = bootstrap_ci([500.0 + 10 * s for s in SEEDS])
    assert pendulum["PPO"] == Cell(mean, low, high, 5).text() and pendulum["PPO"].startswith("520.0 ±")
    assert pendulum["DG η=0.01, 1 epoch"].startswith("810.0 ±") and pendulum["vanilla"].endswith("(n=5)")

    header, *rows = _table(text.split("Verdicts")[1], "Task")
    assert header == ["Task", "DG η=1 vs PPO", "Δ", "DG η=0.01 vs PPO", "Δ", "DG η=1 vs vanilla", "Δ",
                      "DG η=0.01 vs vanilla", "Δ", "DG η=1, 1 epoch vs vanilla, 1 epoch", "Δ",
                      "DG η=0.01, 1 epoch vs vanilla, 1 epoch", "Δ"]
    for row in rows:  # both tasks: the same verdicts and margins
        assert row[1:] == ["PPO", "-200.0", "tie", "+5.0", "DG", "+200.0", "DG", "+405.0", "tie", "+5.0", "tie", "-5.0"]
    assert "- **DG η=1 vs PPO**: DG beats PPO on 0 of 2 tasks, ties on 0, loses on 2." in text
    assert "- **DG η=0.01 vs PPO**: DG beats PPO on 0 of 2 tasks, ties on 2, loses on 0." in text
    assert "- **DG η=1 vs vanilla**: DG beats vanilla on 2 of 2 tasks, ties on 0, loses on 0." in text

    header, *rows = _table(text.split("Late diagnostics")[1], "Task")
    diagnostics = {(row[0], row[1]): dict(zip(header, row)) for row in rows}
    assert diagnostics[("pendulum", "DG η=1")]["gate_mean"] == "0.5"
    assert diagnostics[("pendulum", "PPO")]["gate_mean"] == "–"  # PPO logs no gate
    assert diagnostics[("pendulum", "PPO")]["staleness_mean"] == "0.1"
    assert diagnostics[("halfcheetah", "vanilla, 1 epoch")]["staleness_max"] == "0.1"
    for name in ("ppo_loop_curves.png", "ppo_loop_staleness.png"):
        data = (tmp_path / "out" / name).read_bytes()
        assert data.startswith(PNG) and len(data) > 10_000, name
    assert tmp_path / "out" / "ppo_loop.md" in result["written"]


def test_the_report_reads_summaries_alone_and_keeps_epochs_apart(loop_sweep, tmp_path):
    assert not list(loop_sweep.rglob("metrics.csv"))  # the fixture writes summaries only, as a clean checkout holds
    result = report([loop_sweep], tmp_path / "out")
    assert len(result["runs"]) == 2 * len(ARMS) * 5 and not result["warnings"]  # epochs=1 and 10: not duplicates


def test_a_task_with_only_its_one_epoch_arms_finished_keeps_them_apart_from_ppos_epochs(tmp_path):
    root = tmp_path / "loop"
    for (method, eta, epochs), base in ARMS.items():
        if epochs == 1:
            for seed in SEEDS:
                fake_loop_run(root, "cheetah", method, eta, epochs, seed, base + 10 * seed)
    report([root], tmp_path / "out")
    header = (tmp_path / "out" / "ppo_loop.md").read_text().splitlines()
    columns = next(line for line in header if line.startswith("| Task | env steps"))
    assert "DG η=1, 1 epoch" in columns and "| DG η=1 |" not in columns


def test_the_continuous_studys_ppo_runs_stay_out(loop_sweep, tmp_path):
    other = tmp_path / "continuous"
    for seed in SEEDS:  # the continuous study's PPO on pendulum, far below the loop's
        fake_loop_run(other, "pendulum", "ppo", 1.0, 10, seed, -5000.0)
    report([loop_sweep, other], tmp_path / "out")
    text = (tmp_path / "out" / "ppo_loop.md").read_text()
    row = next(line for line in text.splitlines() if line.startswith("| pendulum |"))
    assert "520.0 ±" in row and "-5000" not in row
    assert "-5000.0 ±" in (tmp_path / "out" / "continuous.md").read_text()


def test_verdict_rule():
    a, b = Cell(10, 9, 11, 5), Cell(5, 4, 6, 5)
    assert verdict(a, b) == "DG" and verdict(b, a) == "other"
    assert verdict(a, Cell(8, 7, 9.5, 5)) == "tie"
    assert verdict(a, None) == "n/a"
    assert verdict(a, Cell(1, 1, 1, 1)) == "one seed"  # a single run's interval is a point: no verdict
    assert Arm("ppo_dg", 0.01, 1).label == "DG η=0.01, 1 epoch" and Arm("ppo", None, "ppo").label == "PPO"


def test_no_loop_runs_no_loop_outputs(tmp_path):
    root = tmp_path / "continuous"
    for seed in SEEDS:
        fake_loop_run(root, "pendulum", "ppo", 1.0, 10, seed, -200.0)
    report([root], tmp_path / "out")
    assert not (tmp_path / "out" / "ppo_loop.md").exists() and not (tmp_path / "out" / "ppo_loop_curves.png").exists()


def test_compact_record_points_late_means_and_size():
    rows = [{"episode": str(i), "env_steps": str(37 * i), "mean50_return": str(float(i)), "gate_mean": str(i % 2),
             "staleness_mean": "nan" if i < 10 else "0.5", "loss_actor": "-1.0", "return": "3"} for i in range(1, 301)]
    record = compact_record(rows)
    steps, values = record["curve"]["env_steps"], record["curve"]["mean50_return"]
    assert len(steps) == len(values) == CURVE_POINTS and steps[-1] == 37 * 300 and values[-1] == 300.0
    assert steps == sorted(steps) and values[0] == 3.0  # 111 steps: the 3rd episode had ended
    assert record["late"] == {"gate_mean": 0.5, "staleness_mean": 0.5, "loss_actor": -1.0}  # return is no diagnostic
    assert set(record["curve_diagnostics"]) == {"gate_mean", "staleness_mean"}  # at the curve's env_steps
    assert record["curve_diagnostics"]["staleness_mean"][-1] == 0.5 and record["curve_diagnostics"]["gate_mean"][-1] == 0.5
    assert compact_record(rows[:1])["curve"]["mean50_return"][-1] == 1.0 and compact_record([]) == {}
    text = summary_text({"final_mean50_return": 1.0, **record})
    assert json.loads(text) == {"final_mean50_return": 1.0, **record} and len(text) < 4000


def _check_record(run_dir):
    result, rows = summary(run_dir), metrics(run_dir)
    curve = result["curve"]
    assert len(curve["env_steps"]) == CURVE_POINTS and curve["env_steps"][-1] == result["env_steps"] == int(rows[-1]["env_steps"])
    assert math.isclose(curve["mean50_return"][-1], result["final_mean50_return"], rel_tol=1e-3)
    late = result["late"]
    assert {"gate_mean", "gate_std", "gate_kept_fraction", "entropy", "staleness_mean", "staleness_max",
            "loss_actor", "loss_critic"} <= set(late)
    tail = np.array([float(r["staleness_mean"]) for r in rows[-50:]])
    assert math.isclose(late["staleness_mean"], np.nanmean(tail), rel_tol=1e-5)
    assert {"gate_mean", "staleness_mean", "staleness_max"} <= set(result["curve_diagnostics"])
    assert (run_dir / "summary.json").stat().st_size < 8000
    return result


def test_a_real_run_records_its_curve_and_late_diagnostics_after_a_resume_too(tmp_path):
    args = ["env=cartpole", "method=ppo_dg", "method.rollout_steps=256", "method.minibatch_size=128",
            "method.epochs=2", "method.anneal_lr=false", "checkpoint_every=1"]  # no annealing: the cut budget changes nothing
    train_in_process(tmp_path / "full", *args, "env_steps=2048")
    full = _check_record(tmp_path / "full")
    train_in_process(tmp_path / "cut", *args, "env_steps=1024")
    before = metrics(tmp_path / "cut")
    train_in_process(tmp_path / "cut", *args, "env_steps=2048", "resume=true")
    assert metrics(tmp_path / "cut")[: len(before)] == before  # resumed (its first rows' wall times kept), not redone
    resumed = _check_record(tmp_path / "cut")
    for key in ("curve", "late", "curve_diagnostics"):  # the episodes before the resume count
        assert resumed[key] == full[key], key


def test_a_single_seed_gets_no_verdict_and_is_counted_apart(tmp_path):
    root = tmp_path / "loop"
    for (method, eta, epochs), final in ARMS.items():
        fake_loop_run(root, "pendulum", method, eta, epochs, 0, final)  # one seed each: intervals are points
    report([root], tmp_path / "out")
    text = (tmp_path / "out" / "ppo_loop.md").read_text()
    header, *rows = _table(text.split("Verdicts")[1], "Task")
    assert rows[0][1] == "one seed" and rows[0][2] == "-200.0"  # the margin is still shown
    assert "- **DG η=1 vs PPO**: DG beats PPO on 0 of 0 tasks, ties on 0, loses on 0 (1 with one seed of an arm)." in text
