"""Tests for fjm_control.io.shaper_params: the parameter file, and the shapers it writes reducing
residual vibration."""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest
import yaml

from fjm_control.core.params import specs
from fjm_control.io.shaper_params import shaper_params_yaml, write_params
from fjm_control.core.shapers import ShaperConfig
from fjm_control.offline.shaper_ranking import rank_shapers, recommended

from identify_cases import residual_rms


# --- parameter file ------------------------------------------------------------------------------

def test_yaml_text_and_round_trip_into_node_config(tmp_path: Path) -> None:
    text = shaper_params_yaml("zvdd", 18.5, 0.05)
    assert text == ("zvdd_shaper:\n  ros__parameters:\n    shaper: zvdd\n    wn: 18.5\n"
                    "    zeta: 0.05\n")
    for name, wn, zeta in (("zvdd", 18.62338256598813, 0.0691502447940349), ("ei", 1e-3, 0.0),
                           ("zv", 1e4, 0.3)):
        path = write_params(tmp_path / "p.yaml", name, wn, zeta, comment="fjm identify\nrun 1")
        doc = yaml.safe_load(path.read_text())
        params = doc["zvdd_shaper"]["ros__parameters"]
        assert isinstance(params["wn"], float) and isinstance(params["zeta"], float)
        cfg = ShaperConfig(**params)
        assert (cfg.shaper, cfg.wn, cfg.zeta) == (name, wn, zeta)
    assert path.read_text().startswith("# fjm identify\n# run 1\n")
    assert set(params) == set(specs(ShaperConfig))


@pytest.mark.parametrize("name, wn, zeta, match", [
    ("zvdd", 0.0, 0.05, "wn"), ("zvdd", 2e4, 0.05, "wn"), ("zvdd", math.nan, 0.05, "wn"),
    ("zvdd", None, 0.05, "wn"), ("zvdd", 18.0, 1.0, "zeta"), ("zvdd", 18.0, -0.01, "zeta"),
    ("zvdd", 18.0, True, "zeta"), ("posicast", 18.0, 0.05, "posicast"), ("ei", 18.0, 0.5, "zeta"),
])
def test_bad_parameters_are_refused_and_nothing_is_written(name, wn, zeta, match,
                                                           tmp_path: Path) -> None:
    path = tmp_path / "shaper.yaml"
    write_params(path, "zvdd", 18.5, 0.05)
    before = path.read_text()
    with pytest.raises(ValueError, match=match):
        write_params(path, name, wn, zeta)
    assert path.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shaper.yaml"]


def test_failed_write_keeps_the_old_file(tmp_path: Path, monkeypatch) -> None:
    path = tmp_path / "shaper.yaml"
    write_params(path, "zvdd", 18.5, 0.05)
    before = path.read_text()

    def broken(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken)
    with pytest.raises(OSError, match="disk full"):
        write_params(path, "zvd", 19.0, 0.02)
    assert path.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shaper.yaml"]
    with pytest.raises(ValueError, match="node"):
        shaper_params_yaml("zvdd", 18.5, 0.05, node="zvdd shaper")


# --- shapers from the estimate reduce residual vibration ----------------------------------------

@pytest.mark.parametrize("prof", ["paper", "srv02"])
def test_written_parameters_reduce_residual_vibration(prof: str, estimates, tmp_path) -> None:
    """Measured rms ratios (shaped / unshaped, alpha after 2 s): paper ZVD 0.09, ZVDD 0.13;
    srv02 ZVD 0.18, ZVDD 0.33."""
    e = estimates[prof]
    ranking = rank_shapers(e.wn, e.zeta, e.wn_std, e.zeta_std)
    best = recommended(ranking)
    assert best.name == "zvd"
    base = residual_rms(prof, None)
    for name in (best.name, "zvdd"):
        path = write_params(tmp_path / f"{name}.yaml", name, e.wn, e.zeta)
        p = yaml.safe_load(path.read_text())["zvdd_shaper"]["ros__parameters"]
        ratio = residual_rms(prof, ShaperConfig(p["shaper"], p["wn"], p["zeta"])) / base
        assert ratio < 0.4, (name, ratio)
