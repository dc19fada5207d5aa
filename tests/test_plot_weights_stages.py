"""scripts/plot_weights_stages.py: the points it plots are the weights files' provenance, in order, and a
file without held-out blocks is refused by name."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "scripts"))
import plot_weights_stages  # noqa: E402


def _weights(path: Path, shapes: int, f1: dict | None) -> Path:
    held = {k: {"means": {"f1": v}} for k, v in (f1 or {}).items()}
    torch.save({"provenance": {"training": {"shapes_seen": shapes}, "heldout": held}}, path)
    return path


def test_points_follow_the_provenance(tmp_path):
    a = _weights(tmp_path / "a.pt", 100, {"64": 0.5, "64_shared_meshes": 0.4, "128": 0.6})
    b = _weights(tmp_path / "b.pt", 300, {"64": 0.7, "64_shared_meshes": 0.5, "128": 0.8})
    out = tmp_path / "plot" / "stages.png"
    plot_weights_stages.main([f"first={a}", f"second={b}", "--out", str(out)])
    assert out.stat().st_size > 0
    pts = json.loads(out.with_suffix(".json").read_text())
    assert list(pts) == ["first", "second"]
    assert pts["second"] == {"shapes_seen": 300, "f1": {"64": 0.7, "64_shared_meshes": 0.5, "128": 0.8}}


def test_a_file_without_heldout_blocks_is_refused(tmp_path):
    a = _weights(tmp_path / "bare.pt", 100, None)
    with pytest.raises(SystemExit, match=r"bare\.pt: its provenance has no held-out blocks"):
        plot_weights_stages.main([f"x={a}", "--out", str(tmp_path / "p.png")])
