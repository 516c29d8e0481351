"""The performance tables of docs/performance.md and README.md, from the benchmarks' committed JSON.

    python benchmarks/tables.py            # rewrite every generated table in both files
    python benchmarks/tables.py --check    # exit 1 (naming the tables) where a file differs
    python -m benchmarks.tables            # the same as the first

A generated table sits between two marker comments that this script rewrites, and nothing
else in the file is touched:

    <!-- table:population-pg -->
    ...
    <!-- /table:population-pg -->

Each table is headed by the command that measured it and its date, both read from the JSON
the benchmark wrote (``"measured"``, see ``benchmark_args.measured``, which also keeps the
commit there). A table whose JSON is missing says so, with the command that
writes it.

**Adding a table** for a new benchmark: have the benchmark write its JSON under
``benchmarks/`` with ``"measured": measured("<script>.py", argv)`` beside its figures, write
a builder here that turns that JSON into rows, register it with ``@table("<name>",
"<file>.json", "<the command>")``, and put the two markers ``<!-- table:<name> -->`` and
``<!-- /table:<name> -->`` where it goes in docs/performance.md; then run this script.
"""

from __future__ import annotations

import json
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

sys.path.insert(0, str(Path(__file__).resolve().parent))  # as a script or as python -m benchmarks.tables
from benchmark_args import Parser  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
FILES = (ROOT / "docs" / "performance.md", ROOT / "README.md")


class Missing(LookupError):
    """The JSON a table is built from is not there (or lacks the table's entry)."""


@dataclass
class Table:
    source: str | tuple[str, ...]     # the JSON file under benchmarks/ (several: a dict of them by name)
    command: str                      # the command that writes it (named where the file is missing)
    build: Callable[[dict], tuple[dict, list[str]]]  # the JSON -> (its "measured" record, the table's lines)


TABLES: dict[str, Table] = {}


def table(name: str, source: str | tuple[str, ...], command: str):
    """Register ``build`` as the builder of the table ``name``, made from ``benchmarks/<source>``."""

    def register(build):
        TABLES[name] = Table(source, command, build)
        return build

    return register


def entry(data: dict, key: str) -> dict:
    if key not in data:
        raise Missing(key)
    return data[key]


def heading(measured: dict) -> str:
    return f"`{measured['command']}`, {measured['date']}:"


def rows(header: list[str], body: list[list]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header), *("| " + " | ".join(map(str, r)) + " |" for r in body)]


def grouped(value: float, digits: int = 0) -> str:
    return f"{value:,.{digits}f}"


# --- throughput.py -----------------------------------------------------------------------------

def throughput_rows(data: dict) -> list[str]:
    body = []
    for contest in data["contests"]:
        unit = "episodes/s" if "multirun" in contest["contest"] else "steps/s"
        ratios = ", ".join(f"{r:.2f}" for r in contest["repeat_ratios"])
        body.append([contest["contest"], f"{grouped(contest['pipeline'])} {unit}", f"{grouped(contest['baseline'])} {unit}",
                     f"{contest['ratio']:.2f}", ratios, f">= {contest['target']:g}"])
    return rows(["contest", "train.py", "baseline", "ratio", "per-round ratios", "target"], body)


@table("throughput", "results.json", "python benchmarks/throughput.py --repeats 3 --sweep-repeats 1 --population-contests")
def throughput_table(data: dict):
    return entry(data, "measured"), throughput_rows(data)


@table("throughput-process-dqn", "results_process_dqn.json",
       "python benchmarks/throughput.py --contests process_dqn --repeats 4 --out benchmarks/results_process_dqn.json")
def throughput_process_dqn_table(data: dict):
    return entry(data, "measured"), throughput_rows(data)


# --- population.py -----------------------------------------------------------------------------

