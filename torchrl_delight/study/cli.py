"""Check every config a ``train.py`` command line names before Hydra writes any file."""

from __future__ import annotations

from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException, MissingConfigException
from omegaconf import open_dict

from torchrl_delight.study.config import ConfigError, check_run_dir, validate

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


def _sweep_combinations(overrides: list[str], config_dir: Path) -> list[list[str]]:
    """Every job's override list, as Hydra's basic sweeper would launch them."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper

    parser = OverridesParser.create()
    parsed = parser.parse_overrides(overrides)
    fixed = [o.input_line for o in parsed if not o.is_sweep_override()]
    preset = _compose(fixed, config_dir).hydra.sweeper.get("params") or {}
    from_config = [f"{key}={value}" for key, value in preset.items()]
    cli_keys = {o.key_or_group for o in parsed}
    merged = [o for o in parser.parse_overrides(from_config) if o.key_or_group not in cli_keys] + parsed
    return [job for batch in BasicSweeper.split_arguments(merged, max_batch_size=None) for job in batch]


def check_command_line(argv: list[str], config_dir: Path) -> int:
    """Raise :class:`ConfigError` for the first bad config; returns how many configs were checked."""
    split = _split(argv)
    if split is None:
        return 0
    multirun, overrides = split
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(config_dir), version_base="1.3", job_name="check"):
            jobs = _sweep_combinations(overrides, config_dir) if multirun else [overrides]
            for job in jobs:
                cfg = _compose(job, config_dir)
                hydra_cfg = cfg.hydra
                with open_dict(cfg):
                    del cfg["hydra"]
                validate(cfg)
                if not multirun:
                    check_run_dir(Path(hydra_cfg.run.dir), cfg.resume)
    finally:
        GlobalHydra.instance().clear()
    return len(jobs)
