"""``benchmarks/predictor_speed.py --official-src``: a path that is not the official LAformer's ``src/`` fails before
any timing, with one line saying what is wrong and what to pass. (The official code is not in this repository; the
side-by-side timing itself runs where a checkout is.)"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))

from official_laformer import REQUIRED_FILES, import_official, to_mapping  # noqa: E402

from retrospect.errors import OfficialCodeError  # noqa: E402


def fake_checkout(root: Path, utils_source: str) -> Path:
    """A folder with the official layout whose utils module runs ``utils_source``."""
    src = root / "src"
    for name in REQUIRED_FILES:
        (src / name).parent.mkdir(parents=True, exist_ok=True)
        (src / name).write_text("")
    (src / "utils_files" / "utils.py").write_text(utils_source)
    return root


def test_a_wrong_path_is_named(tmp_path):
    with pytest.raises(OfficialCodeError, match="no such directory; pass the src/ folder of a checkout of https"):
        import_official(tmp_path / "missing")
    with pytest.raises(OfficialCodeError, match=r"not the src/ of the official LAformer, it lacks \['model_main.py'"):
        import_official(tmp_path)
    root = fake_checkout(tmp_path / "LAformer", "import imageio_not_installed_here\n")
    with pytest.raises(OfficialCodeError, match="looks like the checkout itself: pass its src/"):
        import_official(root)


def test_a_missing_package_of_the_official_code_is_named(tmp_path):
    root = fake_checkout(tmp_path / "LAformer", "import imageio_not_installed_here\n")
    with pytest.raises(OfficialCodeError, match="does not import .*pip install imageio_not_installed_here"):
        import_official(root / "src")
    assert str(root / "src") not in sys.path and "utils_files" not in sys.modules  # nothing of it left behind


def test_the_command_fails_in_one_line(tmp_path):
    proc = subprocess.run([sys.executable, str(BENCHMARKS / "predictor_speed.py"), "--official-src", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith("OfficialCodeError: --official-src") and proc.stdout == ""


def test_the_official_inputs_hold_the_same_scene():
    from predictor_speed import PRESETS, make_inputs

    p = PRESETS["nuscenes"]
    x = make_inputs(p, 2)
    m = to_mapping(x, vector_size=32)
    assert len(m) == 2 and m[0]["map_start_polyline_idx"] == p.agents
    spans = m[0]["polyline_spans"]
    assert len(spans) == p.agents + p.lanes and m[0]["matrix"].shape == (p.agents * 5 + p.lanes * 4, 32)
    assert [s.stop - s.start for s in spans[:1] + spans[-1:]] == [p.history_points, p.lane_points - 1]
    first = m[0]["matrix"][spans[0]]  # the target: previous xy, xy, cos, sin, vx, vy
    assert (first[1:, 0:2] == x.agent_history[0, 0, :-1, :2].numpy()).all()
    assert (first[:, 2:8] == x.agent_history[0, 0].numpy()).all()