def population_table(contest: str):
    def build(data: dict):
        result = entry(data, contest)
        body = [[row["contest"], f"{row['seconds']:.1f} s", "" if row["speedup"] == 1 else f"**{row['speedup']:.2f}**",
                 grouped(row["busiest_calls"]) + ("" if row["call_ratio"] == 1 else f" ({row['call_ratio']:.2f})")]
                for row in result["rows"]]
        rounds = len(next(iter(result["samples"].values())))
        lines = [f"{result['title']}, {result['episodes']} episodes, 2 joblib workers, {rounds} round(s):", "",
                 *rows(["contender", "whole command", "speedup", "env-step calls, busiest process (ratio)"], body)]
        return result["measured"], lines

    return build


table("population-pg", "population.json", "python benchmarks/population.py --contest pg --repeats 1")(population_table("pg"))
table("population-dqn", "population.json", "python benchmarks/population.py --contest dqn --repeats 1")(population_table("dqn"))


# --- presets.py --------------------------------------------------------------------------------

@table("presets", "presets.json", "python benchmarks/presets.py --baseline <a checkout of 2fef5a3>")
def presets_table(data: dict):
    if not data:
        raise Missing("presets")
    measured = next(iter(data.values()))["measured"]
    body = [[f"`{name}`", f"`{' '.join(result['overrides'])}` ({result['samples']['ours'][0]['runs']} runs)", f"{result['ours_seconds']:.1f} s",
             f"{result['baseline_seconds']:.1f} s", f"**{result['ratio']:.2f}**" if result["ratio"] < 0.7 else f"{result['ratio']:.2f}"]
            for name, result in data.items()]
    return measured, rows(["preset", "slice", "ours", "baseline", "ours / baseline"], body)


# --- jax_population.py -------------------------------------------------------------------------

@table("jax-population", "jax_population.json", "python benchmarks/jax_population.py --repeats 2")
def jax_population_table(data: dict):
    body = []
    for contest in ("pg", "dqn"):
        result = entry(data, contest)
        for i, row in enumerate(result["rows"]):
            ours = row["side"] != "jax"
            body.append([f"{result['title']}, {result['episodes']} episodes" if i == 0 else "the same",
                         f"`{row['side']}`" if ours else "JAX peer", f"{row['seconds']:.1f} s",
                         f"{row['whole_vs_jax']:.2f}" if ours else "", grouped(row["steady"]),
                         f"{row['steady_vs_jax']:.2f}" if ours else "", f"{row['final_mean50']:.1f}"])
    measured = data["pg"]["measured"]
    return measured, rows(["sweep (2 processes)", "contender", "whole command", "ours / JAX, whole", "steady env steps/s",
                           "ours / JAX, steady", "mean final mean50"], body)


# --- cartpole_slots.py, collection.py, startup.py -----------------------------------------------

@table("cartpole-slots", "cartpole_slots.json", "python benchmarks/cartpole_slots.py")
def cartpole_slots_table(data: dict):
    acrobot = {row["environments"]: row for row in data["acrobot"]}
    body = [[row["environments"], f"{row['compiled']:.1f}", f"{row['gymnasium']:.1f}", f"{row['vector_env']:.1f}",
             f"{acrobot[row['environments']]['compiled']:.1f}", f"{acrobot[row['environments']]['gymnasium']:.1f}"]
            for row in data["cartpole"]]
    return entry(data, "measured"), rows(["environments K", "CartPole, compiled", "CartPole, one Gymnasium env each",
                                          "CartPole, Gymnasium's `CartPoleVectorEnv`", "Acrobot, compiled",
                                          "Acrobot, one Gymnasium env each"], body)


@table("collection", "collection.json", "python benchmarks/collection.py")
def collection_table(data: dict):
    body = [[row["task"], row["members"], f"{row['step_by_step']:.1f}", f"{row['compiled']:.1f}", f"{row['ratio']:.2f}"]
            for row in data["rows"]]
    return entry(data, "measured"), rows(["task", "members", "step by step", "compiled", "compiled / step by step"], body)


