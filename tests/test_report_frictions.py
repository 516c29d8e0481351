"""The frictions report (frictions.md and its figures) from small synthetic run directories, the
summary's final greedy error, and the frictions preset's sweep (checked on the command line, not trained)."""

import math

import pytest
from omegaconf import OmegaConf
from training import CONFIG_DIR, compose_config

from torchrl_delight.study.cli import check, check_command_line
from torchrl_delight.study.report import report
from torchrl_delight.study.report.frictions import Setting, Task, _panels, best, frictions_grid, setting_of, sizes_grid, sizes_markdown, task_of, verdict
from torchrl_delight.study.report.runs import find_runs
from torchrl_delight.study.report.stats import Cell
from torchrl_delight.study.runlog import compact_record, write_summary

PNG = b"\x89PNG\r\n\x1a\n"
SEEDS = range(5)
ACTORS = {"backend": "inline", "n": 1, "lag": 0, "lag_mode": "fixed", "buggy": 0.0, "reward_noise": 0.0,
          "discovery": 0.0, "bits": None, "asynchronous": False, "ray_address": None}
ARMS = [("async_dg", 1.0), ("async_dg", 0.01), ("async_pg", 1.0), ("async_is", 1.0), ("async_is_uncapped", 1.0),
        ("async_ppo", 1.0), ("async_vtrace", 1.0), ("async_supervised", 1.0)]


def fake_run(root, setting, method, eta, seed, error, env="digits", actors=None, env_extra=None, updates=300, ret=None,
             columns=None):
    """A finished actor-learner run: metrics rows evaluated every 100 updates (NaN between), the last
    evaluation ``error``, ``columns`` (name -> value at an update) beside, and the summary RunBook.finish writes for them."""
    run_dir = root / setting / method / f"eta={eta}" / f"seed={seed}"
    run_dir.mkdir(parents=True)
    rows = []
    for update in range(1, updates + 1):
        evaluated = update % 100 == 0
        rows.append({key: str(value) for key, value in {
            "episode": update, "env_steps": 100 * update, "return": 1 - error, "length": 100,
            "mean50_return": ret if ret is not None else 1 - error, "mean50_length": 100,
            "greedy_error": (error if update == updates else 0.9) if evaluated else math.nan,
            "version_lag_mean": (actors or {}).get("lag", 0), "version_lag_max": (actors or {}).get("lag", 0),
            "staleness_mean": 0.01, "staleness_max": 0.5, "importance_ratio_mean": 1.0, "importance_ratio_max": 3.0,
            "gate_mean": 0.5 if method == "async_dg" else math.nan, "loss_actor": -0.1, "loss_critic": 0.1,
            **{name: at(update) for name, at in (columns or {}).items()},
        }.items()})
    config = {"env": {"name": env, "reward_shaping": "none", **(env_extra or {})},
              "method": {"name": method, "family": "actor_learner", "gate": "none" if method == "async_pg" else "sigmoid"},
              "actors": {**ACTORS, **(actors or {})}}
    write_summary(run_dir, {
        "env": env, "env_id": env, "method": method, "eta": eta, "seed": seed, "episodes": updates,
        "env_steps": 100 * updates, "wall_seconds": updates / 200, "final_mean50_return": ret if ret is not None else 1 - error,
        "final_mean50_length": 100.0, "config": config, **compact_record(rows),
    })


# Digits: (method, eta) -> error at lag 1000 (fixed) for seed s: base + 0.002 s.
LAG1000 = {("async_dg", 1.0): 0.02, ("async_dg", 0.01): 0.03, ("async_pg", 1.0): 0.9, ("async_is", 1.0): 0.08,
           ("async_is_uncapped", 1.0): 0.5, ("async_ppo", 1.0): 0.021, ("async_vtrace", 1.0): 0.1,
           ("async_supervised", 1.0): 0.01}


