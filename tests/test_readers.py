"""The log readers of ``identify`` (CSV, blackbox, ULog), frames and mounting, N motors, excitation segments,
and the real INDIflight logs of tests/data/reallogs (see the README there for their source and the vehicle's
own on-board estimates quoted below)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from indihinf_cli.main import app
from typer.testing import CliRunner
from ulog_writer import write_ulog

from indihinf.config.identification import DEFAULT
from indihinf.errors import InputError
from indihinf.identify.log import read_log, rotation_matrix
from indihinf.identify.method import identify
from indihinf.identify.synthetic import G1_BEBOP, generate

runner = CliRunner()
REAL = Path(__file__).parent / "data" / "reallogs"
# the vehicle's on-board estimates (README of tests/data/reallogs): tau per motor, ms
ONBOARD_TAU_MS = {"LOG00257": (25.7, 25.4, 26.7, 26.5), "LOG00258": (26.2, 27.2, 26.5, 26.9)}


def rel_err(a, b) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(b))


@pytest.fixture(scope="module")
def gen():
    return generate(duration_s=20.0, delay_samples=2, seed=3)


def _ulog(path: Path, g, *, motor_rate_div: int = 1, with_rpm: bool = False, topics=("imu", "motors")) -> Path:
    n = len(g.t)
    stamps = (1_000_000 + g.t * 1e6).round().astype(np.uint64)
    acc = np.column_stack([np.zeros(n), np.zeros(n), g.az])
    out = {}
    if "imu" in topics:
        out["sensor_combined"] = {"timestamp": ("uint64_t", stamps), "gyro_rad": ("float", g.rates),
                                  "accelerometer_m_s2": ("float", acc)}
    if "motors" in topics:
        k = slice(None, None, motor_rate_div)
        # eight outputs, four of them unused (NaN), as PX4 logs a quadrotor
        control = np.column_stack([g.commands / 8000.0, np.full((n, 4), np.nan)])[k]
        out["actuator_motors"] = {"timestamp": ("uint64_t", stamps[k]), "control": ("float", control)}
    if with_rpm:
        out["esc_status"] = {"timestamp": ("uint64_t", stamps), "esc[0].esc_rpm": ("int32_t", g.rotor_speeds[:, 0]),
                             "esc[1].esc_rpm": ("int32_t", g.rotor_speeds[:, 1]),
                             "esc[2].esc_rpm": ("int32_t", g.rotor_speeds[:, 2]),
                             "esc[3].esc_rpm": ("int32_t", g.rotor_speeds[:, 3])}
    return write_ulog(path, out)


# ---- ULog --------------------------------------------------------------------------------------------------

def test_a_ulog_gives_the_numbers_of_the_same_csv(gen, tmp_path):
    """A real, parseable .ulg (written by the test's ULog writer, read by pyulog): same tau_m, delay and G12 as
    the CSV of the same samples (commands stored normalized, /8000, in float32)."""
    csv = identify(read_log(gen.write_csv(tmp_path / "log.csv")), DEFAULT)
    log = read_log(_ulog(tmp_path / "log.ulg", gen))
    assert log.fmt == "ulog" and log.n_motors == 4 and log.sample_rate_hz == pytest.approx(500.0)
    ulg = identify(log, DEFAULT)
    assert ulg.fit.tau_m_s == pytest.approx(csv.fit.tau_m_s, rel=1e-4)
    assert ulg.fit.delay_s == pytest.approx(csv.fit.delay_s, abs=1e-6)
    assert rel_err(ulg.fit.G12 / 8000, csv.fit.G12) < 1e-4
    assert rel_err(csv.fit.G12, gen.G12) < 0.02


def test_a_ulog_topic_too_slow_for_tau_m_is_refused_with_its_rate(gen, tmp_path):
    path = _ulog(tmp_path / "slow.ulg", gen, motor_rate_div=25)   # actuator_motors at 20 Hz
    with pytest.raises(InputError, match="topic actuator_motors is logged at 20 Hz, below min_topic_rate_hz 100"):
        read_log(path, min_rate_hz=DEFAULT.min_topic_rate_hz)


def test_a_ulog_without_motor_commands_names_the_topic_and_format(gen, tmp_path):
    path = _ulog(tmp_path / "nomotors.ulg", gen, topics=("imu",))
    result = runner.invoke(app, ["identify", str(path), "--out", str(tmp_path / "id")])
    assert result.exit_code == 2
    assert "ULog topic actuator_motors (or actuator_outputs) missing" in result.output
    assert "format ulog" in result.output and not (tmp_path / "id").exists()


def test_ulog_rotor_speeds_are_read_in_rad_s(gen, tmp_path):
    log = read_log(_ulog(tmp_path / "rpm.ulg", gen, with_rpm=True))
    assert log.rotor_speeds is not None
    assert np.allclose(log.rotor_speeds, np.trunc(gen.rotor_speeds) * 2 * np.pi / 60, atol=1e-9)  # int32 field


# ---- formats, frames and mounting --------------------------------------------------------------------------

def test_an_unknown_format_lists_the_formats(tmp_path):
    path = tmp_path / "log.xyz"
    path.write_bytes(b"\x00\x01binary")
    result = runner.invoke(app, ["identify", str(path), "--out", str(tmp_path / "id")])
    assert result.exit_code == 2 and "give --format with one of csv, blackbox, ulog" in result.output
    result = runner.invoke(app, ["identify", str(path), "--out", str(tmp_path / "id"), "--format", "px4"])
    assert result.exit_code == 2 and "--format 'px4': unknown log format; give one of csv, blackbox, ulog" in \
        result.output


def _with_xy(g, R=None):
    """The generator's log with the whole specific force (ax = ay = 0 in hover), optionally seen by an IMU
    rotated by R (IMU from body)."""
    n = len(g.t)
    force = np.column_stack([np.zeros(n), np.zeros(n), g.az])
    rates = g.rates
    if R is not None:
        force, rates = force @ R, rates @ R   # rows: v_imu = R^T v_body
    return force, rates


def _write(path, g, force, rates, flu=False):
    sign = np.array([1, -1, -1]) if flu else np.ones(3)
    rates, force = rates * sign, force * sign
    cols = [g.t, *rates.T, force[:, 2], *g.commands.T, force[:, 0], force[:, 1]]
    header = "t,p,q,r,az," + ",".join(f"u{j + 1}" for j in range(g.commands.shape[1])) + ",ax,ay"
    np.savetxt(path, np.column_stack(cols), delimiter=",", header=header, comments="", fmt="%.10g")
    return path


def test_an_imu_67_degrees_off_the_thrust_axis_is_refused_and_can_be_rotated_back(gen, tmp_path):
    angles = (67.0, 0.0, 0.0)
    R = rotation_matrix(angles)
    path = _write(tmp_path / "rot.csv", gen, *_with_xy(gen, R))
    with pytest.raises(InputError, match="is 67.0 deg from the thrust axis"):
        read_log(path)
    log = read_log(path, imu_rotation=angles)
    reference = identify(read_log(gen.write_csv(tmp_path / "ok.csv")), DEFAULT)
    rotated = identify(log, DEFAULT)
    assert rotated.fit.tau_m_s == pytest.approx(reference.fit.tau_m_s, rel=1e-6)
    assert rel_err(rotated.fit.G12, reference.fit.G12) < 1e-6


def test_an_flu_log_is_converted_to_frd(gen, tmp_path):
    """FLU (y and z negated): the CSV is FRD by definition, so --frame flu converts it; G12 is the FRD one."""
    path = _write(tmp_path / "flu.csv", gen, *_with_xy(gen), flu=True)
    with pytest.raises(InputError, match="positive up.*--frame flu"):
        read_log(path)
    log = read_log(path, frame="flu")
    assert "converted from the log's FLU" in log.frame
    r = identify(log, DEFAULT)
    assert rel_err(r.fit.G12[:3], gen.G12[:3]) < 0.02


def test_six_motors_give_a_4_by_6_G12(tmp_path):
    G1 = np.hstack([G1_BEBOP, 0.8 * G1_BEBOP[:, [1, 2]]])   # two more motors, 80 % as effective
    g = generate(duration_s=20.0, seed=5, G1=G1, G2c_yaw=np.array([5.42e-4, -5.42e-4, 5.42e-4, -5.42e-4,
                                                                   5.42e-4, -5.42e-4]))
    r = identify(read_log(g.write_csv(tmp_path / "hex.csv")), DEFAULT)
    assert r.fit.G12.shape == (4, 6)
    assert rel_err(r.fit.G12[:2], g.G12[:2]) < 0.03
    assert r.fit.tau_m_s == pytest.approx(g.tau_m_s, rel=0.02)


# ---- excitation segments ------------------------------------------------------------------------------------

def test_the_excitation_segment_is_found_and_judged_alone(tmp_path):
    """Steps only between 10 and 25 s of a 40 s log, hover with a 1 % dither elsewhere: the fit uses about that
    window and its excitation warning judges it; the whole log, diluted by hover, fits worse."""
    g = generate(duration_s=40.0, seed=6, excited_s=(10.0, 25.0))
    log = read_log(g.write_csv(tmp_path / "seg.csv"))
    r = identify(log, DEFAULT)
    start, stop = r.segments_s[0][0], r.segments_s[-1][1]
    assert 9.0 < start < 10.5 and 24.5 < stop < 26.0
    assert rel_err(r.fit.G12[:3], g.G12[:3]) < 0.03
    assert not any("poorly excited" in w for w in r.warnings)
    whole = identify(log, DEFAULT, use_segments=False)
    assert len(whole.t) > 2 * len(r.t)
    assert whole.fit_percent[0] < r.fit_percent[0]


@pytest.mark.slow
def test_identified_yaml_states_the_kind_of_each_interval(gen, tmp_path):
    out = tmp_path / "id"
    result = runner.invoke(app, ["identify", str(gen.write_csv(tmp_path / "log.csv")), "--out", str(out)])
    assert result.exit_code == 0, result.output
    doc = yaml.safe_load((out / "identified.yaml").read_text())
    kinds = doc["interval_kinds"]
    assert "statistical" in kinds["tau_m"] and "between-parts" in kinds["tau_m"]
    assert "jackknife" in kinds["between_parts"]
    lo, hi = doc["tau_m_interval_s"]
    assert lo < gen.tau_m_s < hi


# ---- the real INDIflight blackbox logs ----------------------------------------------------------------------

def test_a_truncated_blackbox_log_names_the_byte_and_frame(tmp_path):
    cut = tmp_path / "cut.BFL"
    cut.write_bytes((REAL / "LOG00257.BFL").read_bytes()[:300_000])
    result = runner.invoke(app, ["identify", str(cut), "--out", str(tmp_path / "id")])
    assert result.exit_code == 2
    line = result.output.strip()
    assert "\n" not in line and "blackbox decoding stopped at byte 300000" in line and "after frame" in line


def test_a_blackbox_log_without_a_field_names_it_and_the_format(tmp_path):
    raw = (REAL / "LOG00258.BFL").read_bytes()
    broken = tmp_path / "noacc.BFL"
    broken.write_bytes(raw.replace(b"accUnfiltered", b"accXnfiltered").replace(b"accSmooth", b"accXmooth"))
    with pytest.raises(InputError, match=r"blackbox field accUnfiltered\[0..2\] missing.*format blackbox"):
        read_log(broken)


@pytest.fixture(scope="module")
def real257():
    return read_log(REAL / "LOG00257.BFL")


def test_the_blackbox_scales_and_frame_of_the_real_log(real257):
    log = real257
    assert log.fmt == "blackbox" and log.n_motors == 4
    assert log.sample_rate_hz == pytest.approx(504.3, abs=0.5)   # looptime 125 us x pid_process_denom 4
    assert "FLU" in log.frame                                      # detected: the accelerometer reads +g at rest
    assert np.median(log.az) == pytest.approx(-9.81, abs=0.5)      # counts of acc_1G = 2048 per g, FRD
    assert 0 <= np.min(log.commands) and np.max(log.commands) <= 1  # fraction of motorOutput 158..2047
    assert np.median(log.rotor_speeds) == pytest.approx(1900, rel=0.1)  # rad/s in hover


@pytest.mark.slow
@pytest.mark.parametrize("name", ["LOG00257", "LOG00258"])
def test_real_logs_rotor_speed_and_command_fits_agree_with_each_other_and_the_vehicle(name, tmp_path):
    """Acceptance on the real flights: the .BFL is read directly; tau_m from the rotor speeds is within 8 % of
    the vehicle's own estimates (25.4-27.2 ms per motor; measured 25.2 and 24.9 ms, 3-7 % lower: one linear
    rotor model for all motors against the vehicle's per-motor nonlinear one, see docs/identify.md) and agrees
    with the command fit within their intervals; the rpm lag is reported; the a_z row's poor fit is warned
    about (the accelerometer sees the rotation about an offset IMU)."""
    out = tmp_path / "id"
    result = runner.invoke(app, ["identify", str(REAL / f"{name}.BFL"), "--out", str(out)])
    assert result.exit_code == 0, result.output
    doc = yaml.safe_load((out / "identified.yaml").read_text())
    lo, hi = doc["tau_m_interval_s"]
    onboard = np.mean(ONBOARD_TAU_MS[name]) * 1e-3
    assert doc["tau_m_s"] == pytest.approx(onboard, rel=0.08)
    c_lo, c_hi = doc["command_fit"]["tau_m_interval_s"]
    assert max(lo, c_lo) < min(hi, c_hi)          # the two intervals overlap
    assert not any("disagrees" in w for w in doc["warnings"])
    assert doc["rpm_lag_s"] > 0.005               # the telemetry is late by several samples
    assert any("a_z" in w for w in doc["warnings"])
    assert len(doc["columns"]) == 4 and len(doc["G12"][0]) == 4


@pytest.mark.slow
def test_the_real_log_as_csv_gives_the_same_numbers(real257, tmp_path):
    """The same samples written as indihinf's CSV (FRD, rad/s, m/s^2, rotor speeds as rpm columns)."""
    log = real257
    M = log.n_motors
    header = "t,p,q,r,az," + ",".join(f"u{j + 1}" for j in range(M)) + "," + ",".join(f"rpm{j + 1}" for j in range(M))
    path = tmp_path / "real.csv"
    np.savetxt(path, np.column_stack([log.t, log.rates, log.az, log.commands, log.rotor_speeds]), delimiter=",",
               header=header, comments="", fmt="%.12g")
    a = identify(log, DEFAULT)
    b = identify(read_log(path), DEFAULT)
    assert b.fit.tau_m_s == pytest.approx(a.fit.tau_m_s, rel=1e-6)
    assert b.rpm_lag_s == pytest.approx(a.rpm_lag_s, abs=1e-7)
    assert rel_err(b.fit.G12, a.fit.G12) < 1e-6
    assert [w.split(":")[0] for w in b.warnings] == [w.split(":")[0] for w in a.warnings]


# the vehicle's on-board B1 rows p_dot and q_dot (x1e-6, per (rad/s)^2, FRD signs; README of tests/data/reallogs)
ONBOARD_B1_PQ = {"LOG00257": [[-28.54, -28.28, 32.92, 26.07], [-19.83, 23.58, -14.25, 18.93]],
                 "LOG00258": [[-31.06, -29.70, 30.44, 26.54], [-16.89, 19.52, -15.45, 19.29]]}


@pytest.mark.slow
@pytest.mark.parametrize("name", ["LOG00257", "LOG00258"])
def test_real_logs_squared_rotor_speeds_give_the_vehicles_B1_within_the_intervals(name):
    """Regressed on omega^2 (the thrust model, no linearization), G12's roll and pitch rows are the vehicle's
    own B1 to 12 % (measured 11.7 % and 8.2 %), and the reported intervals (the wider of statistical and
    leave-one-segment-out) cover all eight on-board values, where the statistical ones alone miss some."""
    log = read_log(REAL / f"{name}.BFL")
    r = identify(log, DEFAULT.model_copy(update={"rotor_speed_regressor": "speed_squared"}))
    B1 = np.array(ONBOARD_B1_PQ[name]) * 1e-6
    assert rel_err(r.fit.G12[:2], B1) < 0.12
    lo, hi = r.interval(r.fit.G12, r.G12_interval_se)
    assert np.all((lo[:2] <= B1) & (B1 <= hi[:2]))
    s_lo, s_hi = r.interval(r.fit.G12, r.G12_se)
    assert not np.all((s_lo[:2] <= B1) & (B1 <= s_hi[:2]))


def test_a_ulog_with_actuator_outputs_uses_the_outputs_that_move(gen, tmp_path):
    """PX4 logs without actuator_motors: actuator_outputs in PWM units, eight outputs of which four drive the
    motors (the others stay at their disarmed value); G12 is then per PWM unit."""
    n = len(gen.t)
    stamps = (1_000_000 + gen.t * 1e6).round().astype(np.uint64)
    pwm = np.column_stack([1000 + gen.commands / 8.0, np.full((n, 4), 900.0)])
    path = write_ulog(tmp_path / "pwm.ulg", {
        "sensor_combined": {"timestamp": ("uint64_t", stamps), "gyro_rad": ("float", gen.rates),
                            "accelerometer_m_s2": ("float", np.column_stack([np.zeros((n, 2)), gen.az]))},
        "actuator_outputs": {"timestamp": ("uint64_t", stamps), "output": ("float", pwm)}})
    log = read_log(path)
    assert log.n_motors == 4 and log.motor_names[0] == "actuator_outputs.output[0]"
    r = identify(log, DEFAULT)
    assert rel_err(r.fit.G12[:3] / 8.0, gen.G12[:3]) < 0.02
