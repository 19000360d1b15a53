"""Bad configurations: one-line InputError naming the key (the README's promise about bad input)."""

import pytest

from indihinf.config import load_design_config
from indihinf.errors import InputError


@pytest.mark.parametrize(
    "old, new, expected",
    [
        ("  tau_m_s: 0.018539117538005190", "  tau_m_s: -0.01", "plant.tau_m_s"),
        ("  tau_m_s: 0.018539117538005190", "  tau_m_s: 0", "plant.tau_m_s"),
        ("  tau_m_s: 0.018539117538005190", "  tau_m_s: fast", "plant.tau_m_s"),
        ("  tau_m_s: 0.018539117538005190", "  tau_ms: 0.0185", "tau_ms"),            # mistyped key
        ("eps: 1.0e-4}", "eps: 1.5}", "templates.We.eps"),                              # eps >= 1
        ("We: {Ms: 2.0,", "We: {Ms: -2.0,", "templates.We.Ms"),                          # Ms <= 0
        ("reading: bound}", "reading: limit}", "templates.Wu.reading"),
        ("format_version: 1", "format_version: 7", "format_version"),
        ("    K_angle: 10.7         # 1/s (K_mu)\n", "", "controllers.pd.K_angle"),      # missing key
        ("loop: attitude", "loop: yaw", "loop"),
    ],
)
def test_bad_values_name_the_key(write_config, old, new, expected):
    path = write_config("bad.yaml", old, new)
    with pytest.raises(InputError) as err:
        load_design_config(path)
    assert expected in str(err.value)
    assert "\n" not in str(err.value)


def test_malformed_yaml_gives_line(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("format_version: 1\nplant: [unclosed\n")
    with pytest.raises(InputError, match="malformed YAML at line"):
        load_design_config(path)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        load_design_config(tmp_path / "nope.yaml")


def test_shipped_configs_load():
    from conftest import CONFIGS

    from indihinf.config import load_scenario_config, load_vehicle_config

    designs = [p for p in CONFIGS.rglob("*.yaml") if p.parent.name not in ("scenarios", "vehicles", "sweeps")
               and p.name not in ("identify.yaml", "paper.yaml")]
    assert len(designs) == 4
    from indihinf.config import load_pipeline_config

    paper = load_pipeline_config(CONFIGS / "paper.yaml")
    assert set(paper.designs) == {"simulation/attitude", "simulation/position", "simulation/position-pd-inner",
                                  "experimental/attitude", "experimental/position"}
    assert len(paper.scenarios) == 10 and sum(name.startswith("ablation-") for name in paper.scenarios) == 3
    for path in designs:
        cfg = load_design_config(path)
        assert cfg.discretization.rate_hz == 500.0
    for path in (CONFIGS / "vehicles").glob("*.yaml"):
        # JSBSim bebop.xml; the Fig. 10 ablation's Bebop x4
        assert load_vehicle_config(path).body.mass_kg == (1.524 if path.stem == "bebop-heavy" else 0.381)
    scenarios = sorted(p.stem for p in (CONFIGS / "scenarios").glob("*.yaml"))
    assert len(scenarios) == 8  # the paper's seven and the identification flight
    for name in scenarios:
        cfg = load_scenario_config(CONFIGS / "scenarios" / f"{name}.yaml")
        assert cfg.name == name and cfg.indi.rate_hz == 500.0
