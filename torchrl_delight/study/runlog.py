"""What a run leaves behind: metrics.csv (one row per episode, flushed as it goes),
summary.json, atomic file writes (checkpoints use them, see ``training``), and progress output.

No torch here: ``train.py``'s command-line check reads summaries through this module.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import pickle
import sys
import time
import zipfile
from collections import deque
from pathlib import Path

import numpy as np

METRICS_FILE, SUMMARY_FILE, CHECKPOINT_FILE = "metrics.csv", "summary.json", "checkpoint.pt"
WINDOW = 50  # the study's mean_50

# Columns every run writes, in this order; a method's extra columns follow.
BASE_COLUMNS = [
    "episode", "env_steps", "return", "shaped_return", "length", "mean50_return", "mean50_length",
    "gate_mean", "gate_kept_fraction", "gate_std", "gate_surprisal_corr", "delight_mean", "surprisal_mean", "entropy",
]
SUMMARY_KEYS = [
    "env", "method", "eta", "seed", "episodes", "env_steps", "wall_seconds", "final_mean50_return",
    "final_mean50_length", "config",
]


def atomic_write_bytes(path: Path, write) -> None:
    """Write through a temporary file in the same directory, then rename over ``path``."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as handle:
        write(handle)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)


def checkpoint_problem(path: Path) -> str | None:
    """Why ``path`` is not a readable checkpoint, or None if its archive is whole (no torch needed).

    A checkpoint is a zip archive (``torch.save``'s format); a truncated or damaged
    one fails the archive's own CRC checks.
    """
    try:
        with zipfile.ZipFile(path) as archive:
            damaged = archive.testzip()
    except (OSError, zipfile.BadZipFile, EOFError) as error:
        return _first_line(error)
    return f"member {damaged} is damaged" if damaged else None


class _Stub:
    """What a checkpoint's tensors, dtypes and other torch objects read as without torch."""

    def __init__(self, *args, **kwargs):
        pass

    def __call__(self, *args, **kwargs):
        return None

    def __setstate__(self, state):
        pass


class _PlainUnpickler(pickle.Unpickler):
    """Reads a checkpoint's plain values (counters, the recorded config) and nothing else:
    every class but plain containers reads as a stub, tensor storages as None, so no code runs."""

    PLAIN = {("collections", "OrderedDict"), *(("builtins", n) for n in ("set", "frozenset", "tuple", "list", "dict", "complex"))}

    def find_class(self, module, name):
        if (module, name) in self.PLAIN:
            return super().find_class(module, name)
        return _Stub

    def persistent_load(self, pid):
        return None


def checkpoint_meta(path: Path) -> dict:
    """A checkpoint's plain entries (``episode``, ``env_steps``, ``config``: the config it was trained
    with, as JSON), read from its archive without torch: the command-line check compares them with the
    command's config and the run's metrics.csv. Raises OSError/ValueError for an unreadable archive."""
    with zipfile.ZipFile(path) as archive:
        name = next((n for n in archive.namelist() if n.endswith("/data.pkl") or n == "data.pkl"), None)
        if name is None:
            raise ValueError("no data.pkl in its archive")
        state = _PlainUnpickler(io.BytesIO(archive.read(name))).load()
    if not isinstance(state, dict):
        raise ValueError("it holds no dict of state")
    meta = {key: state.get(key) for key in ("episode", "env_steps")}
    config = state.get("config")
    meta["config"] = json.loads(config) if isinstance(config, str) else None
    return meta


def count_metrics_rows(path: Path) -> int:
    """How many episode rows ``metrics.csv`` holds (0 if there is no such file)."""
    try:
        return len(read_metrics(path))
    except (OSError, csv.Error, UnicodeDecodeError):
        return 0


def unreadable_checkpoint(path: Path, reason) -> str:
    """The one-line message for a checkpoint that cannot be read."""
    return (
        f"{path} cannot be read ({_first_line(reason)}): restore it, or delete it and rerun with resume=auto "
        "to start this run over"
    )


