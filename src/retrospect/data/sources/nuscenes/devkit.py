"""The nuScenes devkit (extra ``nuscenes``), imported on first use, without its matplotlib side effect."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from retrospect.errors import MissingExtraError


@contextmanager
def devkit_import() -> Iterator[None]:
    """Around an import of the devkit: nuscenes-devkit <= 1.1.x calls ``plt.style.use('seaborn-whitegrid')`` at
    import, a style matplotlib >= 3.6 removed (and a global side effect we do not want): a no-op meanwhile."""
    import matplotlib.pyplot as plt

    original, plt.style.use = plt.style.use, lambda *args, **kwargs: None
    try:
        yield
    finally:
        plt.style.use = original


def import_devkit() -> dict[str, Any]:
    """The devkit classes the source uses; a missing extra is a named error telling how to install it."""
    try:
        with devkit_import():
            from nuscenes.eval.prediction.splits import get_prediction_challenge_split
            from nuscenes.map_expansion.map_api import NuScenesMap
            from nuscenes.nuscenes import NuScenes
            from nuscenes.prediction import PredictHelper
    except ImportError as e:
        raise MissingExtraError(
            f"the nuScenes source needs the nuScenes devkit ({e}); install it with: pip install retrospect[nuscenes]"
        ) from e
    return {"NuScenes": NuScenes, "PredictHelper": PredictHelper, "NuScenesMap": NuScenesMap,
            "get_prediction_challenge_split": get_prediction_challenge_split}
