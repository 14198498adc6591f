"""The nuScenes prediction challenge file: a JSON list of the devkit's ``Prediction`` records, as its ``serialize()``
writes them (``instance``, ``sample``, ``prediction`` (K, 12, 2) global coordinates, ``probabilities`` (K,)), the
list its ``do_inference`` script dumps and its ``compute_metrics`` reads."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from retrospect.data.sources.nuscenes.devkit import devkit_import
from retrospect.errors import MissingExtraError, SubmissionError
from retrospect.submission.benchmarks import BENCHMARKS
from retrospect.submission.forecasts import Forecast, check_read_back


def prediction_class() -> Any:
    """The devkit's ``Prediction``; a missing devkit is a named error telling how to install it."""
    try:
        with devkit_import():  # the devkit's matplotlib side effect, as the nuScenes source imports it
            from nuscenes.eval.prediction.data_classes import Prediction
    except ImportError as e:
        raise MissingExtraError(f"the nuScenes submission needs the nuScenes devkit ({e}); install it with: pip "
                                "install retrospect[nuscenes]") from e  # fmt: skip
    return Prediction


def write(forecasts: Iterable[Forecast], path: Path) -> int:
    """Write the records; returns how many."""
    prediction = prediction_class()
    benchmark, records, seen = BENCHMARKS["nuscenes"], [], set()
    for f in forecasts:
        instance, sample = benchmark.ids(f.source_id)
        if (instance, sample) in seen:
            raise SubmissionError(f"token {instance}_{sample} is predicted twice (sample {f.source_id}); the "
                                  "challenge takes one prediction per token")  # fmt: skip
        seen.add((instance, sample))
        records.append(prediction(instance, sample, f.trajectories, f.probabilities).serialize())
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(records))
    check_read_back(path, len(read(path)), len(records))
    return len(records)


def read(path: Path) -> list[Any]:
    """The file back as the devkit's ``Prediction`` objects (``Prediction.deserialize`` checks each)."""
    prediction = prediction_class()
    return [prediction.deserialize(record) for record in json.loads(Path(path).read_text())]
