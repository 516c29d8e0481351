"""The study application that ``train.py`` runs: a Hydra-configured reproduction of the
course-project study of the delight gate, built on the library (``torchrl_delight``'s
gate and losses). Nothing in the library imports from here.

- ``config``, ``cli``, ``app``, ``extras``: checking a config and a command line before
  any work starts (torch-free), and running one composed config;
- ``envs``: Gymnasium tasks, the MountainCar reward shaping and its TorchRL transform;
- ``modules``: the study's networks as TorchRL modules;
- ``collectors``, ``replay``: collection and replay that hand the losses TorchRL batches;
- ``trainers``: the training loops and what they share;
- ``runlog``: metrics and summary files; ``report``: tables and figures from run directories.
"""
