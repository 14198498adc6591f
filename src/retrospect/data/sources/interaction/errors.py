"""INTERACTION's named errors.

A track file that cannot be read at all (truncated gzip, CSV parse error, wrong encoding) raises the shared
CorruptFileError, one that lacks a column of the official schema MissingColumnError, one with a header and no rows
EmptyFileError, one whose timestamps are not milliseconds BadTimeAxisError, and a map that is no Lanelet2 map of the
location MapMismatchError (all from retrospect.errors); these are INTERACTION's own.
"""

from __future__ import annotations

from retrospect.errors import BadRecordError, DataSourceError, MissingExtraError


class InteractionDataError(DataSourceError):
    """Bad INTERACTION input (a track file or a map)."""


class BadTrackError(InteractionDataError, BadRecordError):
    """A row of a track file is invalid (missing value, absurd coordinate, duplicate frame, ...)."""


class UnknownAgentTypeError(BadTrackError):
    """A row's ``agent_type`` is not one INTERACTION uses."""


class MissingMapError(InteractionDataError):
    """The Lanelet2 map of a location is not where the config says."""


class MapLoadError(InteractionDataError):
    """lanelet2 could not read a map, or is not installed."""


class Lanelet2MissingError(MapLoadError, MissingExtraError):
    """The optional lanelet2 package (extra ``retrospect[interaction]``) is not installed."""
