"""Hydra's basic sweeper, with a batch validated once per kind of job instead of once per job.

Before launching a batch, :class:`hydra._internal.core_plugins.basic_sweeper.BasicSweeper`
composes every job's config in the launching process, one after another (about 0.3 s each for
this project's config, while the workers wait): 100 jobs of a data curve spent 30 s there, and
every job composes its config again where it runs. This sweeper composes one job for each
distinct combination of config-group choices and override keys (the jobs of a sweep over values
share it), so a misspelt key, an unknown group option or a malformed override still stops the
sweep before any job runs. A value that only some jobs carry (``n=6,8,abc``) is refused by that
job's own composition when it starts: the sweep exits non-zero with Hydra's error, as before, but
after the jobs launched before it. Selected by ``hydra/sweeper: diffgp`` (conf/config.yaml).
"""

from __future__ import annotations

from collections.abc import Sequence

from hydra._internal.core_plugins.basic_sweeper import BasicSweeper


class DiffgpSweeper(BasicSweeper):
    """:class:`BasicSweeper` validating one representative job per :func:`job_kind`."""

    def validate_batch_is_legal(self, batch: Sequence[Sequence[str]]) -> None:
        repository = self.hydra_context.config_loader.repository
        representatives: dict[tuple, Sequence[str]] = {}
        for overrides in batch:
            representatives.setdefault(job_kind(overrides, repository.group_exists), overrides)
        super().validate_batch_is_legal(list(representatives.values()))


def job_kind(overrides: Sequence[str], is_group) -> tuple:
    """The overrides that name a config group, in full (``system=segway_sim``), and the keys of the
    others (``seed``): jobs of one kind differ only in the values of plain keys."""
    kind = []
    for override in overrides:
        key = override.split("=", 1)[0]
        name = key.lstrip("+~").split("@", 1)[0]
        kind.append(override if is_group(name) else key)
    return tuple(sorted(kind))