def _first_line(reason) -> str:
    lines = str(reason).strip().splitlines()
    return lines[0].strip() if lines else type(reason).__name__


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, lambda handle: handle.write(text.encode()))


class MetricsLog:
    """``metrics.csv``: appended and flushed one episode at a time, with running mean50s."""

    def __init__(self, run_dir: Path, columns: list[str], resume_from_episode: int | None = None, tensorboard=None):
        self.path = Path(run_dir) / METRICS_FILE
        self.columns = columns
        self.tensorboard = tensorboard
        self._returns: deque = deque(maxlen=WINDOW)
        self._lengths: deque = deque(maxlen=WINDOW)
        if resume_from_episode is None:
            self._file = open(self.path, "w", newline="")
            self._writer = csv.DictWriter(self._file, fieldnames=columns)
            self._writer.writeheader()
        else:
            rows = read_metrics(self.path)[:resume_from_episode]
            # Episodes logged after the checkpoint are dropped: the resumed run redoes them.
            atomic_write_text(self.path, _csv_text(columns, rows))
            for row in rows:
                if math.isfinite(float(row["return"])):  # a row without an episode's return leaves the mean50s
                    self._returns.append(float(row["return"]))
                    self._lengths.append(float(row["length"]))
            self._file = open(self.path, "a", newline="")
            self._writer = csv.DictWriter(self._file, fieldnames=columns)
        self._file.flush()

    @property
    def mean50_return(self) -> float:
        return float(np.mean(self._returns)) if self._returns else math.nan

    @property
    def mean50_length(self) -> float:
        return float(np.mean(self._lengths)) if self._lengths else math.nan

    def log(self, row: dict) -> dict:
        # A row with no return (an actor-learner update in which no episode ended: NaN) leaves the mean50s as they are.
        if math.isfinite(row["return"]):
            self._returns.append(row["return"])
            self._lengths.append(row["length"])
        row = {**row, "mean50_return": self.mean50_return, "mean50_length": self.mean50_length}
        self._writer.writerow({key: _format(row.get(key, math.nan)) for key in self.columns})
        self._file.flush()
        if self.tensorboard is not None:
            for key in self.columns:
                value = row.get(key)
                if key not in ("episode",) and isinstance(value, (int, float)) and math.isfinite(value):
                    self.tensorboard.log_scalar(key, value, step=row["episode"])
        return row

    def close(self) -> None:
        self._file.close()


def _format(value):
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("nan" if math.isnan(value) else str(value))
    return value


