"""Keys renamed to the one spelling of m/s² (``_ms2``) still load from an older file, with a
warning naming the new key; giving both names is an error."""
from __future__ import annotations

import logging

import pytest

from pipeline.config import RENAMED_KEYS, load_config
from pipeline.errors import ConfigError


def test_an_old_key_loads_under_its_new_name_with_a_warning(tmp_path, caplog):
    path = tmp_path / "pdr-batch.toml"
    path.write_text("[heading]\nstationary_acc_std_max_m_s2 = 0.25\n")
    with caplog.at_level(logging.WARNING, logger="pdr-batch"):
        cfg = load_config(path)
    assert cfg.heading.stationary_acc_std_max_ms2 == 0.25
    assert "stationary_acc_std_max_m_s2 is now called stationary_acc_std_max_ms2" in caplog.text
    path.write_text("[heading]\nstationary_acc_std_max_m_s2 = 0.25\nstationary_acc_std_max_ms2 = 0.3\n")
    with pytest.raises(ConfigError, match="keep only stationary_acc_std_max_ms2"):
        load_config(path)


def test_every_new_name_exists_and_every_old_one_is_gone():
    cfg = load_config()
    for (section, old), new in RENAMED_KEYS.items():
        params = getattr(cfg, section)
        assert hasattr(params, new) and not hasattr(params, old)


def test_a_steps_key_in_m_per_s2_loads_under_its_ms2_name(tmp_path, caplog):
    path = tmp_path / "pdr-batch.toml"
    path.write_text("[steps]\nmin_peak_height_mps2 = 0.2\nmin_rise_rate_mps3 = 0.7\n")
    with caplog.at_level(logging.WARNING, logger="pdr-batch"):
        cfg = load_config(path)
    assert (cfg.steps.min_peak_height_ms2, cfg.steps.min_rise_rate_ms3) == (0.2, 0.7)
    assert "[steps] min_peak_height_mps2 is now called min_peak_height_ms2" in caplog.text


def test_no_config_key_is_spelled_mps2():
    """One spelling of m/s² in every section: ``_ms2`` (``_ms3`` for m/s³)."""
    cfg = load_config().as_dict()
    assert not [(s, k) for s, keys in cfg.items() if isinstance(keys, dict) for k in keys
                if k.endswith(("_mps2", "_mps3", "_m_s2"))]
