"""``pepper_mpc.report.spec``: a run's typed settings give the configuration that the same
``--set`` strings give, and print as those strings (the table and metrics.json show them)."""

from __future__ import annotations

import pytest

import pepper_mpc as pm
from pepper_mpc.report import RunSpec, Setting, experiments


@pytest.mark.parametrize(
    "settings",
    [
        (Setting("weights.alpha3", 5e4), Setting("weights.zeta_f", 0.0)),
        (Setting("weights.alpha3", 1e-2),),
        (Setting("sim.kind", "dynamic"),),
        (Setting("controller.model", "one_mass"),),
        (Setting("controller.horizon", 12),),
    ],
)
def test_settings_give_the_config_of_their_set_strings(settings) -> None:
    spec = RunSpec("k", "label", "paper_set1", "sharp_turn", settings)
    by_strings = pm.with_overrides(pm.resolve_preset("paper_set1"), [str(s) for s in settings])
    assert spec.config == by_strings


def test_setting_text_and_checks() -> None:
    assert str(Setting("weights.alpha3", 5e4)) == "weights.alpha3=50000"
    assert str(Setting("weights.alpha3", 1e-2)) == "weights.alpha3=0.01"
    assert str(Setting("sim.kind", "dynamic")) == "sim.kind=dynamic"
    with pytest.raises(ValueError, match="SECTION.NAME"):
        Setting("alpha3", 1.0)
    with pytest.raises(pm.ConfigError, match="weights.zeta_f"):
        Setting("weights.zeta_f", 2.0).applied(pm.resolve_preset("paper_set1"))


def test_every_experiment_is_complete_and_its_run_keys_unique() -> None:
    for quick in (False, True):
        exps = experiments(quick)
        keys = [s.key for e in exps for s in e.runs]
        assert len(keys) == len(set(keys))
        assert len({e.key for e in exps}) == len(exps)
        for exp in exps:
            assert callable(exp.check) and callable(exp.plot) and exp.figure.endswith(".png")
            for spec in exp.runs:
                assert spec.periods() > 1
                assert spec.describe().startswith(spec.preset)
