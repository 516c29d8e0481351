"""Check every config a ``train.py`` command line names before Hydra writes any file."""

from __future__ import annotations

import copy
import itertools
from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra._internal.config_loader_impl import get_overrides_dirname
from hydra.core.global_hydra import GlobalHydra
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import IntervalSweep, OverrideType
from hydra.errors import HydraException, MissingConfigException
from omegaconf import OmegaConf, open_dict

from torchrl_delight.study.config import ConfigError, check_run_dir, require_plugin, validate

# Flags after which Hydra prints something and trains nothing.
INFORMATIONAL_FLAGS = {"--help", "-h", "--hydra-help", "--cfg", "-c", "--info", "-i", "--shell-completion", "-sc"}
# Flags that change where configs come from; Hydra then does its own checking.
CONFIG_SOURCE_FLAGS = {"--config-name", "-cn", "--config-path", "-cp", "--config-dir", "-cd"}


def _split(argv: list[str]) -> tuple[bool, list[str]] | None:
    if any(arg.split("=")[0] in INFORMATIONAL_FLAGS | CONFIG_SOURCE_FLAGS for arg in argv):
        return None
    multirun = any(arg in ("-m", "--multirun") for arg in argv)
    return multirun, [arg for arg in argv if not arg.startswith("-")]


def _group_options(config_dir: Path, group: str) -> list[str]:
    return sorted(path.stem for path in (config_dir / group).glob("*.yaml"))


def _compose(overrides: list[str], config_dir: Path):
    try:
        return compose(config_name="config", overrides=overrides, return_hydra_config=True)
    except MissingConfigException as error:
        for override in OverridesParser.create().parse_overrides(overrides):
            group = override.key_or_group.lstrip("+~")
            if (config_dir / group).is_dir() and override.value() not in _group_options(config_dir, group):
                allowed = ", ".join(_group_options(config_dir, group))
                raise ConfigError(f"{group}={override.value()!r} is not allowed: choose one of {allowed}") from None
        raise ConfigError(str(error).strip().splitlines()[0]) from None
    except HydraException as error:
        raise ConfigError(" ".join(str(error).split())) from None


def _sweep_values(override) -> list[str] | None:
    """What the up-front check tries for one sweep: every choice or range value, an interval's two bounds.

    None for a sweep that cannot be enumerated here (a ``glob``, say): each run's own
    check covers it.
    """
    value = override.value()
    if isinstance(value, IntervalSweep):
        return [_number_text(value.start), _number_text(value.end)]
    try:
        return list(override.sweep_string_iterator())
    except HydraException:
        return None


