"""The study's training loops (one per method family) and the pieces they are built from.

``pg.train_pg`` and ``dqn.train_dqn`` are each one screen; what they share is split by
concern: ``runtime`` (threads, seeds, garbage collection), ``losses`` (the loss
modules from a config), ``optim`` (``MemberAdam``: each population
member its own Adam), ``checkpoints``, ``runbook`` (a run directory's counters, metrics and
summary) and ``members`` (a population member's share of the state).
"""
