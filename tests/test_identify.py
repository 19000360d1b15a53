"""``indihinf identify``: G12 and tau_m from flight logs (paper Sec. V-A, eqs. 22-24).

References: (1) the exact linear generator ``indihinf.identify.synthetic`` (known G1, G2, tau_m, delay; its G2
is the continuous rotor-inertia term, so the yaw row is matched to the model only up to sampling); (2) the
nonlinear simulator flying configs/scenarios/identification-flight.yaml in closed loop with the sensor noise
of configs/vehicles/bebop.yaml (gyro 0.003 rad/s, accelerometer 0.05 m/s^2 per 500 Hz sample), whose true
hover G12 and tau_m are in metrics.json (controller_model). Errors of G12 are relative Frobenius norms.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import CONFIGS, resolved_scenario
from hypothesis import given, settings
from hypothesis import strategies as st
from indihinf_cli.main import app
from typer.testing import CliRunner

from indihinf.config import load_design_config, load_identify_config
from indihinf.config.identification import DEFAULT
from indihinf.errors import InputError
from indihinf.identify.log import read_log
from indihinf.identify.method import identify
from indihinf.identify.synthetic import generate

runner = CliRunner()


def rel_err(a, b) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(b))


@pytest.fixture(scope="module")
def synthetic_csv(tmp_path_factory):
    """60 s at 500 Hz, 3-sample (6 ms) command delay, Bebop-like effectiveness, realistic sensor noise."""
    gen = generate(duration_s=60.0, delay_samples=3, seed=1)
    return gen, gen.write_csv(tmp_path_factory.mktemp("syn") / "log.csv")


def _identify(path, **options):
    cfg = DEFAULT.model_copy(update=options) if options else DEFAULT
    return identify(read_log(path), cfg)


# ---- the method against exact data ---------------------------------------------------------------------------

def test_recovers_tau_delay_and_G12_of_the_linear_generator(synthetic_csv):
    """Measured: tau_m +0.05 %, delay 6.000 ms, G12 0.12 %; bounds leave room for other noise seeds."""
    gen, path = synthetic_csv
    r = _identify(path)
    assert r.fit.tau_m_s == pytest.approx(gen.tau_m_s, rel=0.01)
    assert r.fit.delay_s == pytest.approx(gen.delay_s, abs=0.2e-3)
    assert rel_err(r.fit.G12, gen.G12) < 0.01
    for row in (0, 1, 3):  # the rows without G2 are exact up to noise
        assert rel_err(r.fit.G12[row], gen.G12[row]) < 0.02
    assert rel_err(r.fit.G2[2], gen.G2[2]) < 0.02
    # the statistical interval covers the truth where the model is exact (tau_m: 4 standard errors)
    assert abs(r.fit.tau_m_s - gen.tau_m_s) < 4 * r.tau_m_se_s
    # 6 ms against 18.5 ms: the design configs, which take tau_m only, are told
    assert len(r.warnings) == 1 and "command delay (6 ms) is not small against tau_m" in r.warnings[0]


def test_an_ignored_delay_biases_tau_m_upwards(synthetic_csv):
    """With delay_max_s = 0 the 6 ms delay is absorbed by a longer time constant
    (measured: +47 %)."""
    gen, path = synthetic_csv
    r = _identify(path, delay_max_s=0.0)
    assert r.fit.tau_m_s > gen.tau_m_s * 1.3
    assert r.fit.delay_s == 0.0


def test_the_search_is_global_over_the_bounds(tmp_path):
    """A slow motor (the paper's experimental 1/25.65 s) with 10 ms delay, far from the 20 ms datasheet start:
    the grid over (tau_m, delay) finds it."""
    gen = generate(duration_s=30.0, tau_m_s=1 / 25.65, delay_samples=5, seed=2)
    r = _identify(gen.write_csv(tmp_path / "slow.csv"))
    assert r.fit.tau_m_s == pytest.approx(gen.tau_m_s, rel=0.01)
    assert r.fit.delay_s == pytest.approx(0.010, abs=0.2e-3)
    assert rel_err(r.fit.G12, gen.G12) < 0.01


def test_without_G2_the_yaw_row_is_G1_alone(synthetic_csv):
    """The paper's simplified eq. (22) (g2: off): the yaw row of G12 misses the rotor-inertia term, and its fit
    collapses; roll, pitch and thrust rows are unaffected."""
    gen, path = synthetic_csv
    full, paper = _identify(path), _identify(path, g2="off")
    assert rel_err(paper.fit.G12[2], gen.G12[2]) > 0.9
    assert paper.fit_percent[2] < 20 < 70 < full.fit_percent[2]
    assert rel_err(paper.fit.G12[0], gen.G12[0]) < 0.02


@settings(max_examples=5, deadline=None)
@given(scale=st.floats(min_value=1e-3, max_value=1e3))
def test_scaling_the_commands_scales_G12_inversely(scale, tmp_path_factory):
    """A change of command unit (e.g. normalized throttle to PWM us) divides G12 by its factor; tau_m and the
    fit do not change (to rounding: the CSV carries 10 significant digits)."""
    base = generate(duration_s=8.0, seed=3)
    scaled = generate(duration_s=8.0, seed=3, command_scale=scale)
    d = tmp_path_factory.mktemp("scale")
    a = _identify(base.write_csv(d / "a.csv"))
    b = _identify(scaled.write_csv(d / "b.csv"))
    assert b.fit.tau_m_s == pytest.approx(a.fit.tau_m_s, rel=1e-5)
    assert np.allclose(b.fit.G12 * scale, a.fit.G12, rtol=1e-4, atol=0)
    assert np.allclose(b.fit_percent, a.fit_percent, atol=1e-3)


@pytest.mark.slow
def test_measured_rotor_speeds_replace_the_actuator_model(tmp_path):
    """With rpm1..rpm4 (here 0.1047 x the command-unit rotor state + 50, noisy), tau_m comes from the rotor
    speeds against the commands, and G12 is per rpm unit."""
    gen = generate(duration_s=30.0, delay_samples=2, seed=4, rpm_noise=2.0)
    path = gen.write_csv(tmp_path / "rpm.csv", with_rpm=True, rpm_gain=0.1047, rpm_offset=50.0)
    r = _identify(path)
    assert r.actuator == "rpm"
    assert r.fit.tau_m_s == pytest.approx(gen.tau_m_s, rel=0.02)
    # the command delay comes from the rotor model; the telemetry here is not late, so the rpm lag is ~0
    assert r.command_delay_s == pytest.approx(gen.delay_s, abs=0.3e-3)
    assert r.rpm_lag_s == pytest.approx(0.0, abs=0.3e-3)
    assert rel_err(r.fit.G12[:2], gen.G12[:2] / 0.1047) < 0.02
    # both ways: the command fit runs as well, and agrees on tau_m (no disagreement warning)
    assert r.other_way.tau_m_s == pytest.approx(gen.tau_m_s, rel=0.02)
    assert not any("disagrees" in w for w in r.warnings)


@pytest.mark.slow
def test_late_rotor_speed_telemetry_is_a_lag_not_a_command_delay(tmp_path):
    """Rotor speeds logged 4 samples (8 ms) after the IMU: the lag is estimated on its own, the command delay
    and G12 stay those of the truth (a lag absorbed into the delay would bias both)."""
    gen = generate(duration_s=30.0, delay_samples=2, seed=4, rpm_noise=2.0)
    late = np.vstack([np.repeat(gen.rotor_speeds[:1], 4, axis=0), gen.rotor_speeds[:-4]])
    path = dataclasses.replace(gen, rotor_speeds=late).write_csv(tmp_path / "late.csv", with_rpm=True)
    r = _identify(path)
    assert r.rpm_lag_s == pytest.approx(4 * 0.002, abs=0.3e-3)
    assert r.command_delay_s == pytest.approx(gen.delay_s, abs=0.3e-3)
    assert r.fit.tau_m_s == pytest.approx(gen.tau_m_s, rel=0.02)
    assert rel_err(r.fit.G12[:2], gen.G12[:2]) < 0.02


def test_dropped_nan_rows_split_the_log_into_segments(tmp_path):
    gen = generate(duration_s=20.0, seed=5)
    path = gen.write_csv(tmp_path / "log.csv")
    lines = path.read_text().splitlines()
    lines[4000] = ",".join(["nan" if i == 2 else f for i, f in enumerate(lines[4000].split(","))])
    path.write_text("\n".join(lines) + "\n")
    log = read_log(path, drop_nan=True)
    assert log.segments == ((0, 3999), (4000, 10000)) and log.rows_dropped == 1  # line 4000 = data row 3999
    r = identify(log, DEFAULT)
    assert rel_err(r.fit.G12, gen.G12) < 0.02


def test_time_window_and_resampling(tmp_path):
    gen = generate(duration_s=20.0, seed=6)
    path = gen.write_csv(tmp_path / "log.csv")
    log = read_log(path, 5.0, 15.0)
    assert log.window_s == pytest.approx((5.0, 15.0))
    # jitter of 30 % on every other stamp: refused, then interpolated onto the mean period
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    table[1::2, 0] += 0.3 * 0.002
    np.savetxt(tmp_path / "jitter.csv", table, delimiter=",", header=path.read_text().splitlines()[0],
               comments="")
    with pytest.raises(InputError, match="irregular sampling"):
        read_log(tmp_path / "jitter.csv")
    resampled = read_log(tmp_path / "jitter.csv", resample=True)
    assert resampled.resampled and resampled.sample_time_s == pytest.approx(0.002, rel=1e-3)
    assert rel_err(identify(resampled, DEFAULT).fit.G12, gen.G12) < 0.05


def test_resampling_splits_at_a_gap_instead_of_bridging_it(tmp_path):
    """A 1 s dropout: the grid keeps the 500 Hz period of the regular steps and the log is split there."""
    gen = generate(duration_s=20.0, seed=6)
    table = np.loadtxt(gen.write_csv(tmp_path / "log.csv"), delimiter=",", skiprows=1)
    gap = table[(table[:, 0] < 8.0) | (table[:, 0] >= 9.0)]
    np.savetxt(tmp_path / "gap.csv", gap, delimiter=",", header="t,p,q,r,az,u1,u2,u3,u4", comments="")
    log = read_log(tmp_path / "gap.csv", resample=True)
    assert log.sample_time_s == pytest.approx(0.002, rel=1e-6)
    assert len(log.segments) == 2 and log.rows_dropped == pytest.approx(500, abs=2)
    # the window is applied first: a window without the gap needs no resampling
    assert not read_log(tmp_path / "gap.csv", 9.0, None).resampled


def test_fractional_delay_matches_a_finely_simulated_actuator():
    """_apply_actuator against the continuous first-order motor with held, delayed commands, solved exactly on a
    grid of 1000 substeps per sample (delays on that grid); agreement to rounding (a linearly interpolated
    delay would be off by about 1e-3)."""
    from scipy.signal import lfilter

    from indihinf.identify.method import _apply_actuator

    T, tau, sub = 0.002, 0.0185, 1000
    u = np.random.default_rng(0).standard_normal(200)
    a = np.exp(-T / sub / tau)
    for delay in (0.0, 0.0007, 0.002, 0.0033, 0.0061):
        held = np.repeat(u, sub)
        shift = int(round(delay / (T / sub)))
        delayed = np.concatenate([np.zeros(shift), held[:held.size - shift]])
        exact = lfilter([0.0, 1 - a], [1.0, -a], delayed)[::sub]  # exact for inputs constant over a substep
        assert np.max(np.abs(_apply_actuator(u[None, :], tau, delay, T)[0] - exact)) < 1e-9, delay


# ---- round trip through the simulator (acceptance) ----------------------------------------------------------

@pytest.fixture(scope="module")
def flight_log(synth_dirs, tmp_path_factory):
    """The identification flight in closed loop (PD, noise of bebop.yaml), with its onboard-style log."""
    tmp = tmp_path_factory.mktemp("idflight")
    doc = resolved_scenario("identification-flight", synth_dirs)
    path = tmp / "identification-flight.yaml"
    path.write_text(yaml.safe_dump(doc))
    result = runner.invoke(app, ["simulate", str(path), "--out", str(tmp / "sim"), "--log", str(tmp / "log.csv")])
    assert result.exit_code == 0, result.output
    import json

    model = json.loads((tmp / "sim" / "metrics.json").read_text())["controller_model"]
    return tmp / "log.csv", np.array(model["G12_truth"]), model["tau_m_truth_s"], tmp


@pytest.mark.slow
def test_round_trip_through_the_simulator_recovers_tau_m_and_G12(flight_log, tmp_path):
    """Acceptance: within 5 %, closed loop, realistic noise. Measured: tau_m -0.13 %, G12 0.13 % (rows p, q, r
    within 0.4 %; the a_z row 6 %, where unmodelled thrust nonlinearity of the manoeuvres dominates)."""
    log, G12, tau, _ = flight_log
    out = tmp_path / "id"
    result = runner.invoke(app, ["identify", str(log), "--out", str(out)])
    assert result.exit_code == 0, result.output
    doc = yaml.safe_load((out / "identified.yaml").read_text())
    assert doc["tau_m_s"] == pytest.approx(tau, rel=0.05)
    assert rel_err(doc["G12"], G12) < 0.05
    for row in range(3):
        assert rel_err(doc["G12"][row], G12[row]) < 0.02
    # the a_z row is judged like p, q, r: its fit (about 44 %, thrust nonlinearity and accelerometer noise) is
    # below min_fit_percent, and that is the only warning
    assert doc["fit_percent"]["p_dot"] > 90 and doc["fit_percent"]["a_z"] < 50
    assert len(doc["warnings"]) == 1 and "a_z" in doc["warnings"][0] and "p_dot" not in doc["warnings"][0]
    import hashlib

    assert doc["source"]["sha256"] == hashlib.sha256(log.read_bytes()).hexdigest() and doc["sample_rate_hz"] == 500.0
    assert (out / "fit.png").stat().st_size > 10_000 and (out / "residual_spectrum.png").stat().st_size > 10_000


@pytest.mark.slow
def test_identified_file_feeds_synth_and_simulate(flight_log, tmp_path):
    """log -> identify -> a design config and a scenario referencing identified.yaml."""
    log, G12, tau, tmp = flight_log
    out = tmp_path / "id"
    assert runner.invoke(app, ["identify", str(log), "--out", str(out)]).exit_code == 0
    ident = yaml.safe_load((out / "identified.yaml").read_text())

    text = (CONFIGS / "attitude.yaml").read_text()
    old = next(line for line in text.splitlines() if line.strip().startswith("tau_m_s:"))
    design = tmp_path / "attitude.yaml"
    design.write_text(text.replace(old, f"  identified: {out / 'identified.yaml'}", 1))
    assert load_design_config(design).plant.tau_m_s == ident["tau_m_s"]
    both = tmp_path / "both.yaml"
    both.write_text(text.replace(old, old + f"\n  identified: {out / 'identified.yaml'}", 1))
    result = runner.invoke(app, ["synth", str(both), "--out", str(tmp_path / "s")])
    assert result.exit_code == 2 and "exactly one of plant.tau_m_s" in result.output

    doc = yaml.safe_load((tmp / "identification-flight.yaml").read_text())
    doc.update(duration_s=4.0, reference={})
    doc["metrics"]["windows"] = [[0.5, 4.0]]
    doc["indi"] = {"model": {"identified": str(out / "identified.yaml")}}
    scenario = tmp_path / "hover.yaml"
    scenario.write_text(yaml.safe_dump(doc))
    result = runner.invoke(app, ["simulate", str(scenario), "--out", str(tmp_path / "sim")])
    assert result.exit_code == 0, result.output
    import json

    model = json.loads((tmp_path / "sim" / "metrics.json").read_text())["controller_model"]
    assert model["tau_m_s"] == ident["tau_m_s"]
    assert np.allclose(model["G12"], ident["G12"], rtol=1e-9)


@pytest.mark.slow
def test_a_hover_only_log_is_flagged_as_poorly_excited(synth_dirs, tmp_path):
    doc = resolved_scenario("identification-flight", synth_dirs)
    doc.update(duration_s=12.0, reference={})
    doc["metrics"]["windows"] = [[0.5, 12.0]]
    path = tmp_path / "hover.yaml"
    path.write_text(yaml.safe_dump(doc))
    assert runner.invoke(app, ["simulate", str(path), "--out", str(tmp_path / "sim"),
                               "--log", str(tmp_path / "log.csv")]).exit_code == 0
    result = runner.invoke(app, ["identify", str(tmp_path / "log.csv"), "--out", str(tmp_path / "id")])
    assert result.exit_code == 0
    assert "warning: poorly excited log" in result.output
    assert "poorly excited" in yaml.safe_load((tmp_path / "id" / "identified.yaml").read_text())["warnings"][0]


# ---- bad input: one line, exit code 2, nothing written --------------------------------------------------------

def _bad(tmp_path, text: str | None = None, *extra, table=None):
    path = tmp_path / "bad.csv"
    if table is not None:
        header, rows = table
        text = header + "\n" + "\n".join(",".join(f"{v:.10g}" for v in row) for row in rows) + "\n"
    path.write_text(text)
    out = tmp_path / "out"
    result = runner.invoke(app, ["identify", str(path), "--out", str(out), *extra])
    assert result.exit_code == 2, result.output
    assert not out.exists()
    assert len(result.output.strip().splitlines()) == 1 and "Traceback" not in result.output
    return result.output


def _table(seconds: float = 6.0, seed: int = 7):
    gen = generate(duration_s=seconds, seed=seed)
    rows = np.column_stack([gen.t, gen.rates, gen.az, gen.commands])
    return "t,p,q,r,az,u1,u2,u3,u4", rows


def test_empty_file(tmp_path):
    assert "empty file" in _bad(tmp_path, "")


def test_header_only(tmp_path):
    assert "no data rows" in _bad(tmp_path, "t,p,q,r,az,u1,u2,u3,u4\n")


def test_missing_columns_are_named(tmp_path):
    header, rows = _table()
    msg = _bad(tmp_path, table=(header.replace(",az", ",acc_z").replace(",u4", ",m4"), rows))
    assert "missing column(s) az, u4" in msg


def test_a_non_number_names_row_and_column(tmp_path):
    header, rows = _table()
    text = header + "\n" + "\n".join(",".join(f"{v:.10g}" for v in row) for row in rows)
    lines = text.splitlines()
    fields = lines[10].split(",")
    fields[2] = "abc"  # column q of file line 11
    lines[10] = ",".join(fields)
    msg = _bad(tmp_path, "\n".join(lines))
    assert "row 11, column 'q': 'abc' is not a number" in msg


@pytest.mark.slow
def test_nan_rows_are_located_and_can_be_dropped(tmp_path):
    header, rows = _table()
    rows[100, 5] = np.nan
    msg = _bad(tmp_path, table=(header, rows))
    assert "row 102" in msg and "column u1" in msg and "--drop-nan" in msg
    out = tmp_path / "ok"
    result = runner.invoke(app, ["identify", str(tmp_path / "bad.csv"), "--out", str(out), "--drop-nan"])
    assert result.exit_code == 0, result.output


def test_non_monotonic_time_names_the_rows(tmp_path):
    header, rows = _table()
    rows[50, 0] = rows[48, 0]
    assert "column 't' must increase; row 52" in _bad(tmp_path, table=(header, rows))


def test_irregular_sampling_names_the_stamps(tmp_path):
    header, rows = _table()
    rows[300:, 0] += 0.004
    msg = _bad(tmp_path, table=(header, rows))
    assert "irregular sampling" in msg and "0.598 s -> 0.604 s" in msg and "--resample" in msg


def test_too_short(tmp_path):
    assert "too short" in _bad(tmp_path, table=_table(seconds=2.0))


def test_unexcited_log(tmp_path):
    header, rows = _table()
    rows[:, 7] = 4148.0
    assert "column 'u3' does not change" in _bad(tmp_path, table=(header, rows))


def test_motors_moving_as_one_are_not_excited(tmp_path):
    """Only collective thrust (all four commands equal): G12 cannot be separated per motor."""
    header, rows = _table()
    rows[:, 6:9] = rows[:, 5:6]
    assert "not excited" in _bad(tmp_path, table=(header, rows))


def test_a_bom_quoted_names_extra_text_columns_and_blank_lines_are_read(tmp_path):
    """What spreadsheets and loggers write: a UTF-8 BOM, quoted header names, a text column (ignored), blank
    lines (row numbers in messages stay the file's)."""
    header, rows = _table()
    lines = ['\ufeff"' + '","'.join(header.split(",")) + '","mode"'] + \
        [",".join(f"{v:.10g}" for v in row) + ",MANUAL" for row in rows]
    lines.insert(1, "")
    path = tmp_path / "log.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    assert read_log(path).rows_read == len(rows)
    lines[12] = lines[12].replace(lines[12].split(",")[2], "abc", 1)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(InputError, match="row 13, column 'q': 'abc' is not a number"):
        read_log(path)


@pytest.mark.parametrize("fmt", ["%.10g", "%.6e", "%.3f", "%.15g", "%d"])
def test_the_fast_csv_parse_equals_the_general_one_to_the_bit(fmt, tmp_path, monkeypatch):
    """Plain decimals are parsed by a compiled reader (exact: at most 2^53 in the digits and a power of ten up
    to 22 make one correctly rounded operation); reference: numpy's loadtxt, the general path's parser. A
    spy checks the compiled reader did read the file (else this would compare loadtxt with itself)."""
    from indihinf.identify.readers import csv as reader

    rng = np.random.default_rng(11)
    table = rng.choice([-1, 1], (400, 9)) * rng.uniform(1, 10, (400, 9)) * 10.0 ** rng.integers(-6, 7, (400, 9))
    table[:, 0] = np.arange(400) * 0.002
    table[:, 5:] = 4000 + 300 * rng.standard_normal((400, 4))
    table[3, 1], table[4, 2] = -0.0, 0.0
    path = tmp_path / "log.csv"
    np.savetxt(path, table, fmt=fmt, delimiter=",", header="t,p,q,r,az,u1,u2,u3,u4", comments="")
    parsed = []
    fast = reader._parse_plain
    monkeypatch.setattr(reader, "_parse_plain", lambda *a: (lambda r: parsed.append(r[1]) or r)(fast(*a)))
    ch = reader.read_csv(path)
    assert parsed == [True]
    expected = np.loadtxt(path, delimiter=",", skiprows=1)
    got = np.column_stack([ch.t, ch.rates, ch.az, ch.commands])
    assert got.tobytes() == expected.tobytes() and ch.rows.tolist() == list(range(2, 402))


def test_duplicated_and_partial_columns(tmp_path):
    header, rows = _table()
    assert "column(s) p appear more than once" in _bad(tmp_path, table=(header + ",p", np.column_stack([rows,
                                                                                                       rows[:, 1]])))
    msg = _bad(tmp_path, table=(header + ",rpm1,rpm2", np.column_stack([rows, rows[:, 5:7]])))
    assert "rpm1, rpm2 present but rpm3, rpm4 missing" in msg


def test_a_column_nan_everywhere_is_named(tmp_path):
    header, rows = _table()
    rows[:, 5] = np.nan
    assert "column u1 is NaN or inf in every row" in _bad(tmp_path, None, "--drop-nan", table=(header, rows))


def test_an_absurd_value_is_located(tmp_path):
    header, rows = _table()
    rows[1234, 5] = 1e200
    assert "column 'u1' has 1e+200 at t = 2.468 s" in _bad(tmp_path, table=(header, rows))


def test_time_in_milliseconds(tmp_path):
    header, rows = _table()
    rows[:, 0] *= 1000
    assert "is t in ms or us?" in _bad(tmp_path, table=(header, rows))


def test_out_that_is_a_file(tmp_path):
    header, rows = _table()
    path = tmp_path / "log.csv"
    path.write_text(header + "\n" + "\n".join(",".join(f"{v:.10g}" for v in row) for row in rows) + "\n")
    result = runner.invoke(app, ["identify", str(path), "--out", str(path)])
    assert result.exit_code == 2 and "is a file, not a folder" in result.output


def test_rates_in_deg_per_s(tmp_path):
    header, rows = _table()
    rows[:, 1:4] *= 180 / np.pi * 50
    assert "deg/s" in _bad(tmp_path, table=(header, rows))


@pytest.mark.parametrize("transform, hint", [(lambda az: -az, "positive up: negate it"),
                                             (lambda az: az / 9.81, "in g?")])
def test_accelerometer_units_and_sign(tmp_path, transform, hint):
    header, rows = _table()
    rows[:, 4] = transform(rows[:, 4])
    assert hint in _bad(tmp_path, table=(header, rows))


def test_empty_time_window(tmp_path):
    assert "no samples between 100 s and 200 s" in _bad(tmp_path, None, "--from", "100", "--to", "200",
                                                          table=_table())
    assert "no samples between 100 s and 5.998 s" in _bad(tmp_path, None, "--from", "100", table=_table())
    assert "--from 3 s must be before --to 2 s" in _bad(tmp_path, None, "--from", "3", "--to", "2", table=_table())


def test_bad_identify_config_names_the_key(tmp_path):
    cfg = tmp_path / "identify.yaml"
    cfg.write_text((CONFIGS / "identify.yaml").read_text().replace("delay_max_s:", "delay_max:"))
    msg = _bad(tmp_path, None, "--config", str(cfg), table=_table())
    assert "unknown key 'delay_max'" in msg and "delay_max_s" in msg


def test_shipped_identify_config_is_the_default():
    assert load_identify_config(CONFIGS / "identify.yaml") == DEFAULT
    assert load_identify_config(None) == DEFAULT


@pytest.mark.slow
def test_files_written_are_complete(tmp_path):
    gen = generate(duration_s=6.0, seed=8)
    out = tmp_path / "out"
    assert runner.invoke(app, ["identify", str(gen.write_csv(tmp_path / "l.csv")), "--out", str(out)]).exit_code == 0
    assert sorted(p.name for p in out.iterdir()) == ["fit.png", "identified.yaml", "residual_spectrum.png"]
    doc = yaml.safe_load((out / "identified.yaml").read_text())
    lo, hi = np.array(doc["G12_interval"]["lower"]), np.array(doc["G12_interval"]["upper"])
    assert np.all(lo < np.array(doc["G12"])) and np.all(np.array(doc["G12"]) < hi)
    assert Path(doc["source"]["log"]).name == "l.csv" and doc["time_window_s"] == [0.0, 5.998]


def test_a_missing_identified_file_is_named(write_config, tmp_path):
    path = write_config("attitude.yaml", "tau_m_s: 0.018539117538005190", "identified: nowhere/identified.yaml")
    result = runner.invoke(app, ["synth", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "nowhere/identified.yaml: no such file" in result.output
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_rotor_speeds_and_commands_disagreeing_on_tau_m_are_warned_about(tmp_path):
    """Rotor-speed telemetry through an extra 15 ms low-pass (an on-board filter): the rotor model sees a slower
    motor than the commands do; both tau_m are reported and the disagreement is a warning."""
    from scipy.signal import lfilter

    gen = generate(duration_s=30.0, seed=4, rpm_noise=2.0)
    a = np.exp(-0.002 / 0.015)
    slow = lfilter([1 - a], [1, -a], gen.rotor_speeds - gen.rotor_speeds[0], axis=0) + gen.rotor_speeds[0]
    r = _identify(dataclasses.replace(gen, rotor_speeds=slow).write_csv(tmp_path / "filtered.csv", with_rpm=True))
    assert r.other_way.tau_m_s == pytest.approx(gen.tau_m_s, rel=0.02)
    assert r.fit.tau_m_s > 1.3 * gen.tau_m_s
    assert any("tau_m disagrees between the rotor-speed fit" in w for w in r.warnings)