def _csv_text(columns: list[str], rows: list[dict]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\r\n")
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


def read_metrics(path: Path) -> list[dict]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


# The compact record of training a summary carries (``compact_record``): what the report's curves
# and late diagnostics read where only the summaries are kept (a clean checkout commits no metrics.csv).
CURVE_POINTS = 100
CURVE_KEYS = ("curve", "curve_diagnostics")  # their lists are written one per line (write_summary)
# The actor-learner loop's statistics over the injected terms alone: a broken actor's or a landmine's, the discovered.
INJECTED_FLAGS, INJECTED_STATS = ("broken", "discovered"), ("advantage", "gate", "push_toward", "push_away")
INJECTED_COLUMNS = tuple(f"{stat}_mean_{flag}" for flag in INJECTED_FLAGS for stat in INJECTED_STATS)
# Diagnostics averaged over the last WINDOW episodes ("late"), where the run logged them; and
# every loss_* column. Those in CURVE_DIAGNOSTICS are also kept at the curve's points.
LATE_COLUMNS = (
    "gate_mean", "gate_std", "gate_kept_fraction", "gate_surprisal_corr", "delight_mean", "surprisal_mean", "entropy",
    "surprisal_negative_fraction", "surprisal_clipped_fraction", "td_error_abs_mean", "staleness_mean", "staleness_max",
    "backward_fraction", "greedy_error",
    "version_lag_mean", "version_lag_max", "importance_ratio_mean", "importance_ratio_max",
    *INJECTED_COLUMNS,
)
CURVE_DIAGNOSTICS = ("gate_mean", "staleness_mean", "staleness_max", *INJECTED_COLUMNS)
# Metrics evaluated now and then (NaN between evaluations): the record's "final" keeps each one's last value.
EVALUATED_COLUMNS = ("greedy_error",)


def trailing_mean(values: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """Mean over each episode's last ``window`` episodes (itself included), skipping NaNs; NaN where none is finite."""
    finite = np.isfinite(values)
    sums = np.cumsum(np.where(finite, values, 0.0))
    counts = np.cumsum(finite)
    sums[window:] = sums[window:] - sums[:-window]
    counts[window:] = counts[window:] - counts[:-window]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def _column(rows: list[dict], key: str) -> np.ndarray:
    out = np.empty(len(rows))
    for i, row in enumerate(rows):
        try:
            out[i] = float(row.get(key))
        except (TypeError, ValueError):
            out[i] = math.nan
    return out


def _rounded(value: float, digits: int):
    """A JSON number to ``digits`` significant digits, or None for NaN and infinities."""
    value = float(value)
    return float(f"{value:.{digits}g}") if math.isfinite(value) else None


def compact_record(rows: list[dict], points: int = CURVE_POINTS) -> dict:
    """The summary's compact record of a run's metrics rows (``metrics.csv``'s, as read back):

    - ``curve``: ``env_steps``, ``points`` evenly spaced points ``k * E / points`` (k = 1..points,
      E the run's last episode's env steps), and ``mean50_return`` there: the trailing 50-episode mean
      return of the last episode ended by that point (null before the first episode ends); the last
      point is the run's final mean50 return;
    - ``late``: each diagnostics column the run logged (LATE_COLUMNS and every ``loss_*`` column),
      averaged over its last 50 episodes (NaNs skipped; a column never logged is left out);
    - ``curve_diagnostics``: of CURVE_DIAGNOSTICS those logged, their trailing 50-episode means at the
      curve's points (``curve["env_steps"]``);
    - ``final``: of EVALUATED_COLUMNS those evaluated, the last value (the actor-learner loop's
      ``greedy_error`` at its last update); left out where none is.

    Curve values keep 4 significant digits, late ones 6: a few KB in all. Empty for no rows.
    """
    if not rows:
        return {}
    steps = _column(rows, "env_steps")
    end = float(steps[-1])
    grid = [int(round(k * end / points)) for k in range(1, points + 1)]
    picks = np.searchsorted(steps, grid, side="right") - 1  # the last episode ended by each point

    def at_points(values: np.ndarray) -> list:
        return [_rounded(values[i], 4) if i >= 0 else None for i in picks]

    columns = [key for key in rows[0] if key in LATE_COLUMNS or key.startswith("loss_")]
    late, diagnostics = {}, {}
    for key in columns:
        values = _column(rows, key)
        tail = values[-WINDOW:]
        if not np.isfinite(tail).any():
            continue
        late[key] = _rounded(np.nanmean(tail), 6)
        if key in CURVE_DIAGNOSTICS:
            diagnostics[key] = at_points(trailing_mean(values))
    record = {"curve": {"env_steps": grid, "mean50_return": at_points(_column(rows, "mean50_return"))}, "late": late}
    if diagnostics:
        record["curve_diagnostics"] = diagnostics
    final = {}
    for key in EVALUATED_COLUMNS:
        values = _column(rows, key) if key in rows[0] else np.array([])
        finite = values[np.isfinite(values)]
        if finite.size:
            final[key] = _rounded(finite[-1], 6)
    if final:
        record["final"] = final
    return record


def summary_text(summary: dict) -> str:
    """``summary`` as indented JSON, with each list under CURVE_KEYS on one line (100 points a list)."""
    inline, shown = {}, dict(summary)
    for name in CURVE_KEYS:
        if isinstance(shown.get(name), dict):
            shown[name] = dict(shown[name])
            for key, value in shown[name].items():
                if isinstance(value, list):
                    marker = f"@inline{len(inline)}@"
                    inline[json.dumps(marker)] = json.dumps(value)
                    shown[name][key] = marker
    text = json.dumps(shown, indent=2, sort_keys=False)
    for marker, value in inline.items():
        text = text.replace(marker, value, 1)
    return text + "\n"


def write_summary(run_dir: Path, summary: dict) -> None:
    atomic_write_text(Path(run_dir) / SUMMARY_FILE, summary_text(summary))


def read_summary(run_dir: Path) -> dict | None:
    """The run's summary if it is complete (every key present), else None."""
    path = Path(run_dir) / SUMMARY_FILE
    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return summary if all(key in summary for key in SUMMARY_KEYS) else None


class Progress:
    """A tqdm bar on a terminal; otherwise a plain line every ``every`` episodes.

    ``total`` is the episode budget; None under a step budget alone (a line every 50 episodes).
    """

    def __init__(self, total: int | None, initial: int = 0, enabled: bool = True, label: str = ""):
        self.total, self.label = total, label
        self.every = max(1, total // 20) if total else 50
        self._start, self._steps = time.perf_counter(), 0
        self._bar = None
        if enabled and sys.stderr.isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=total, initial=initial, desc=label, unit="ep", dynamic_ncols=True)
        self.enabled = enabled

    def update(self, row: dict, steps: int) -> None:
        self._steps += steps
        rate = self._steps / max(time.perf_counter() - self._start, 1e-9)
        if self._bar is not None:
            self._bar.update(1)
            self._bar.set_postfix(mean50=f"{row['mean50_return']:.1f}", steps_s=f"{rate:.0f}", refresh=False)
        elif self.enabled and (row["episode"] % self.every == 0 or row["episode"] == self.total):
            print(
                f"{self.label} episode {row['episode']}/{self.total or '?'} mean50_return={row['mean50_return']:.2f} "
                f"mean50_length={row['mean50_length']:.1f} steps/s={rate:.0f}",
                flush=True,
            )

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


LOCK_FILE = ".training.lock"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return not _zombie(pid)


def _zombie(pid: int) -> bool:
    """``pid`` has exited and waits to be reaped (its lock is a dead process's). Where no init
    reaps orphans (a container), a killed sweep's workers stay zombies, and ``kill(pid, 0)``
    still succeeds on them."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:  # no /proc (not Linux), or gone since
        return False
    return stat[stat.rfind(")") + 2 :].startswith("Z")  # the state follows the parenthesised name


def claim_run_dir(run_dir: Path) -> str | None:
    """Mark ``run_dir`` as being trained by this process; the reason if another live process holds it.

    Two commands over one sweep directory (a rerun started while the first still runs)
    would otherwise train the same unfinished runs at once and interleave their files.
    A lock left by a process that has died is taken over.
    """
    path = Path(run_dir) / LOCK_FILE
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                holder = int(path.read_text().strip() or 0)
            except (OSError, ValueError):
                holder = 0
            if holder == os.getpid():
                # Two runs of this very command map to one directory (the command-line check refuses
                # such sweeps; this is the last guard): never share a run directory.
                return f"{run_dir} is already being trained by this command (two of its runs map to one run directory)"
            if holder and _alive(holder):
                return f"{run_dir} is being trained by process {holder} (another command over the same runs); rerun when it has finished"
            path.unlink(missing_ok=True)  # a dead process's lock
            continue
        with os.fdopen(fd, "w") as handle:
            handle.write(f"{os.getpid()}\n")
        return None
    return f"{run_dir} could not be locked ({path})"


def release_run_dir(run_dir: Path) -> None:
    path = Path(run_dir) / LOCK_FILE
    try:
        if int(path.read_text().strip() or 0) == os.getpid():
            path.unlink()
    except (OSError, ValueError):
        pass