@pytest.fixture
def sweep(tmp_path):
    root = tmp_path / "frictions"
    for method, eta in ARMS:
        for seed in SEEDS:
            fake_run(root, "digits-none", method, eta, seed, 0.04 + 0.002 * seed)
            fake_run(root, "digits-lag1000", method, eta, seed, LAG1000[(method, eta)] + 0.002 * seed, actors={"lag": 1000})
            fake_run(root, "digits-uniform100", method, eta, seed, 0.05, actors={"lag": 100, "lag_mode": "uniform"})
            fake_run(root, "digits-buggy0.1", method, eta, seed, 0.06, actors={"buggy": 0.1})
    for method, eta in ARMS[:6]:  # no critic on token reversal: no V-trace; no supervised floor there
        for seed in SEEDS[:2]:
            fake_run(root, "reverse-all", method, eta, seed, 0.5 - 0.4 * (method == "async_dg"), env="reverse",
                     env_extra={"length": 10, "vocab": 2},
                     actors={"lag": 10, "buggy": 0.1, "reward_noise": 0.1, "discovery": 0.01})
    landmines = {"lag": 10, "landmines": 0.1, "reward_noise": 0.1, "discovery": 0.01}
    for (setting, length, vocab), gap in zip([("reverse-all-landmines", 10, 2), ("reverse-all-landmines-H20M2", 20, 2),
                                              ("reverse-all-landmines-H10M4", 10, 4)], (0.1, 0.3, 0.5)):
        for method, eta in (ARMS[0], ARMS[2]):  # DG at eta = 1 and the twin, one seed each
            fake_run(root, setting, method, eta, 0, 0.6 - gap * (method == "async_dg"), env="reverse",
                     env_extra={"length": length, "vocab": vocab}, actors=landmines)
    for method, eta in ARMS[:3]:
        for seed in SEEDS[:3]:
            fake_run(root, "cartpole-lag10", method, eta, seed, 0.0, env="cartpole", actors={"lag": 10},
                     ret=100.0 + 300 * (method == "async_dg" and eta == 1.0))
    return root


def test_runs_are_grouped_by_task_setting_and_method_none_lost_as_duplicates(sweep):
    runs, warnings = find_runs([sweep])
    assert warnings == [] and len(runs) == 8 * 5 * 4 + 6 * 2 + 3 * 2 + 3 * 3  # same seed, other method or friction: not duplicates
    grid = frictions_grid(runs)
    assert list(map(str, grid)) == ["cartpole", "digits", "reverse H=10 M=2", "reverse H=10 M=4", "reverse H=20 M=2"]
    assert list(grid[Task("digits")]) == [Setting("none", 0.0), Setting("lag, fixed", 1000.0), Setting("lag, uniform", 100.0),
                                    Setting("buggy", 0.1)]
    assert all(len(group) == 5 for by_method in grid[Task("digits")].values() for group in by_method.values())
    together, with_landmines = grid[Task("reverse", 10, 2)]
    assert together.axis == "together" and together.strength == "lag, fixed 10, buggy 0.1, reward noise 0.1, discovery 0.01"
    assert with_landmines.strength == "lag, fixed 10, landmines 0.1, reward noise 0.1, discovery 0.01"


def test_verdicts_separate_intervals_by_the_metrics_direction():
    low, high, wide = Cell(0.02, 0.01, 0.03, 5), Cell(0.08, 0.07, 0.09, 5), Cell(0.05, 0.0, 0.1, 5)
    assert verdict(low, high, lower_is_better=True) == "a" and verdict(high, low, lower_is_better=True) == "b"
    assert verdict(low, high, lower_is_better=False) == "b"  # a return: higher wins
    assert verdict(low, wide, True) == "tie" and verdict(low, None, True) == "n/a"
    single = Cell(0.5, 0.5, 0.5, 1)  # one seed: a point, which would "separate" from anything
    assert verdict(low, single, True) == "one seed" and verdict(single, high, False) == "one seed"
    dg, pg, ppo = ("async_dg", 1.0), ("async_pg", None), ("async_ppo", None)
    assert best({dg: low, pg: high, ppo: single}, lower_is_better=True) == "DG η=1 (tied: PPO-clip)"