@table("startup", "startup.json", "python benchmarks/startup.py --repeats 3")
def startup_table(data: dict):
    names = {"train.py, 1 DQN episode": "`python train.py method=delight_dqn episodes=1`",
             "plain_dqn.py, 1 episode": "`python benchmarks/plain_dqn.py 1 1000`", "import torch": '`python -c "import torch"`'}
    body = [[names.get(name, name), f"{value:.2f}"] for name, value in data["medians"].items()]
    return entry(data, "measured"), rows(["command", "seconds (median)"], body)


# --- dqn_update.py, pg_update.py, ppo_update.py ---------------------------------------------------

@table("dqn-update", "dqn_update.json", "python benchmarks/dqn_update.py")
def dqn_update_table(data: dict):
    changed = {change["changed"] for change in data["changes"]}
    times = {name: us for name, us in data["us_per_update"].items() if name not in changed}
    first = next(iter(times.values()))
    body = [[name.strip(), grouped(us), f"{us / first:.2f}"] for name, us in times.items()]
    return entry(data, "measured"), rows(["update (population rows: per member)", "us", f"ratio to {next(iter(times))}"], body)


@table("dqn-speed-paths", "dqn_update.json", "python benchmarks/dqn_update.py")
def dqn_speed_paths_table(data: dict):
    body = [[change["changed"], change["members"], f"{change['ratio']:.2f}x",
             ", ".join(f"{r:.2f}" for r in change["round_ratios"])] for change in data["changes"]]
    return entry(data, "measured"), rows(["train.py's DQN update, with this path undone", "members",
                                          "its time / train.py's", "per-round ratios"], body)


@table("pg-update", "pg_update.json", "python benchmarks/pg_update.py --pieces")
def pg_update_table(data: dict):
    sizes = list(data["members"])
    names = [n for n in data["members"][sizes[0]] if n != "shape" and not n.endswith(" / library")]
    body = []
    for name in names:
        cells = []
        for k in sizes:
            result = data["members"][k]
            cells += [grouped(result[name]), f"{result[name] / result['study']:.2f}x"]
        body.append([name, *cells])
    header = ["loss"] + [h for k in sizes for h in (f"{k} {'member' if k == '1' else 'members'}: us/update", "/ study")]
    return entry(data, "measured"), rows(header, body)


@table("ppo-update", "ppo_update.json", "python benchmarks/ppo_update.py")
def ppo_update_table(data: dict):
    body = [[row["arm"], row["members"], f"{row['with_ms']:.0f}", f"{row['without_ms']:.0f}", f"{1 / row['share']:.2f}x"]
            for row in data["rows"]]
    lines = [f"{data['env']}, {data['steps']} steps a member, {data['epochs']} epochs, {data['rounds']} rounds:", "",
             *rows(["arm", "members", "with the speed paths (ms)", "without (ms)", "without / with"], body)]
    return entry(data, "measured"), lines


# --- kondo_update.py, reversal_policy.py --------------------------------------------------------

KONDO_NAMES = {"DG": 'DG (`gate="sigmoid"`)', "DG, plain torch": "DG in plain torch (the networks on tensors, the gate inline)",
               "scoring pass alone": "the scoring pass alone (whole batch, no gradients)"}
KONDO_CASES = {"mlp": "MLP", "reversal": "transformer"}


@table("kondo-update", "kondo_update.json", "python benchmarks/kondo_update.py --repeats 11 --updates 3")
def kondo_update_table(data: dict):
    """One row a contender, each case's wall and CPU figures side by side; DG's updates on a share of the
    batch (the floor's second part) folded into one row of their CPU ratios."""
    cases = {case: entry(data, "cases")[case] for case in KONDO_CASES if case in data["cases"]}
    first = next(iter(cases.values()))["rows"]
    whole = [row["contender"] for row in first if not row["contender"].startswith("DG on ")]
    shares = [row for row in first if row["contender"].startswith("DG on ")]
    body = []
    for name in whole:
        label = KONDO_NAMES.get(name) or name.replace("Kondo ", "Kondo, rho = ")
        cells = []
        for result in cases.values():
            row = next(r for r in result["rows"] if r["contender"] == name)
            floor = "" if row["cpu_floor"] is None else f"{row['cpu_floor']:.2f}"
            cells += [f"{row['wall_ms']:.2f}", f"{row['wall_ratio_to_dg']:.2f}", f"{row['cpu_ms']:.2f}",
                      f"{row['cpu_ratio_to_dg']:.2f}", floor]
        body.append([label, *cells])
    if shares:
        label = " / ".join(row["contender"].split()[2] for row in shares)
        cells = []
        for result in cases.values():
            ratios = {r["contender"]: r["cpu_ratio_to_dg"] for r in result["rows"]}
            cells += ["", "", "", " / ".join(f"{ratios[row['contender']]:.2f}" for row in shares), ""]
        body.append([f"DG on {label} of the batch, CPU ratio", *cells])
    header = ["update"]
    for case in cases:
        header += [f"{KONDO_CASES[case]}: ms", "/ DG", "CPU ms", "/ DG, CPU", "floor, CPU"]
    return entry(data, "measured"), rows(header, body)


