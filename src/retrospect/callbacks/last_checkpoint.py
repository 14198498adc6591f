"""``checkpoints/last.ckpt`` at the end of every epoch, improved or not: what a resumed run continues from.

A monitoring ``ModelCheckpoint(save_last=True)`` writes its last.ckpt copy only in the epochs it saves a new best
(Lightning >= 2.5), so after a plateau a resume repeated every epoch since the best one (found on the INTERACTION
baseline: killed after epoch 3, its last.ckpt held epoch 2). Its own class because Lightning keys a callback's state
in the checkpoint by class and settings, which would otherwise be those of the ladder's every-epoch ModelCheckpoint.
"""

from __future__ import annotations

from lightning.pytorch.callbacks import ModelCheckpoint


class LastCheckpoint(ModelCheckpoint):
    def __init__(self, dirpath: str) -> None:
        # no monitor, top 1: the newest epoch; no version counter: a resumed run overwrites last.ckpt (not last-v1)
        super().__init__(dirpath=dirpath, filename="last", save_top_k=1, enable_version_counter=False)
