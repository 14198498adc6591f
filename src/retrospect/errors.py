"""Named exceptions. Each message says what was wrong, where, and what to do."""


class RetrospectError(Exception):
    """Base class of every error this package raises on purpose."""


class ScenarioValidationError(RetrospectError, ValueError):
    """A Scenario's arrays are inconsistent (shape, dtype, NaN, target index)."""


class BatchValidationError(RetrospectError, ValueError):
    """A RolloutBatch's tensors disagree in shape or dtype."""


class DataSourceError(RetrospectError, RuntimeError):
    """A data source could not produce scenarios (missing files, bad rows, failed simulator)."""


class SimulatorNotFoundError(DataSourceError):
    """The SUMO binaries could not be found."""


class SimulationFailedError(DataSourceError):
    """A SUMO tool exited with an error."""


class NoScenariosError(DataSourceError):
    """A configuration produced zero usable scenarios."""


class CacheError(RetrospectError, RuntimeError):
    """A cache file is missing or corrupt."""