@table("reversal-policy", "reversal_policy.json", "python benchmarks/reversal_policy.py --rounds 50")
def reversal_policy_table(data: dict):
    body = [[row["length"], f"{row['sample_ms']:.1f}", f"{row['recomputed_ms']:.1f}", f"{row['sample_share']:.2f}",
             f"{row['score_ms']:.1f}"] for row in entry(data, "rows")]
    lines = [f"Milliseconds for {data['answers']} answers, M = {data['vocab']}, medians of {data['rounds']} rounds "
             "(share: the cached sampler's time over the recomputing one's, the median of the rounds' ratios):", "",
             *rows(["H", "sample (cached)", "sample (recomputing)", "share", "score: forward + backward"], body)]
    return entry(data, "measured"), lines


# --- actor_learner.py -------------------------------------------------------------------------

def actor_label(backend: str, actors: int) -> str:
    if backend == "collector":
        return "TorchRL `Collector`, bare policy (baseline)"
    return f"`{backend}`, {actors} actor{'s' if actors > 1 else ''}"


def actor_collection_table(task: str, title: str):
    def build(data: dict):
        result = entry(entry(data, "collection"), task)
        body = []
        for row in result["rows"]:
            over_inline, ray_cost = row["speedup_over_inline"], row.get("ray_cost_per_batch_ms")
            over = "" if over_inline is None else f"{over_inline:.2f}"
            if task == "cheetah_run" and (row["backend"], row["actors"]) == ("process", 2):
                over = f"**{over}**"  # the goal: 2 process actors at least 1.5x inline's
            body.append([actor_label(row["backend"], row["actors"]), grouped(row["steps_per_s"]), f"{row['speedup']:.2f}",
                         over, f"{row['batch_ms']:.1f}", f"{row['push_ms']:.1f}",
                         "" if ray_cost is None else f"{ray_cost:+.1f}", f"{row['startup_s']:.1f}"])
        lines = [f"{title}, {result['rows'][0]['frames_per_batch']} frames a batch, medians of "
                 f"{result['repeats'] * result['batches']} batches:", "",
                 *rows([f"{title}: contender", "env steps/s", "x Collector", "x inline, 1 actor", "batch (ms)", "push (ms)",
                        "Ray's cost a batch (ms)", "start-up (s)"], body)]
        return result["measured"], lines

    return build


table("actor-learner-cheetah-run", "actor_learner.json",
      "python benchmarks/actor_learner.py --rows collection --tasks cheetah_run cartpole --repeats 3 --batches 5")(
    actor_collection_table("cheetah_run", "cheetah-run"))
table("actor-learner-cartpole", "actor_learner.json",
      "python benchmarks/actor_learner.py --rows collection --tasks cheetah_run cartpole --repeats 3 --batches 5")(
    actor_collection_table("cartpole", "CartPole-v1"))

LEARNER_ENVS = {"digits": "`digits` (100 images)", "reverse": "`reverse` (10 prompts x 10 samples, H = 10, M = 2)"}


