"""What a scenario source is, and the shared loop through which every real-data adapter produces its rollouts.

``ScenarioSource`` is the contract the datamodule relies on. ``RecordingSource`` implements it for data sets of
files: an adapter says which items (files, folders, scenes) a split has and how one item becomes a ``Recording``
with its target agents; the loop applies what every source must do the same way: the split check, the bad-input
policy for unreadable items (``on_bad_input``), the physical plausibility check of every track
(``retrospect.data.plausibility``), the recording's own validation, and the rollout cutting.

An adapter's options are its config dataclass (``Config``, extending ``SourceConfig``), declared once: the adapter
is built from that config or, as Hydra instantiates ``data.source``, from its fields as keyword arguments.
"""

from __future__ import annotations

import logging
from abc import ABC, abstractmethod
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import numpy as np

from retrospect.config.options import options_config
from retrospect.data.plausibility import drop_agents, find_implausible
from retrospect.data.rollout import DiscardCounter, RolloutSample, RolloutSpec, cut_rollouts
from retrospect.data.scenario import AgentType, Recording
from retrospect.data.sources.bad_input import BadInputPolicy, BadPolicy, bad_input_policy
from retrospect.data.sources.splits import check_split
from retrospect.errors import BadInputError, DataSourceError, ImplausibleTrackError

log = logging.getLogger(__name__)


class ScenarioSource(Protocol):
    """A data set adapter or simulator.

    ``dt`` is the time step (s) of the recordings it produces (the datamodule checks it against ``data.dt``);
    ``stats`` counts what is worth reporting but not a discard (resampled files, skipped static objects), filled by
    ``rollouts``. ``rollouts`` must be deterministic for a given (split, spec, seed); everything dropped by policy is
    counted in ``discards`` by reason; bad input raises a ``DataSourceError`` naming file/row/key unless
    ``on_bad_input=skip`` says otherwise (then it is counted too). ``fingerprint`` returns what, besides the spec,
    determines the output (paths, file sizes and mtimes, settings): it keys the cache.
    """

    splits: tuple[str, ...]
    dt: float
    stats: Any

    def rollouts(self, split: str, spec: RolloutSpec, discards: DiscardCounter, seed: int) -> Iterator[RolloutSample]:
        ...

    def fingerprint(self) -> dict:
        ...


@dataclass
class SourceConfig:
    """Options of ``data.source`` that every real-data source has (each adapter's schema extends this)."""

    on_bad_input: BadInputPolicy = BadInputPolicy.error  # error | skip (drop and count by reason)
    max_abs_coordinate: float = 1.0e6  # m; a larger |x| or |y| is a corrupt value


def check_choice(name: str, value: str, allowed: tuple[str, ...]) -> str:
    """``value`` if it is one of ``allowed``, else a named error about ``data.source.<name>``."""
    if value not in allowed:
        raise DataSourceError(f"data.source.{name}={value!r} is not one of {allowed}; set it to one of them")
    return value


_ROAD_USERS = frozenset({int(AgentType.VEHICLE), int(AgentType.PEDESTRIAN), int(AgentType.CYCLIST)})


def targets_by_type(types: np.ndarray, vehicles_only: bool) -> list[int]:
    """Indices of the agents that may be targets: vehicles, or all road users (vehicles, pedestrians, cyclists)."""
    allowed = {int(AgentType.VEHICLE)} if vehicles_only else _ROAD_USERS
    return [i for i in range(len(types)) if int(types[i]) in allowed]


def plausible_recording(
    recording: Recording, targets: list[int], policy: BadInputPolicy | str, discards: DiscardCounter, where: str,
    max_abs_coordinate: float = float("inf"),
) -> tuple[Recording, list[int]]:
    """``recording`` without its physically implausible tracks, and the target indices remapped.

    An implausible track raises ``ImplausibleTrackError`` (naming ``where``, the agent, step and values) or, with
    the skip policy, is dropped and counted as ``implausible:<reason>``; a dropped target is no target any more.
    """
    problems = find_implausible(recording, max_abs_coordinate=max_abs_coordinate)
    if not problems:
        return recording, targets
    bad = BadPolicy(policy, discards, "implausible")
    for p in problems:
        bad(ImplausibleTrackError(
            f"{where}: {p.describe(recording)}; the track is not physically possible (swapped or mis-scaled "
            "timestamps, padded states marked valid, corrupt values): fix the file, or set "
            "data.source.on_bad_input=skip to drop such tracks (counted as implausible:<reason>)", p.reason))
    kept, keep = drop_agents(recording, {p.agent for p in problems})
    new_index = {int(old): new for new, old in enumerate(keep)}
    log.warning("%s: dropped %d implausible track(s) (on_bad_input=skip)", where, len(problems))
    return kept, [new_index[t] for t in targets if t in new_index]


