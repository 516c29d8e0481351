# Hydra's basic sweeper, whose jobs are groups of up to population.size runs trained
# together in one process (torchrl_delight.study.population); with population.size=1
# (the default) it is the basic sweeper.
_target_: hydra_plugins.torchrl_delight_population.population_sweeper.PopulationSweeper
max_batch_size: null
params: null