def _number_text(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else repr(float(value))


def _sweep_combinations(overrides: list[str], config_dir: Path) -> list[list[str]]:
    """Override lists that together try every value the sweep can take (for any Hydra sweeper).

    Sweeps from the command line and from the config's ``hydra.sweeper.params`` are
    crossed, as the basic sweeper would cross them; for other sweepers (Optuna's
    ``interval(...)``, say) the crossing of their bounds and choices covers the values
    they may sample.
    """
    parsed = _parsed(overrides)
    fixed = [o.input_line for o in parsed if not o.is_sweep_override()]
    preset = _compose(fixed, config_dir).hydra.sweeper.get("params") or {}
    from_config = [f"{key}={value}" for key, value in preset.items()]
    cli_keys = {o.key_or_group for o in parsed}
    merged = [o for o in _parsed(from_config) if o.key_or_group not in cli_keys] + parsed
    axes = []
    for override in merged:
        if not override.is_sweep_override():
            axes.append([override.input_line])
            continue
        values = _sweep_values(override)
        if values is not None:
            axes.append([f"{override.get_key_element()}={value}" for value in values])
    return [list(job) for job in itertools.product(*axes)]


def _parsed(overrides: list[str]) -> list:
    """The parsed overrides; a malformed one is a one-line error that names it."""
    parser = OverridesParser.create()
    parsed = []
    for override in overrides:
        try:
            parsed.append(parser.parse_override(override))
        except HydraException as error:
            reason = " ".join(str(error).split("See https://")[0].split())
            raise ConfigError(f"{override!r} is not a valid override: {reason}") from None
    return parsed


def job_configs(jobs: list[list[str]], config_dir: Path, compose=None):
    """The config of each job, in order, as Hydra composes it.

    ``compose`` maps a job's overrides to its composed config, hydra node included
    (default: :func:`hydra.compose` with ``return_hydra_config=True``, which needs an
    initialised Hydra: ``initialize_config_dir``; a sweeper passes its config loader's
    ``load_sweep_config``). It is called once per config structure
    (:func:`_structure_and_values`); every other job's plain values are set on a copy,
    and what Hydra records of a job's command line (``hydra.overrides.task``,
    ``hydra.job.override_dirname``) is written for that job (:func:`_record_overrides`).
    """
    compose = compose or (lambda job: _compose(job, config_dir))
    composed = {}
    for job in jobs:
        parsed = OverridesParser.create().parse_overrides(job)
        structure, values = _structure_and_values(parsed, config_dir)
        if structure not in composed:
            composed[structure] = compose(job)
        cfg = copy.deepcopy(composed[structure])
        for key, value in values:
            OmegaConf.update(cfg, key, value, merge=False)
        _record_overrides(cfg, parsed)
        yield cfg


def _structure_and_values(parsed: list, config_dir: Path) -> tuple[tuple, list[tuple[str, object]]]:
    """A job's (parsed) overrides split into what shapes its config and plain values set on it.

    Jobs of a sweep mostly differ in plain values (``seed=3``, ``eta=0.1``): composing
    one of them and setting the others' values on a copy gives the configs Hydra
    would compose (about 70 ms a compose here, over a minute for a large sweep).
    Config-group choices, ``+``/``~`` overrides, non-scalar values and Hydra's own
    settings (``hydra.*``) shape the config and are part of the structure; so are the
    names of the value keys, so a bad key is reported by the compose of the first job
    that has it.
    """
    structure, values = [], []
    for override in parsed:
        key, value = override.key_or_group, override.value()
        plain = (
            override.type == OverrideType.CHANGE
            and override.package is None
            and not override.is_hydra_override()
            and not (config_dir / key).is_dir()
            and "/" not in key
            and (value is None or isinstance(value, (bool, int, float, str)))
        )
        if plain:
            values.append((key, value))
            structure.append(key)
        else:
            structure.append(override.input_line)
    return tuple(structure), values


def _record_overrides(cfg, parsed: list) -> None:
    """Write what Hydra's compose records of a job's own (parsed) overrides: ``hydra.overrides.task``
    and ``hydra.job.override_dirname`` (run directories are named by it)."""
    task = [override for override in parsed if not override.is_hydra_override()]
    naming = cfg.hydra.job.config.override_dirname
    with open_dict(cfg.hydra):
        cfg.hydra.overrides.task = [override.input_line for override in task]
        cfg.hydra.job.override_dirname = get_overrides_dirname(
            overrides=task, exclude_keys=list(naming.exclude_keys), item_sep=naming.item_sep, kv_sep=naming.kv_sep
        )


def _check_plugins(overrides: list[str]) -> None:
    """A launcher or sweeper from an extra that is not installed: one line naming the install command."""
    try:
        parsed = OverridesParser.create().parse_overrides(overrides)
    except HydraException:
        return  # composing the config reports a malformed override
    for override in parsed:
        if override.key_or_group.lstrip("+~") in ("hydra/launcher", "hydra/sweeper") and not override.is_sweep_override():
            require_plugin(override.key_or_group, str(override.value()))


def check_command_line(argv: list[str], config_dir: Path) -> int:
    """Raise :class:`ConfigError` for the first bad config; returns how many configs were checked."""
    split = _split(argv)
    if split is None:
        return 0
    multirun, overrides = split
    _check_plugins(overrides)
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(config_dir), version_base="1.3", job_name="check"):
            jobs = _sweep_combinations(overrides, config_dir) if multirun else [overrides]
            for cfg in job_configs(jobs, config_dir):
                hydra_cfg = cfg.hydra
                with open_dict(cfg):
                    del cfg["hydra"]
                validate(cfg)
                if not multirun:
                    check_run_dir(Path(hydra_cfg.run.dir), cfg.resume)
    finally:
        GlobalHydra.instance().clear()
    return len(jobs)