@table("actor-learner-learner", "actor_learner.json", "python benchmarks/actor_learner.py --repeats 3 --batches 5 --updates 50")
def actor_learner_learner_table(data: dict):
    result = entry(data, "learner")
    body = [[LEARNER_ENVS.get(row["env"], f"`{row['env']}`"), row["frames_per_update"], f"{row['learner_updates_per_s']:.0f}",
             f"{row['loop_updates_per_s']:.0f}"] for row in result["rows"]]
    lines = [f"`method={result['method']}`, medians of {result['repeats']} rounds of {result['updates']} updates:", "",
             *rows(["env", "transitions an update", "learner updates/s", "whole loop, `inline`, 1 actor: updates/s"], body)]
    return result["measured"], lines


# --- profile_steps.py --------------------------------------------------------------------------

def component_rows(report: dict, unit: str) -> list[list]:
    return [[label, f"{spent / report['calls'] * 1e6:,.1f}", f"{spent / report['seconds']:.0%}"]
            for label, spent in report["components"].items()]


@table("profile-solo", "profile_steps.json", "python benchmarks/profile_steps.py")
def profile_solo_table(data: dict):
    result, lines = entry(data, "solo"), []
    for report in result["reports"]:
        lines += ["", f"{report['title']}: {report['calls']:,} env steps in {report['seconds']:.1f} s "
                  f"({report['calls'] / report['seconds']:,.0f} steps/s with the wrappers in place):", "",
                  *rows(["component", "us / env step", "share"], component_rows(report, "step"))]
    return result["measured"], lines[1:]


def profile_group_table(name: str):
    def build(data: dict):
        result = entry(data, f"group-{name}")
        group, alone = result["reports"]
        labels = list(dict.fromkeys([*group["components"], *alone["components"]]))
        per = lambda report, label: report["components"].get(label, 0.0) / report["calls"] * 1e6  # noqa: E731
        body = [["the whole round / step", f"{group['seconds'] / group['calls'] * 1e6:,.1f}",
                 f"{alone['seconds'] / alone['calls'] * 1e6:,.1f}",
                 f"{(group['seconds'] / group['calls']) / (alone['seconds'] / alone['calls']):.2f}"]]
        body += [[label, f"{per(group, label):,.1f}", f"{per(alone, label):,.1f}",
                  f"{per(group, label) / per(alone, label):.2f}" if per(alone, label) > 0 else ""] for label in labels]
        lines = [f"The group: {group['title']}, {group['calls']:,} rounds in {group['seconds']:.1f} s; its first member alone: "
                 f"{alone['calls']:,} steps in {alone['seconds']:.1f} s.", "",
                 *rows(["component", "us / round of the group", "us / step of the member alone", "round / step"], body)]
        return result["measured"], lines

    return build


table("profile-group-pg", "profile_steps.json", "python benchmarks/profile_steps.py --group pg")(profile_group_table("pg"))
table("profile-group-dqn", "profile_steps.json", "python benchmarks/profile_steps.py --group dqn")(profile_group_table("dqn"))


# --- README.md: the contests against their goals -------------------------------------------------

def _load(source: str) -> dict:
    path = HERE / source
    if not path.exists():
        raise Missing(source)
    return json.loads(path.read_text())


def _span(values) -> str:
    values = list(values)
    low, high = min(values), max(values)
    return f"{low:.2f}x" if f"{low:.2f}" == f"{high:.2f}" else f"{low:.2f}-{high:.2f}x"


def _by(measured: dict) -> str:
    return f"`{measured['command']}`, {measured['date']}"


README_SOURCES = ("jax_population.json", "population.json", "results_process_dqn.json", "presets.json")