def test_report_tables_verdicts_diagnostics_and_figures(sweep, tmp_path):
    out = tmp_path / "out"
    written = report([sweep], out)["written"]
    assert not (out / "table.md").exists()  # the actor-learner loop alone: no study table
    assert {path.name for path in written} == {"frictions.md", "frictions_digits.png", "frictions_reverse_H10_M2.png",
                                                "frictions_reverse_H10_M4.png", "frictions_reverse_H20_M2.png",
                                                "frictions_reverse_sizes.png", "frictions_cartpole.png"}
    assert all(path.read_bytes().startswith(PNG) for path in written if path.suffix == ".png")
    text = (out / "frictions.md").read_text()
    # Error in percent: DG eta=1 at lag 1000, errors 2.0..2.8% (mean 2.4), IS capped 8.4%.
    lag = next(line for line in text.splitlines() if line.startswith("| lag, fixed 1000 | 2.4% ±"))
    assert "| 8.4% ±" in lag and "| 1.4% ±" in lag  # IS capped; the supervised floor
    assert lag.endswith("| DG η=1 (tied: PPO-clip) |")  # PPO's 2.5% overlaps DG's interval; the floor left out of "best"
    verdicts = [line for line in text.splitlines() if line.startswith("| lag, fixed 1000 | DG")]
    # DG eta=1 against IS capped (separated, -6.0 points), IS uncapped, PPO (a tie), V-trace and the twin
    assert verdicts[0].startswith("| lag, fixed 1000 | DG | -6.0 | DG | -48.0 | tie | -0.1 | DG | -8.0 | DG | -88.0 |")
    assert "| no friction | tie | +0.0 |" in text
    # Token reversal: DG's error 10% against the others' 50%, two seeds each; control: a return, higher wins.
    assert "| together: lag, fixed 10, buggy 0.1, reward noise 0.1, discovery 0.01 | DG | -40.0 |" in text
    assert "| lag, fixed 10 | DG | +300.0 |" in text
    # Diagnostics: the late version lag, the staleness, and updates a second (300 updates in 1.5 s).
    assert "| lag, fixed 1000 | IS capped | 1e+03 | 1e+03 | 0.01 | 0.5 | 3 | – | 200 |" in text
    assert "| DG η=1 | 200 | 20 |" in text
    assert "The injected terms alone" not in text  # no run logged them
    # The setting trained at three (H, M), the tasks by the answer's bits (10, then 20, the shorter answer first):
    # one table, DG's error and the twin's per task; the whole-batch bug's setting ran at one size, so no table.
    assert text.count("## Token reversal by (H, M)") == 1
    sizes = text.split("## Token reversal by (H, M): exact-match reward: together: lag, fixed 10, landmines 0.1")[1]
    assert "| Method | H=10 M=2 | H=10 M=4 | H=20 M=2 |" in sizes
    assert "| DG η=1 | 50.0% ± 0.0 [50.0, 50.0] (n=1) | 10.0% ± 0.0 [10.0, 10.0] (n=1) | 30.0% ± 0.0 [30.0, 30.0] (n=1) |" in sizes
    assert "| PG (ungated) | 60.0% ±" in sizes and sizes.count("| 60.0% ±") == 3


