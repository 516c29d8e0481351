"""Train the study's agents: ``python train.py [env=...] [method=...] [seed=...] [eta=...] [episodes=...]``.

Sweeps: ``python train.py -m env=cartpole,acrobot method=dpg,reinforce seed=0,1,2 eta=0.3,1,3``.
Every config the command line names is checked before Hydra writes anything.
"""

import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from torchrl_delight.study.app import ConfigError, fail, run
from torchrl_delight.study.cli import check_command_line

CONFIG_DIR = Path(__file__).resolve().parent / "conf"


@hydra.main(config_path=str(CONFIG_DIR), config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    hydra_cfg = HydraConfig.get()
    try:
        run(cfg, Path(hydra_cfg.runtime.output_dir))
    except ConfigError as error:
        if hydra_cfg.mode == RunMode.MULTIRUN:
            raise  # Hydra records the failed job and runs the others
        fail(str(error))


if __name__ == "__main__":
    try:
        check_command_line(sys.argv[1:], CONFIG_DIR)
    except ConfigError as error:
        fail(str(error))
    main()
