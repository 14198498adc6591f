"""Named exceptions. Each message says what was wrong, where, and what to do."""


class RetrospectError(Exception):
    """Base class of every error this package raises on purpose."""


class ScenarioValidationError(RetrospectError, ValueError):
    """A Scenario's arrays are inconsistent (shape, dtype, NaN, target index)."""


class BatchValidationError(RetrospectError, ValueError):
    """A RolloutBatch's tensors disagree in shape or dtype."""


class SampleIdError(RetrospectError, ValueError):
    """A rollout sample's id is not ``<scenario>@<start frame>`` (a results or drivers file written by other code)."""


class NothingToTrainError(RetrospectError, ValueError):
    """Training was asked of a system without trainable parameters (a physics predictor and head=none)."""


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


class ConfigValueError(RetrospectError, ValueError):
    """A config option is outside its allowed range, or a configured object (optimizer, scheduler) cannot be built."""


class CheckpointError(RetrospectError):
    """An evaluation checkpoint is missing, unreadable or does not fit the data, or a model needs one and has none."""


class BadInputError(DataSourceError):
    """Bad input of a data source. ``reason`` (a short code) is what the skip policy counts it under."""

    default_reason = "bad_input"

    def __init__(self, message: str, reason: str | None = None) -> None:
        super().__init__(message)
        self.reason = reason or self.default_reason


class BadFileError(BadInputError):
    """A data file is missing, truncated, corrupt or lacks a mandatory key/column; names the file."""

    default_reason = "unreadable"


class CorruptFileError(BadFileError):
    """A data file cannot be read at all (truncated archive, parse error, wrong encoding)."""

    default_reason = "corrupt"


class MissingColumnError(BadFileError):
    """A data file lacks a column (or top-level key) of its schema."""

    default_reason = "missing_column"


class EmptyFileError(BadFileError):
    """A data file has its header (or top-level keys) but no rows."""

    default_reason = "no_rows"


class BadRecordError(BadInputError):
    """A record (track, row, annotation, map feature) of a data file is malformed; names file and key/row."""

    default_reason = "bad_record"


class ImplausibleTrackError(BadRecordError):
    """A track moves in a physically impossible way (speed, jump, acceleration, non-finite values)."""

    default_reason = "implausible"


class BadTimeAxisError(BadFileError):
    """A file's timestamps go back, are not finite, or are not in the unit the schema says."""

    default_reason = "bad_time_axis"


class MapMismatchError(BadFileError):
    """A map loads but cannot be the map of its recordings (no lanes, or none near the tracks)."""

    default_reason = "map_mismatch"


class SplitError(DataSourceError):
    """A split is unknown, or split lists name scenarios that do not exist."""


class UnknownSplitError(SplitError):
    """A split name the source does not provide."""


class MissingExtraError(DataSourceError, ImportError):
    """An optional dependency of a source (an extra such as ``retrospect[nuscenes]``) is not installed."""


class CacheCorruptError(CacheError):
    """A cache array's bytes differ from the checksum in its manifest, or its offsets are out of order/range."""


class StreamingInputError(RetrospectError, ValueError):
    """A frame fed to the streaming predictor is malformed (shapes, non-finite values, duplicate ids, time going
    back), or a map / recording it is given is."""


class StreamingConfigError(RetrospectError, ValueError):
    """A checkpoint or option the streaming predictor cannot run live with (an oracle buffer, no data config)."""


class SubmissionError(RetrospectError, ValueError):
    """A benchmark submission cannot be written as asked: the checkpoint's timing, modes or data do not fit the
    benchmark's format, an id cannot be read from a sample, or a written file does not read back."""


class OfficialCodeError(RetrospectError, RuntimeError):
    """``benchmarks/predictor_speed.py --official-src``: the path is not the ``src/`` of a checkout of the official
    LAformer, or its code does not import or build."""