def test_the_injected_terms_advantage_and_gate_are_tabled_early_and_late(tmp_path):
    root, landmines = tmp_path / "frictions", {"landmines": 0.1}
    size = {"length": 10, "vocab": 2}
    gated = {"advantage_mean_broken": lambda update: 0.5, "gate_mean_broken": lambda update: 0.9 if update <= 3 else 0.2,
             "push_toward_mean_broken": lambda update: 0.1, "push_away_mean_broken": lambda update: 0.3}
    for seed in SEEDS[:2]:
        fake_run(root, "reverse-landmines0.1", "async_dg", 1.0, seed, 0.1, env="reverse", env_extra=size, actors=landmines,
                 columns=gated)
        fake_run(root, "reverse-landmines0.1", "async_is", 1.0, seed, 0.5, env="reverse", env_extra=size, actors=landmines,
                 columns={"advantage_mean_broken": lambda update: -0.25})
        fake_run(root, "reverse-none", "async_dg", 1.0, seed, 0.1, env="reverse", env_extra=size)
    report([root], tmp_path / "out")
    text = (tmp_path / "out" / "frictions.md").read_text()
    # 300 updates: the first curve point is the mean of the first 3 (0.9), the late window the last 50 (0.2).
    injected = text.split("The injected terms alone")[1]
    assert "| landmines 0.1 | DG η=1 | broken | 0.5 | 0.5 | 0.9 | 0.2 | 0.1 | 0.1 | 0.3 | 0.3 |" in injected
    assert "| landmines 0.1 | IS capped | broken | -0.25 | -0.25 | – | – | – | – | – | – |" in injected  # no gate
    assert "discovered |" not in injected and "| no friction |" not in injected  # nothing of theirs injected


def test_the_summary_keeps_the_last_evaluation_and_the_version_lag(sweep):
    runs, _ = find_runs([sweep / "digits-lag1000" / "async_is"])
    assert sorted(run.record["final"]["greedy_error"] for run in runs) == pytest.approx([0.08, 0.082, 0.084, 0.086, 0.088])
    assert all(run.record["late"]["version_lag_mean"] == 1000 for run in runs)
    assert "final" not in compact_record([{"episode": "1", "env_steps": "1", "mean50_return": "0", "greedy_error": "nan"}])


@pytest.mark.parametrize("name,expected", [
    ("digits-none", Setting("none", 0.0)), ("digits-lag1000", Setting("lag, fixed", 1000.0)),
    ("digits-uniform10", Setting("lag, uniform", 10.0)), ("digits-buggy0.3", Setting("buggy", 0.3)),
    ("digits-noise0.05", Setting("reward noise", 0.05)), ("reverse-discovery0.01", Setting("discovery", 0.01)),
    ("cheetah-lag100", Setting("lag, fixed", 100.0)),
    ("reverse-all-landmines-prob1", Setting("together", "lag, fixed 10, landmines 0.1, reward noise 0.1, discovery 0.01", 1.0)),
    ("reverse-kappa1-none", Setting("none", 0.0)), ("reverse-kappa1-lag10", Setting("lag, fixed", 10.0)),
    ("reverse-kappa1-noise0.1", Setting("reward noise", 0.1)),
    ("reverse-kappa1-landmines0.1-prob1", Setting("landmines", 0.1, 1.0)),
    ("reverse-kappa1-discovery0.01-prob1", Setting("discovery", 0.01, 1.0)),
    ("reverse-kappa1-landmines0.1-prob1-exclude-baseline", Setting("landmines", 0.1, 1.0, "baseline")),
    ("reverse-kappa1-landmines0.1-prob1-exclude-loss", Setting("landmines", 0.1, 1.0, "loss")),
])
def test_each_friction_preset_sets_what_its_name_says(name, expected):
    cfg = compose_config(["+experiment=frictions", f"+friction={name}", "+arm=async_dg-eta1"])

    class Composed:  # what the report reads of a run
        config = cfg

    assert setting_of(Composed) == expected and cfg["setting"] == name


def test_a_shaped_reversal_reward_is_a_task_of_its_own_with_a_sizes_view_of_its_own():
    class Run:  # what the report reads of a run
        env = "reverse"

        def __init__(self, name):
            self.config = compose_config(["+experiment=frictions", f"+friction={name}", "+arm=async_ppo"])

    shaped, exact = task_of(Run("reverse-kappa1-all-landmines-prob1")), task_of(Run("reverse-all-landmines-prob1"))
    assert (str(shaped), str(exact)) == ("reverse H=10 M=2 kappa=1", "reverse H=10 M=2")
    harder = task_of(Run("reverse-kappa1-all-landmines-prob1-H20M2"))
    assert (str(harder), harder.bits) == ("reverse H=20 M=2 kappa=1", 20.0)
    setting = Setting("none", 0.0)
    assert sizes_grid({exact: {setting: {}}, shaped: {setting: {}}}) == {}  # one task a reward: nothing to compare by size
    sizes = sizes_grid({exact: {setting: {"e": 1}}, shaped: {setting: {"s": 1}}, harder: {setting: {"h": 1}}})
    assert sizes == {(1.0, setting): {shaped: {"s": 1}, harder: {"h": 1}}}  # the shaped reward's sizes, not the exact one's
    text = "\n".join(sizes_markdown(sizes_grid({shaped: {setting: {}}, harder: {setting: {}}})))
    assert "## Token reversal by (H, M): shaped reward kappa=1: no friction" in text and "| Method | H=10 M=2 | H=20 M=2 |" in text


