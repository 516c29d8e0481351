"""What every training loop does around its algorithm: a population's members and their run directories.

A trainer builds its pieces (networks, loss, collector, update) and drives its
iterations; :class:`Harness` does the rest, the same for every family::

    harness = Harness(cfgs, run_dirs, tensorboards)     # threads and seeds
    ...                                                  # networks, loss, collector
    optimizer = harness.adam((actor.parameters(), lr), ...)
    books = harness.open(COLUMNS, tensors, optimizer, collector=collector)  # restores on resume
    for active in harness.iterations():                 # until no member is active
        ...                                              # collect, update
        harness.log(episodes, diagnostics)               # or books[k].log_episode(...)
    return harness.finish(collector)

Due checkpoints are saved after each iteration, so an iteration only logs. A trainer
that runs another's loop with a different loss (as a PPO-style arm can, through
``ppo.train_ppo``'s ``make_loss`` and ``terms``) needs none of this written again.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

from omegaconf import DictConfig

from torchrl_delight.study.trainers.members import MemberState
from torchrl_delight.study.trainers.optim import MemberAdam
from torchrl_delight.study.trainers.runbook import RunBook, columns_for
from torchrl_delight.study.trainers.runtime import fewer_gc_pauses, seed_everything


class Harness:
    """The bookkeeping of a population of runs trained side by side (a solo run is a population of one).

    Made first: it sets the process's threads and seeds (the first member's), before
    any network is built. ``seeds`` are the members' own seeds, which their networks,
    collectors and buffers draw from.
    """

    def __init__(self, cfgs: list[DictConfig], run_dirs: list[Path], tensorboards=None):
        first = cfgs[0]
        seed_everything(first.seed, first.threads)
        self.cfgs, self.run_dirs, self.tensorboards = cfgs, run_dirs, tensorboards
        self.seeds = [cfg.seed for cfg in cfgs]
        self.books: list[RunBook] = []

    def adam(self, *groups) -> MemberAdam:
        """Each member its own Adam over ``(parameters, learning rate)`` groups."""
        return MemberAdam(list(groups), len(self.cfgs), fused=self.cfgs[0].optim.fused)

    def open(self, columns: list[str], tensors: list, optimizer, **parts) -> list[RunBook]:
        """One :class:`RunBook` per member, opened: on resume, each member is restored from its checkpoint.

        A member's checkpoint holds its slices of ``tensors`` (the ``[K, ...]``
        parameters and target copies), its optimizer state and its share of each of
        ``parts`` (by name: the collector, a buffer, a random stream; see
        :class:`MemberState`). ``columns`` are the metrics beside the base ones.
        """
        self.books = [
            RunBook(cfg, run_dir, columns_for(columns), {"member": MemberState(k, tensors, optimizer, **parts)})
            for k, (cfg, run_dir) in enumerate(zip(self.cfgs, self.run_dirs))
        ]
        for k, book in enumerate(self.books):
            book.open(self.tensorboards[k] if self.tensorboards else None, progress=k == 0)
        return self.books

    def iterations(self, active: Callable[[int], bool] | None = None) -> Iterator[list[bool]]:
        """The training loop: yields each iteration's flags, member k's ``active(k)`` (by default:
        its run is not done), until no member is active.

        After each iteration, a member whose logged episodes crossed a checkpoint
        boundary, or finished its run, saves its checkpoint. Garbage collection is
        rarer while the loop runs (:func:`fewer_gc_pauses`).
        """
        books = self.books
        active = active or (lambda k: not books[k].done)
        with fewer_gc_pauses():
            while True:
                flags = [active(k) for k in range(len(books))]
                if not any(flags):
                    return
                previous = [book.episode for book in books]
                yield flags
                for book, episode in zip(books, previous):
                    if book.episode != episode:  # (DQN's iterations are single env steps: kept cheap)
                        book.save_if_due(episode)

    def log(self, episodes: list[list], diagnostics: list[dict], active: list[bool] | None = None) -> None:
        """Log member k's episodes of this iteration, ``episodes[k]``, each with ``diagnostics[k]``
        (the losses of the update they were trained in); members not ``active`` are skipped."""
        for k, book in enumerate(self.books):
            if active is None or active[k]:
                for stats in episodes[k]:
                    book.log_episode(stats, diagnostics[k])

    def finish(self, collector) -> list[dict]:
        """Close the collector; write each member's summary and return them."""
        collector.close()
        return [book.finish() for book in self.books]


__all__ = ["Harness"]
