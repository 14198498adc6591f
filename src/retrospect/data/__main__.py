"""``python -m retrospect.data data=<name>``: build or load the cache, print counts, optionally draw a rollout."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import hydra
from omegaconf import DictConfig

from retrospect.cli_errors import report_named_errors
from retrospect.config.schema import project_root, register_configs
from retrospect.config.validation import validate_config
from retrospect.data.rollout import split_sample_id
from retrospect.errors import DataSourceError

log = logging.getLogger("retrospect.data")
register_configs()


@hydra.main(version_base="1.3", config_path=str(Path(project_root()) / "conf"), config_name="data_cli")
@report_named_errors
def main(cfg: DictConfig) -> None:
    from retrospect.train import build_datamodule

    validate_config(cfg)
    dm = build_datamodule(cfg.data)  # builds the splits its source has (a sample may hold only val)
    if cfg.rebuild:
        root = dm.split_dir("train").parent
        if root.exists():
            shutil.rmtree(root)
    dm.prepare_data()
    dm.setup()
    summary = dm.summary()
    print(json.dumps({"data": cfg.data.name, **summary}, indent=2))
    if cfg.drivers:
        path = write_drivers(dm, Path(cfg.drivers))
        print(f"wrote {path}")
    if cfg.plot:
        from retrospect.viz.plots import plot_rollout

        ds = dm.dataset("val")
        from retrospect.data.batch import collate_rollouts

        batch = collate_rollouts([ds[cfg.plot_index]], dm.spec)
        fig = plot_rollout(batch, 0)
        out = Path(cfg.plot)
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=110, bbox_inches="tight")
        print(f"wrote {out}")


def write_drivers(dm, path: Path) -> Path:
    """The hidden driver of each validation sample's target (SUMO: vType, car-following model, traits) as CSV, one
    row per sample id: what the tables relate the retrospection gain to."""
    import pandas as pd

    drivers = getattr(dm.source, "hidden_drivers", None)
    if drivers is None:
        raise DataSourceError(f"data '{dm.name}': its source has no hidden drivers (the SUMO sources have); drop drivers=")
    table = drivers("val", dm.seed)
    ids = dm.dataset("val").store.source_ids
    agents = [split_sample_id(i)[0] for i in ids]
    missing = sorted(set(agents) - set(table.index))
    if missing:
        raise DataSourceError(f"data '{dm.name}': {len(missing)} validation targets (e.g. {missing[0]}) are not in its "
                              "networks simulated again: the cache was made by other code; rebuild it (rebuild=true)")
    out = table.loc[agents].set_axis(pd.Index(ids, name="source_id"))
    path.parent.mkdir(parents=True, exist_ok=True)
    out.to_csv(path, float_format="%.4f")  # SUMO reads the traits with 4 decimals (demand.py)
    return path


if __name__ == "__main__":
    main()