def test_runs_on_another_reversal_reward_are_not_duplicates():
    from types import SimpleNamespace

    from torchrl_delight.study.report.runs import _actor_learner_identity

    def run(name):
        return SimpleNamespace(family="actor_learner", method="async_ppo",
                               config=compose_config(["+experiment=frictions", f"+friction={name}", "+arm=async_ppo"]))

    shaped, exact = run("reverse-kappa1-all-landmines-prob1"), run("reverse-all-landmines-prob1")
    assert _actor_learner_identity(shaped) != _actor_learner_identity(exact)
    assert _actor_learner_identity(exact) == _actor_learner_identity(run("reverse-all-landmines-prob1"))
    older = run("reverse-all-landmines-prob1")  # a summary written before actors.exclude_broken existed
    older.config = OmegaConf.to_container(older.config, resolve=True)
    del older.config["actors"]["exclude_broken"]
    assert _actor_learner_identity(older) == _actor_learner_identity(exact)
    told = run("reverse-kappa1-landmines0.1-prob1-exclude-loss")
    assert _actor_learner_identity(told) != _actor_learner_identity(run("reverse-kappa1-landmines0.1-prob1"))


def test_the_harder_reversal_settings_change_h_and_m_and_set_all_four_frictions():
    cfg = compose_config(["+experiment=frictions", "+friction=reverse-all-landmines-H10M4", "+arm=async_ppo"])
    assert (cfg["env"]["name"], cfg["env"]["length"], cfg["env"]["vocab"], cfg["method"]["name"]) == ("reverse", 10, 4, "async_ppo")
    assert {k: cfg["actors"][k] for k in ("lag", "buggy", "landmines", "reward_noise", "discovery")} == {
        "lag": 10, "buggy": 0.0, "landmines": 0.1, "reward_noise": 0.1, "discovery": 0.01}
    broken = compose_config(["+experiment=frictions", "+friction=reverse-all", "+arm=async_ppo"])
    assert (broken["actors"]["buggy"], broken["actors"]["landmines"]) == (0.1, 0.0)  # whole batches from a broken actor


def test_a_digits_slice_expands_to_its_arms_each_in_its_own_run_directory(tmp_path):
    checked = check(["-m", "+experiment=frictions", "+friction=digits-none,digits-lag1000", "seed=0", f"hydra.sweep.dir={tmp_path}"], CONFIG_DIR)
    assert checked.jobs == 2 * 8 and checked.actions == {"new": 2 * 8}


@pytest.mark.slow  # 90 configs checked (the control tasks' builders), about 10 s
def test_the_documented_slices_expand_to_one_new_run_directory_each(tmp_path):
    where = f"hydra.sweep.dir={tmp_path}"
    reverse = ("+friction=reverse-none,reverse-lag10,reverse-buggy0.1,reverse-landmines0.1,reverse-noise0.1,"
               "reverse-discovery0.01,reverse-all,reverse-all-landmines,reverse-all-landmines-H10M4,reverse-all-landmines-H20M2")
    arms = "+arm=async_dg-eta1,async_dg-eta0.01,async_pg,async_is,async_is_uncapped,async_ppo"
    assert check(["-m", "+experiment=frictions", "seed=0", arms, reverse, where], CONFIG_DIR).actions == {"new": 10 * 6}
    control = "+friction=cartpole-none,cartpole-lag10,cartpole-lag100,cheetah-none,cheetah-lag10,cheetah-lag100"
    assert check(["-m", "+experiment=frictions", "seed=0", f"{arms},async_vtrace", control, where], CONFIG_DIR).actions == {"new": 6 * 7}


