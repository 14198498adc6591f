"""``head=none``: the closed-loop baseline, no retrospection (``_target_: null``: the system builds no head).

It takes the attention heads' options and leaves them unused, so that one command line sets them for a sweep over
heads (``-m head=none,ret_s,ret_c head.dim=128``) and the two-stage recipe's head sizes compose with any head.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Optional

from retrospect.heads.base import AttentionHeadConfig


@dataclass
class NoHeadConfig(AttentionHeadConfig):
    """Schema of ``conf/head/none.yaml`` (stored as ``schema/head/none``)."""

    LABEL: ClassVar[str] = "baseline"
    _target_: Optional[str] = None
    name: str = "none"


CONFIG = NoHeadConfig
