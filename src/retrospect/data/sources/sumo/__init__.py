"""SUMO traffic as the embedded default data source: random networks, heterogeneous hidden drivers, fcd ->
rollouts.

Modules: ``network`` (netgenerate), ``demand`` (driver types, randomTrips), ``simulate`` (tool lookup, sumo
runs,
fcd and net readers), ``source`` (the configured ``SumoSource``).
"""

from retrospect.data.sources.sumo.source import CONFIG, SumoSource, SumoSourceConfig

__all__ = ["CONFIG", "SumoSource", "SumoSourceConfig"]