def test_every_friction_setting_is_named_by_its_file_and_each_shaped_one_checks(tmp_path):
    files = sorted((CONFIG_DIR / "friction").glob("*.yaml"))
    for path in files:
        cfg = compose_config(["+experiment=frictions", f"+friction={path.stem}", "+arm=async_pg"])
        assert cfg["setting"] == path.stem, path.name  # the run directory's name: two files must not share one
    shaped = [path.stem for path in files if path.stem.startswith("reverse-kappa1-")]
    # none, all four (two recordings, three sizes), each friction alone, landmines with discoveries, and the landmines
    # alone with the learner told of them (out of the baseline, out of the loss)
    assert len(shaped) == 12
    checked = check(["-m", "+experiment=frictions", "seed=0", "+arm=async_dg-eta1", f"+friction={','.join(shaped)}",
                     f"hydra.sweep.dir={tmp_path}"], CONFIG_DIR)
    assert checked.actions == {"new": len(shaped)}


@pytest.mark.slow  # 1,040 configs checked, about 10-15 s
def test_the_frictions_preset_checks_every_run_it_would_train(tmp_path):
    # digits: 13 settings (none; lag 10, 100, 1000 fixed and uniform; buggy 0.01, 0.1, 0.3; noise 0.05, 0.1, 0.2)
    # x 8 arms x 10 seeds, each its own run directory
    assert check(["-m", "+experiment=frictions", f"hydra.sweep.dir={tmp_path}"], CONFIG_DIR).actions == {"new": 13 * 8 * 10}
    assert check_command_line(["-m", "+experiment=frictions", "+friction=digits-none", "seed=0"], CONFIG_DIR) == 8


def test_recording_injected_answers_sets_a_run_apart_but_is_not_a_friction():
    alone, recorded = Setting("landmines", 0.1), Setting("landmines", 0.1, 1.0)
    assert recorded.label == "landmines 0.1, injected prob 1" and alone.label == "landmines 0.1" and alone != recorded
    assert Setting("together", "lag, fixed 10, discovery 0.01", 1.0).label == "together: lag, fixed 10, discovery 0.01, injected prob 1"
    excluded = Setting("landmines", 0.1, 1.0, "both")
    assert excluded.label == "landmines 0.1, injected prob 1, broken out of the baseline and the loss" and excluded != recorded
    none, together = Setting("none", 0.0), Setting("together", "lag, fixed 10, discovery 0.01", 1.0)
    panels = _panels({none: {}, recorded: {}, alone: {}, Setting("landmines", 0.3): {}, together: {}, excluded: {}})
    # one panel per recording on the landmines axis (the same strength twice would share a point), each from no
    # friction; the diagnostic with the broken answers excluded on none
    assert panels == [
        ("landmines", "landmines", [none, alone, Setting("landmines", 0.3)]),
        ("landmines", "landmines, injected prob 1", [none, recorded]),
        ("together", "together", [none, together]),
    ]


def test_the_legend_names_a_method_drawn_on_a_later_panel_only():
    from torchrl_delight.study.report.figures import pyplot
    from torchrl_delight.study.report.frictions import _legend_of_every_method

    plt = pyplot()
    fig, axes = plt.subplots(1, 2)
    axes[0].plot([0, 1], [0, 1], label="DG η=1")
    axes[1].plot([0, 1], [1, 0], label="DG η=0.01")  # e.g. a cell of one friction only
    axes[1].plot([0, 1], [0, 1], label="DG η=1")
    _legend_of_every_method(axes)
    assert [text.get_text() for text in axes[0].get_legend().get_texts()] == ["DG η=1", "DG η=0.01"]
    plt.close(fig)