@table("readme", README_SOURCES, "the benchmarks named in its rows")
def readme_table(data: dict):
    """The README's table: each contest's figure from its benchmark's JSON, beside its goal and
    the command and date that measured it; the fourth column says what caps it (docs/performance.md
    has the breakdowns)."""
    jax, population, process, presets = (data[s] for s in README_SOURCES)
    ours = {c: [r for r in jax[c]["rows"] if r["side"] != "jax"] for c in ("pg", "dqn")}
    sweep = {c: [r for r in population[c]["rows"][1:]] for c in ("pg", "dqn")}
    fast = [f"`{n}` {r['ratio']:.2f}x" for n, r in presets.items() if r["ratio"] < 0.7]
    slow = [f"`{n}` {r['ratio']:.2f}x" for n, r in presets.items() if r["ratio"] >= 0.7]
    pg_steady = _span(r["steady_vs_jax"] for r in ours["pg"])
    body = [
        ["16 CartPole DPG runs, whole command / steady state: ours / a PureJaxRL-style JAX peer (`bench-jax` extra)",
         f"{_span(r['whole_vs_jax'] for r in ours['pg'])} / {pg_steady}", "1.5x / 0.5x",
         "each process's start-up, and eager updates / " + ("met" if min(r["steady_vs_jax"] for r in ours["pg"]) >= 0.5 else "eager updates"),
         _by(jax["pg"]["measured"])],
        ["8 CartPole Delightful DQN runs, the same",
         f"{_span(r['whole_vs_jax'] for r in ours['dqn'])} / {_span(r['steady_vs_jax'] for r in ours['dqn'])}",
         "0.8x / 0.33x", "the update, most of a round", _by(jax["dqn"]["measured"])],
        ["the 16 DPG runs / the 8 DQN runs as populations / one run per process",
         f"{_span(r['speedup'] for r in sweep['pg'])} / {_span(r['speedup'] for r in sweep['dqn'])}", "8x / 5x",
         f"lockstep rounds: {sweep['pg'][0]['call_ratio']:.1f}x / {sweep['dqn'][0]['call_ratio']:.1f}x if a round of all "
         "members cost one solo step", f"{_by(population['pg']['measured'])}; {_by(population['dqn']['measured'])}"],
        ["one Delightful DQN run / the plain DQN loop, whole process", f"{process['contests'][0]['ratio']:.2f}x", "1.2x",
         "its update, DQN's arithmetic plus the gate's softmax and diagnostics", _by(process["measured"])],
        ["a slice of each preset / the same before the compiled episodes", "; ".join(fast + slow), "0.5x",
         "the slices' critical paths that the compiled paths leave as they were", _by(next(iter(presets.values()))["measured"])],
    ]
    return {"command": "", "date": ""}, rows(["contest", "measured", "goal", "what caps it", "measured by"], body)


# --- rendering ---------------------------------------------------------------------------------

MARKER = re.compile(r"(<!-- table:(?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- /table:(?P=name) -->)", re.S)


def render(name: str) -> str:
    """The lines between ``name``'s markers, ending with a newline."""
    if name not in TABLES:
        raise KeyError(f"no table {name!r}: known tables are {', '.join(sorted(TABLES))}")
    spec = TABLES[name]
    try:
        data = {s: _load(s) for s in spec.source} if isinstance(spec.source, tuple) else _load(spec.source)
        measured, lines = spec.build(data)
    except Missing:
        return f"This table awaits its benchmark's run: `{spec.command}`.\n"
    head = [heading(measured), ""] if measured.get("command") else []
    return "\n".join([*head, *lines]) + "\n"


def rewrite(text: str) -> str:
    """``text`` with every marked table regenerated."""
    return MARKER.sub(lambda m: m.group(1) + render(m.group("name")) + m.group(4), text)


def marked(text: str) -> list[str]:
    return [m.group("name") for m in MARKER.finditer(text)]


def parse_args(argv=None):
    parser = Parser(description=__doc__)
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 where a file's tables are not what the JSON gives")
    return parser.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    stale = []
    for path in FILES:
        text = path.read_text()
        fresh = rewrite(text)
        if fresh != text:
            if args.check:
                stale.append(f"{path.relative_to(ROOT)} ({', '.join(n for n in marked(text) if render(n) not in text)})")
            else:
                path.write_text(fresh)
                print(f"rewrote {path.relative_to(ROOT)}: {', '.join(marked(text))}")
    if stale:
        print(f"error: tables differ from the committed JSON in {'; '.join(stale)}: run python benchmarks/tables.py", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
