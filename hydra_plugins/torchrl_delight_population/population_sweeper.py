"""The population sweeper as a Hydra plugin (Hydra loads sweepers from ``hydra_plugins`` only).

The logic is :class:`torchrl_delight.study.population.GroupingSweeper`; this module
only gives it the home Hydra requires.
"""

from torchrl_delight.study.population import GroupingSweeper


class PopulationSweeper(GroupingSweeper):
    """Hydra's basic sweeper, launching groups of up to ``population.size`` runs as one job each."""
