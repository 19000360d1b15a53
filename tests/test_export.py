"""indihinf export: the written numbers, replayed as the autopilot runs them, reproduce the design.

References: the design's own discrete controller in synth.json (Tustin of the continuous controller, written by
``indihinf synth``), and continuous DC gains of the blocks. Tolerances: 1e-5 relative to the peak output for
float32 replays (the acceptance tolerance; float32 rounding of a pole near z = 1 drifts with the sequence's
length, 2 s at 500 Hz here), 1e-9 for double replays (the file keeps 17 digits).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from indihinf.config import load_scenario_config
from indihinf.errors import InputError
from indihinf.export import export_controller, write_export
from indihinf.export.cheader import read_json_controller
from indihinf.export.export import check_inputs, simulate
from indihinf.export.paparazzi import (GUIDANCE_SECTION, INDI_SECTION, STAB_SECTION, cascade_from_defines,
                                       read_fragment)
from indihinf.sim.scenario import run_scenario
from indihinf.synth.synthfile import read_synth_file
from indihinf_cli.main import app

from conftest import SCENARIOS

@pytest.fixture(scope="module")
def designs(attitude_synth_dir, position_synth_dir) -> dict[str, Path]:
    """The attitude and position synth.json of the shipped configs: the test run's shared designs (every test
    that uses them is marked slow)."""
    return {"attitude": attitude_synth_dir / "synth.json", "position": position_synth_dir / "synth.json"}


# the reduced attitude controller of the shipped design (indihinf synth configs/attitude.yaml, summary.md)
K_MU = {"b1": 7.8954253030587465, "b0": 138.46076058890824, "a0": 11.583189872242924}
K_OMEGA = {"b1": 41.54186426433505, "b0": 399.99000932116206, "a0": 0.0008671041565234064}


def _controller_dict(sys, dt: float) -> dict:
    return {"A": np.atleast_2d(sys.A).tolist(), "B": np.atleast_2d(sys.B).tolist(),
            "C": np.atleast_2d(sys.C).tolist(), "D": np.atleast_2d(sys.D).tolist(), "dt": dt,
            "inputs": ["e", "rate"], "outputs": ["nu"]}


@pytest.fixture(scope="module")
def hand(tmp_path_factory) -> Path:
    """A small synth.json made here: pd, the reduced cascade (built by python-control from its blocks,
    discretized by python-control's Tustin) and a full-order entry (for refusals)."""
    import control as ct

    s = ct.tf("s")
    K_mu = (K_MU["b1"] * s + K_MU["b0"]) / (s + K_MU["a0"])
    K_om = (K_OMEGA["b1"] * s + K_OMEGA["b0"]) / (s + K_OMEGA["a0"])
    loop_gain = K_om * K_mu
    K = ct.ss(ct.tf([[loop_gain.num[0][0], (-K_om).num[0][0]]], [[loop_gain.den[0][0], K_om.den[0][0]]]))
    Kd = ct.c2d(K, 1 / 500, "tustin")
    pd = ct.ss([], [], [], [[10.7 * 28.0, -28.0]])
    full = ct.ss(-np.diag([1.0, 2.0, 3.0, 4.0]), np.ones((4, 2)), np.ones((1, 4)), np.zeros((1, 2)))
    full_d = ct.ss(np.diag([0.1, 0.5, 0.9, 0.99]), np.ones((4, 2)), np.ones((1, 4)), np.ones((1, 2)), 1 / 500)
    blocks = {"K_mu": {"type": "first_order", "input": "e"}, "K_Omega": {"type": "first_order",
                                                                         "input": "K_mu - rate"}}
    doc = {"format_version": 1, "kind": "indihinf.synth", "loop": "attitude",
           "config": {"controllers": {"pd": {"K_angle": 10.7, "K_rate": 28.0}, "full": {},
                                      "structured": {"reduced": {"blocks": blocks, "output": "K_Omega"}}},
                      "discretization": {"rate_hz": 500.0}},
           "controllers": {
               "pd": {"structure": "pd", "order": 0, "continuous": _controller_dict(pd, 0.0),
                      "discrete": _controller_dict(pd, 1 / 500)},
               "reduced": {"structure": "structured", "order": 2, "continuous": _controller_dict(K, 0.0),
                           "discrete": _controller_dict(Kd, 1 / 500),
                           "synthesis": {"blocks": {"K_mu": K_MU, "K_Omega": K_OMEGA},
                                         "structure": "K_mu = first_order of (e); K_Omega = first_order of "
                                                      "(K_mu - rate); nu = K_Omega"}},
               "full": {"structure": "full", "order": 4, "continuous": _controller_dict(full, 0.0),
                        "discrete": _controller_dict(full_d, 1 / 500)}}}
    path = tmp_path_factory.mktemp("hand") / "synth.json"
    path.write_text(json.dumps(doc))
    return path


def _sequences(n: int = 1000) -> dict[str, np.ndarray]:
    """(e, rate) inputs: steps on each input alone, and seeded noise on both."""
    k = np.arange(n)
    rng = np.random.default_rng(7)
    zero = np.zeros(n)
    return {"attitude step": np.column_stack([np.where(k >= 5, 0.2, 0.0), zero]),
            "rate step": np.column_stack([zero, np.where(k >= 5, -1.0, 0.0)]),
            "noise": np.column_stack([0.05 * rng.standard_normal(n), 0.5 * rng.standard_normal(n)]),
            "mixed": check_inputs(n)}


def _relative(y, ref) -> float:
    return float(np.max(np.abs(np.asarray(y, dtype=float) - ref)) / np.max(np.abs(ref)))


def _float32_tolerance(cascade, n: int) -> float:
    """1e-5 over the check sequences, plus what the firmware's rounded poles alone add over n samples,
    n |float32(A) - A| / 2 (docs/export.md, "Float32 and long sequences"): an integral action whose pole lies
    within float32's spacing of 1 (a0 of 1e-5 rad/s at 500 Hz is A = 1 - 2e-8, stored as 1.0) is the firmware's
    pole, which no export can change. Where A falls close to its float, this is the plain 1e-5."""
    rounding = max(abs(float(np.float32(b.A)) - b.A) for b in (cascade.outer, cascade.inner))
    return 1e-5 + n * rounding / 2


def _export(tmp_path, synth: Path, name: str, target: str = "paparazzi", **kw) -> str:
    result = export_controller(synth, name, target, **kw)
    out = tmp_path / f"{name}.{target}"
    write_export(result, out)
    return out.read_text()


def _replay_attitude(synth: Path, tmp_path) -> None:
    text = _export(tmp_path, synth, "reduced")
    values = read_fragment(text)[STAB_SECTION[1]]
    assert set(values) == {f"{m}{lvl}" for m in "ABCD" for lvl in "pd"}
    fw = cascade_from_defines(values, error_scale=2.0, dt=1 / 500)
    K = read_synth_file(synth).controller("reduced", "discrete")
    for what, u in _sequences().items():
        ref = simulate(K, u)[:, 0]
        assert _relative(fw.run(u[:, 0], u[:, 1], np.float32).nu, ref) <= _float32_tolerance(fw, len(u)), what
        assert _relative(fw.run(u[:, 0], u[:, 1], np.float64).nu, ref) <= 1e-9, what


def test_fragment_reproduces_the_discrete_controller(hand, tmp_path):
    _replay_attitude(hand, tmp_path)


@pytest.mark.slow
def test_shipped_attitude_design_exports_to_1e_5(designs, tmp_path):
    _replay_attitude(designs["attitude"], tmp_path)


def test_float32_drift_is_the_rounding_of_the_states(hand, tmp_path):
    """Over long sequences the float32 replay drifts: a (near-)integrating state summing an increment each
    sample accumulates rounding like recursive summation, at most N u relative (u = 2^-24; N. J. Higham,
    "Accuracy and Stability of Numerical Algorithms", 2nd ed., eq. 4.4), plus N |float32(A) - A| / 2 from the
    rounded pole. The measured error stays under that bound, and under 1e-5 for 2 s at 500 Hz."""
    fw = cascade_from_defines(read_fragment(_export(tmp_path, hand, "reduced"))[STAB_SECTION[1]], 2.0, 1 / 500)
    K = read_synth_file(hand).controller("reduced", "discrete")
    n = 10000
    u = np.column_stack([np.where(np.arange(n) >= 5, 0.2, 0.0), np.zeros(n)])
    err = _relative(fw.run(u[:, 0], u[:, 1], np.float32).nu, simulate(K, u)[:, 0])
    rounding = max(abs(float(np.float32(b.A)) - b.A) for b in (fw.outer, fw.inner))
    assert err <= n * (2.0 ** -24 + rounding / 2)
    short = _relative(fw.run(u[:1000, 0], u[:1000, 1], np.float32).nu, simulate(K, u[:1000])[:, 0])
    assert short <= 1e-5 and short < err


def test_attitude_block_carries_the_factor_two_of_the_quaternion_error(hand, tmp_path):
    """The outer block's DC gain from q_x is 2 K_mu(0) = 2 b0 / a0 of the designed block; the inner block
    takes the rate error unscaled (DC gain K_Omega(0))."""
    v = read_fragment(_export(tmp_path, hand, "reduced"))[STAB_SECTION[1]]
    assert v["Dp"] + v["Cp"] * v["Bp"] / (1 - v["Ap"]) == pytest.approx(2 * K_MU["b0"] / K_MU["a0"], rel=1e-9)
    assert v["Dd"] + v["Cd"] * v["Bd"] / (1 - v["Ad"]) == pytest.approx(K_OMEGA["b0"] / K_OMEGA["a0"], rel=1e-6)


def test_values_keep_at_least_nine_significant_digits(hand, tmp_path):
    text = _export(tmp_path, hand, "reduced")
    for value in re.findall(r'<define name="[A-Za-z]+" value="([^"]+)"', text):
        mantissa = value.split("e")[0].replace("-", "").replace(".", "")
        assert len(mantissa) >= 9, value


@pytest.mark.slow
def test_position_fragment_flies_x_as_written_and_y_z_as_meant(designs, tmp_path):
    text = _export(tmp_path, designs["position"], "reduced")
    values = read_fragment(text)[GUIDANCE_SECTION[1]]
    assert len(values) == 16
    synth = read_synth_file(designs["position"])
    h = cascade_from_defines(values, 1.0, 1 / 500)
    v = cascade_from_defines(values, 1.0, 1 / 500, suffix="z")
    # the export makes the defect harmless: the position block's B equals the speed block's
    assert values["Bp"] == values["Bd"] != 0.0
    K, Kz = synth.controller("reduced", "discrete"), synth.controller("pd", "discrete")
    for what, u in _sequences().items():
        ref = simulate(K, u)[:, 0]
        x_axis = h.run(u[:, 0], u[:, 1], np.float32, outer_state_gain=values["Bd"]).nu
        assert _relative(x_axis, ref) <= _float32_tolerance(h, len(u)), what
        assert _relative(h.run(u[:, 0], u[:, 1], np.float32).nu, ref) <= _float32_tolerance(h, len(u)), what
        assert _relative(v.run(u[:, 0], u[:, 1], np.float32).nu, simulate(Kz, u)[:, 0]) <= 1e-5, what
    assert "guidance_indi_hinf.c updates the x-axis position state with Bd" in text
    assert (tmp_path / "reduced-guidance-x.png").stat().st_size > 10_000


@pytest.mark.slow
def test_guidance_defect_against_an_independent_closed_loop(designs):
    """The as-meant step response equals python-control's closed loop of the ZOH plant and synth.json's
    discrete controller; as written, a balanced realization changes the x response (Bp != Bd)."""
    import control as ct

    result = export_controller(designs["position"], "reduced", "paparazzi")
    defect = result.guidance_defect
    b = defect.balanced
    assert b.Bp != b.Bd
    assert b.max_difference_m > 0.05 and b.as_written.overshoot_percent > b.as_meant.overshoot_percent + 5
    assert defect.exported.max_difference_m == 0.0
    shown = result.summary()["guidance_defect"]["balanced"]
    assert shown["as_written"]["overshoot_percent"] == b.as_written.overshoot_percent
    assert shown["max_difference_m"] == b.max_difference_m
    doc = json.loads(designs["position"].read_text())
    p, sig = doc["plant"], doc["plant"]["signals"]
    r, ye, yr = sig["w"].index("r"), sig["y"].index("e"), sig["y"].index("rate")
    B = np.column_stack([np.array(p["B1"])[:, r], np.array(p["B2"])[:, 0]])
    C = np.array(p["C2"])[[ye, yr]]
    D = np.column_stack([np.array(p["D21"])[[ye, yr], r], np.zeros(2)])
    G = ct.c2d(ct.ss(np.array(p["A"]), B, C, D, inputs=["r", "nu"], outputs=["e", "rate"]), 1 / 500, "zoh")
    K = read_synth_file(designs["position"]).controller("reduced", "discrete").to_ss()
    loop = ct.interconnect([G, K], inputs=["r"], outputs=["e"])
    t = b.as_meant.t_s
    e = ct.forced_response(loop, T=t, U=np.full(len(t), defect.step_m)).outputs
    np.testing.assert_allclose(b.as_meant.x_m, defect.step_m - np.ravel(e), atol=1e-9)


def test_full_order_controller_refused_in_one_line(hand, tmp_path):
    out = tmp_path / "hinf.xml"
    res = CliRunner().invoke(app, ["export", str(hand), "--controller", "full", "--target",
                                   "paparazzi", "--out", str(out)])
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and "full-order" in lines[0] and "K_Omega(s) [K_mu(s) e - rate]" in lines[0]
    assert not out.exists()


def test_pid_structure_refused(hand, tmp_path):
    doc = json.loads(hand.read_text())
    doc["config"]["controllers"]["structured"]["reduced"]["blocks"]["K_Omega"]["type"] = "pid"
    doc["controllers"]["reduced"]["synthesis"]["structure"] = "K_mu = first_order of (e); K_Omega = pid of " \
                                                              "(K_mu - rate); nu = K_Omega"
    path = tmp_path / "synth.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match="pid of .* accepts only the cascade"):
        export_controller(path, "reduced", "paparazzi")


def test_rate_hz_rediscretizes_from_the_continuous_blocks(hand, tmp_path):
    """At 512 Hz the blocks are Tustin at 512 Hz: their cascade equals Tustin of the whole continuous controller."""
    from indihinf.lti.discretize import tustin

    text = _export(tmp_path, hand, "reduced", rate_hz=512.0)
    fw = cascade_from_defines(read_fragment(text)[STAB_SECTION[1]], 2.0, 1 / 512)
    Kc = read_synth_file(hand).controller("reduced", "continuous")
    d = tustin(Kc.A, Kc.B, Kc.C, Kc.D, 1 / 512)
    u = check_inputs()
    ref = simulate(type(Kc)(d.A, d.B, d.C, d.D, Kc.inputs, Kc.outputs, dt=1 / 512), u)[:, 0]
    assert _relative(fw.run(u[:, 0], u[:, 1], np.float64).nu, ref) <= 1e-9
    assert "at 512 Hz" in text


def test_identified_parameters_in_paparazzi_units(hand, tmp_path):
    """G1 per Paparazzi command = G1 per log unit x command_max / 9600, summed with the mixing signs; G2 per
    sample scales with the rate; ACT_DYN = 1 - exp(-dt / tau_m)."""
    G12 = [[-4.0, 4.0, 4.0, -4.0], [3.0, 3.0, -3.0, -3.0], [0.3, -0.3, 0.3, -0.3], [-0.01] * 4]
    G2 = [[0.0] * 4, [0.0] * 4, [0.1, -0.1, 0.1, -0.1], [0.0] * 4]
    ident = tmp_path / "identified.yaml"
    ident.write_text(yaml.safe_dump({"format_version": 1, "kind": "identified", "tau_m_s": 0.02, "G12": G12,
                                     "G2": G2, "sample_rate_hz": 1000.0, "actuator": "model",
                                     "filter": {"omega_n_rad_s": 50.0, "zeta": 0.55}}))
    text = _export(tmp_path, hand, "reduced", identified=ident, command_max=1.0)
    v = read_fragment(text)[INDI_SECTION[1]]
    scale = 1.0 / 9600
    assert v["G1_P"] == pytest.approx(16.0 * scale, rel=1e-12)
    assert v["G1_Q"] == pytest.approx(12.0 * scale, rel=1e-12)
    assert v["G1_R"] == pytest.approx(4 * 0.2 * scale, rel=1e-12)         # G1 = G12 - G2 on the yaw row
    assert v["G2_R"] == pytest.approx(4 * 0.1 * scale * 500 / 1000, rel=1e-12)
    assert v["ACT_DYN_P"] == pytest.approx(1 - np.exp(-1 / (500 * 0.02)), rel=1e-12)
    assert v["FILT_OMEGA"] == 50.0 and v["FILT_ZETA"] == 0.55
    assert v["REF_RATE_R"] == 28.0 and v["REF_ERR_R"] == pytest.approx(2 * 10.7 * 28.0)


def _header_arrays(text: str, prefix: str) -> dict[str, np.ndarray]:
    """The float arrays of an exported header, as a C compiler reads them (float32)."""
    out = {}
    for name, body in re.findall(rf"static const float {prefix}_(\w+)\[[^=]*= (\{{.*?\}});\n", text):
        rows = re.findall(r"\{([^{}]*)\}", body)
        out[name] = np.array([[float(v.rstrip("f")) for v in row.split(",")] for row in rows], dtype=np.float32)
    return out


def test_c_header_reproduces_its_test_vector(hand, tmp_path):
    """The header's numbers replayed in numpy float32 give its test vector; where the machine has a C compiler
    (cc -std=c99 -pedantic -Werror), the compiled step function gives it too."""
    from indihinf.export.cheader import Float32Controller

    for name in ("full", "reduced", "pd"):
        header = tmp_path / f"{name}.h"
        write_export(export_controller(hand, name, "c-header"), header)
        text = header.read_text()
        arr = _header_arrays(text, name)
        nx = int(re.search(rf"#define {name.upper()}_NX (\d+)", text).group(1))
        K32 = Float32Controller(arr["A"][:nx, :nx], arr["B"][:nx], arr["C"][:, :nx], arr["D"], ("e", "rate"),
                                ("nu",), 1 / 500)
        np.testing.assert_array_equal(K32.run(arr["test_u"]), arr["test_y"])
        if shutil.which("cc") is None:
            continue
        main = tmp_path / f"main_{name}.c"
        main.write_text(f"""#include <stdio.h>
#include <math.h>
#include "{name}.h"
int main(void) {{
  {name}_state s; {name}_init(&s);
  double worst = 0.0, peak = 0.0;
  for (int k = 0; k < {name.upper()}_TEST_N; k++) {{
    float y[{name.upper()}_NY];
    {name}_step(&s, {name}_test_u[k], y);
    double d = fabs((double)y[0] - (double){name}_test_y[k][0]);
    if (d > worst) worst = d;
    if (fabs((double){name}_test_y[k][0]) > peak) peak = fabs((double){name}_test_y[k][0]);
  }}
  printf("%.9e\\n", worst / peak);
  return 0;
}}
""")
        exe = tmp_path / f"run_{name}"
        subprocess.run(["cc", "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off",
                        "-o", str(exe), str(main), "-lm"], check=True, cwd=tmp_path)
        worst = float(subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout)
        assert worst <= 1e-6, name  # the compiled arithmetic is the numpy float32 replay's


def test_json_export_replays_against_the_discrete_controller(hand, tmp_path):
    text = _export(tmp_path, hand, "reduced", target="json")
    doc = json.loads(text)
    K32 = read_json_controller(text)
    K = read_synth_file(hand).controller("reduced", "discrete")
    u = np.array(doc["test_vector"]["u"])
    np.testing.assert_allclose(K32.run(u), np.array(doc["test_vector"]["y"]), rtol=1e-6, atol=1e-6)
    for what, seq in _sequences(500).items():
        assert _relative(K32.run(seq)[:, 0], simulate(K, seq)[:, 0]) <= 1e-5, what


def test_bad_requests_name_the_option(hand, tmp_path):
    with pytest.raises(InputError, match="--target 'px4': choose one of paparazzi, c-header, json"):
        export_controller(hand, "reduced", "px4")
    with pytest.raises(InputError, match="--vertical is for position designs"):
        export_controller(hand, "reduced", "paparazzi", vertical="reduced")
    with pytest.raises(InputError, match="'nope' is not a controller"):
        export_controller(hand, "nope", "json")
    with pytest.raises(InputError, match="does not exist"):
        export_controller(tmp_path / "missing.json", "reduced", "json")


@pytest.mark.slow
def test_flight_with_exported_blocks_equals_flight_with_synth_json(designs, tmp_path):
    """attitude-input-disturbance, shortened to its first disturbance: the reduced controller flown from
    synth.json and from a copy whose discrete controller is rebuilt from the exported fragment."""
    text = _export(tmp_path, designs["attitude"], "reduced")
    fw = cascade_from_defines(read_fragment(text)[STAB_SECTION[1]], 2.0, 1 / 500)
    doc = json.loads(designs["attitude"].read_text())
    doc["controllers"]["reduced"]["discrete"] = fw.to_controller().to_dict()
    copy = tmp_path / "exported" / "synth.json"
    copy.parent.mkdir()
    copy.write_text(json.dumps(doc))
    path = SCENARIOS / "attitude-input-disturbance.yaml"
    flights = {}
    for label, synth in (("synth.json", designs["attitude"]), ("exported", copy)):
        cfg = load_scenario_config(path, {"synth": {"attitude": str(synth)}, "controllers": ["pd", "reduced"],
                                          "duration_s": 3.5, "disturbances": [{"kind": "attitude_input",
                                                                               "start_s": 1.0, "end_s": 3.0,
                                                                               "value": [20.0, 0.0, 0.0]}]})
        flights[label] = run_scenario(cfg, path).flights["reduced"]
    a, b = flights["synth.json"], flights["exported"]
    phi = a.channel("phi")
    assert np.max(np.abs(phi)) > 1e-3                       # the disturbance moved the vehicle
    np.testing.assert_allclose(b.channel("phi"), phi, rtol=0, atol=1e-9 * np.max(np.abs(phi)))
    assert b.metrics["peak_deviation"] == pytest.approx(a.metrics["peak_deviation"], rel=1e-8)
