"""The study's training loops (one per method family) and the pieces they are built from.

``pg.train_pg``, ``dqn.train_dqn`` and ``ppo.train_ppo`` each hold their algorithm only
(how the networks, loss, collector and update are built, and what one iteration does),
one screen each; ``harness.Harness`` does what every loop does around it (threads and
seeds, the optimizer, a run directory per member, restoring on resume, the loop's
checkpoints and garbage-collection setting, the summaries). What they share beside it
is split by concern: ``runtime`` (threads, seeds, garbage collection), ``losses`` (the
loss modules from a config), ``optim`` (``MemberAdam``: each population member its own
Adam), ``checkpoints``, ``runbook`` (a run directory's counters, metrics and summary) and
``members`` (a population member's share of the state).
"""