class RecordingSource(ABC):
    """Base of the real-data adapters: items per split -> ``load`` -> shared checks -> ``cut``.

    A subclass sets ``name`` (used in messages), ``Config`` (its schema), ``splits`` and ``dt``; its constructor
    takes ``(config=None, /, **options)`` and starts with ``cfg = self.configure(config, options)``. It implements
    ``items`` (what a split holds), ``load`` (one item -> ``(Recording, targets)``, bad input raised as a
    ``BadInputError`` naming file and key, or counted through ``BadPolicy`` where only a part of the item is bad)
    and ``fingerprint``; it may override ``cut`` (default: ``cut_rollouts`` of every target, windows every ``hop``
    steps) and ``describe`` (how an item is named in messages).
    """

    name: ClassVar[str]
    Config: ClassVar[type[SourceConfig]]
    #: errors the skip policy never swallows (e.g. a pickle asking for a forbidden global: a security problem)
    never_skip: ClassVar[tuple[type[BaseException], ...]] = ()
    splits: tuple[str, ...]
    dt: float

    def configure(self, config: SourceConfig | None, options: dict[str, Any]) -> Any:
        """The adapter's config (``config``, or ``Config(**options)``), kept as ``self.config``, with the options
        every source has checked and stored (``shared_options``)."""
        cfg = self.config = options_config(self.Config, config, options, "data.source.")
        self.shared_options(cfg.on_bad_input, cfg.max_abs_coordinate, getattr(cfg, "hop", None),
                            getattr(cfg, "min_target_displacement", 0.0))  # fmt: skip
        return cfg

    def shared_options(self, on_bad_input: BadInputPolicy | str, max_abs_coordinate: float,
                       hop: int | None = None, min_target_displacement: float = 0.0) -> None:  # fmt: skip
        """Check and store the options every source has (see ``SourceConfig``)."""
        self.on_bad_input = bad_input_policy(on_bad_input)
        if not float(max_abs_coordinate) > 0:
            raise DataSourceError(f"data.source.max_abs_coordinate={max_abs_coordinate} must be positive")
        self.max_abs_coordinate = float(max_abs_coordinate)
        if hop is not None and int(hop) < 1:
            raise DataSourceError(f"data.source.hop={hop} must be >= 1 or null")
        self.hop = None if hop is None else int(hop)
        self.min_target_displacement = float(min_target_displacement)
        #: non-discard counts of the split being iterated (reset when ``rollouts`` starts)
        self.stats: Counter = Counter()

    def shared_settings(self) -> dict:
        """The shared options, for ``fingerprint``."""
        return {"on_bad_input": self.on_bad_input.value, "max_abs_coordinate": self.max_abs_coordinate,
                "hop": self.hop, "min_target_displacement": self.min_target_displacement}  # fmt: skip

    # ---- what an adapter implements -----------------------------------------------------------------------
    @abstractmethod
    def items(self, split: str) -> Sequence[Any]:
        """The items (files, folders, scenes) of ``split``, in a fixed order."""

    @abstractmethod
    def load(self, item: Any, discards: DiscardCounter,
             spec: RolloutSpec | None) -> tuple[Recording, list[int]] | None:  # fmt: skip
        """One item as a Recording on the ``dt`` grid and the indices of its target agents; None when the item is
        discarded by a rule of the data set (counted in ``discards`` by reason, e.g. a sequence too short)."""

    @abstractmethod
    def fingerprint(self) -> dict:
        """What, besides the spec, determines the output (keys the cache)."""

    def describe(self, item: Any) -> str:
        """How ``item`` is named in messages (a path by default)."""
        return str(item)

    def cut(self, item: Any, recording: Recording, targets: list[int], spec: RolloutSpec,
            discards: DiscardCounter) -> Iterator[RolloutSample]:  # fmt: skip
        """The rollouts of one checked recording."""
        yield from cut_rollouts(recording, spec, discards, hop=self.hop, targets=targets,
                                min_target_displacement=self.min_target_displacement)  # fmt: skip

    # ---- the shared loop ----------------------------------------------------------------------------------
    def check_split(self, split: str) -> None:
        check_split(split, self.splits, self.name)

    def checked(self, item: Any, discards: DiscardCounter, spec: RolloutSpec | None) -> tuple[Recording, list[int]] | None:
        """``load(item)`` through the shared checks; None when the item was discarded (counted), e.g. by the skip
        policy as ``bad_file:<reason>``."""
        try:
            loaded = self.load(item, discards, spec)
        except self.never_skip:
            raise
        except BadInputError as e:
            if self.on_bad_input is BadInputPolicy.error and "on_bad_input" not in str(e):
                # every bad-input error says what to do: the file's own fix is in the message, this is the other
                e.args = (f"{e}; or set data.source.on_bad_input=skip to drop such input (counted by reason)",)
            BadPolicy(self.on_bad_input, discards, "bad_file")(e)
            log.warning("skipping %s (on_bad_input=skip): %s", self.describe(item), e)
            return None
        if loaded is None:
            return None
        recording, targets = loaded
        recording, targets = plausible_recording(recording, targets, self.on_bad_input, discards, self.describe(item),
                                                 self.max_abs_coordinate)
        recording.validate()
        return recording, targets

    def checked_items(self, split: str, discards: DiscardCounter,
                      spec: RolloutSpec | None) -> Iterator[tuple[Any, Recording, list[int]]]:  # fmt: skip
        """``(item, recording, targets)`` of every item of ``split`` that passes the shared checks and has a target
        (one without is counted as ``no_target_in_scenario``), in item order; resets ``stats``."""
        self.check_split(split)
        self.stats.clear()
        for item in self.items(split):
            loaded = self.checked(item, discards, spec)
            if loaded is None:
                continue
            recording, targets = loaded
            if not targets:
                discards["no_target_in_scenario"] += 1
                continue
            yield item, recording, targets

    def rollouts(self, split: str, spec: RolloutSpec, discards: DiscardCounter, seed: int) -> Iterator[RolloutSample]:
        """Every item's rollouts, in item order (``seed`` unused: the sources are not random; splits have their
        own seeds so that runs with different training seeds share one validation set)."""
        for item, recording, targets in self.checked_items(split, discards, spec):
            yield from self.cut(item, recording, targets, spec, discards)

    def recordings(self, split: str, discards: DiscardCounter | None = None) -> Iterator[Recording]:
        """The checked recordings of ``split`` (for inspection, plots and tests)."""
        self.check_split(split)
        discards = DiscardCounter() if discards is None else discards
        for item in self.items(split):
            loaded = self.checked(item, discards, None)
            if loaded is not None:
                yield loaded[0]
