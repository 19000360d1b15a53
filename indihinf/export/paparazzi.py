"""Paparazzi airframe fragments for ``stabilization_indi_hinf`` and ``guidance_indi_hinf`` (see docs/export.md).

The firmware reads each coefficient as a ``float`` from a define ``<prefix><name>`` of the airframe file:
``STABILIZATION_INDI_HINF_{Ap,Bp,Cp,Dp,Ad,Bd,Cd,Dd}`` (roll and pitch share them) and
``GUIDANCE_INDI_HINF_{Ap..Dd}`` (x and y) with ``{Apz..Ddz}`` (z). Values are written with 17 significant
digits: the double they were computed in round-trips, so a replay in double checks the file itself, and the
firmware's float (which needs 9) is the nearest float to the designed value.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
from scipy.signal import cont2discrete

from indihinf.config.identification import IdentifiedFile
from indihinf.errors import InputError
from indihinf.export.cascade import FirmwareCascade, ScalarBlock
from indihinf.lti.controller import Controller
from indihinf.synth.synthfile import SynthFile

MAX_PPRZ = 9600.0          # Paparazzi's full-scale command (commands in [-MAX_PPRZ, MAX_PPRZ])
INDI_G_SCALING = 1000.0    # stabilization_indi.h: the per-actuator G1 arrays are written x 1000
STAB_SECTION = ("STABILIZATION_INDI_HINF", "STABILIZATION_INDI_HINF_")
GUIDANCE_SECTION = ("GUIDANCE_INDI_HINF", "GUIDANCE_INDI_HINF_")
INDI_SECTION = ("STABILIZATION_ATTITUDE_INDI", "STABILIZATION_INDI_")


def number(value: float) -> str:
    """A define's value: 17 significant digits, so that the double round-trips."""
    return f"{float(value):.16e}"


@dataclass(frozen=True)
class Define:
    name: str
    value: str
    comment: str = ""


def _block_defines(fw: FirmwareCascade, suffix: str = "") -> list[Define]:
    out = []
    for level, blk in (("p", fw.outer), ("d", fw.inner)):
        for m in "ABCD":
            out.append(Define(f"{m}{level}{suffix}", number(getattr(blk, m))))
    return out


def _section(name: str, prefix: str, defines: list[Define], comments: list[str]) -> str:
    lines = [f"  <!-- {c} -->" for c in comments]
    lines = [f'<section name="{name}" prefix="{prefix}">'] + lines
    for d in defines:
        tail = f"  <!-- {d.comment} -->" if d.comment else ""
        lines.append(f'  <define name="{d.name}" value="{d.value}"/>{tail}')
    lines.append("</section>")
    return "\n".join(lines)


def stabilization_section(fw: FirmwareCascade) -> str:
    """``STABILIZATION_INDI_HINF_{Ap..Dd}`` of the attitude blocks (outer input gain already doubled)."""
    comments = [
        f"outer block {fw.outer.name}: q_x, q_y of the error quaternion (= sin(err/2), rad/2) -> rate setpoint "
        "(rad/s); its B and D carry the factor 2 of q_x ~ phi_err/2",
        f"inner block {fw.inner.name}: rate error (setpoint - gyro, rad/s) -> angular acceleration (rad/s^2)",
        f"run as y = C x + D u; x = A x + B u (output first) at {1 / fw.dt:.6g} Hz (PERIODIC_FREQUENCY)",
    ]
    return _section(*STAB_SECTION, _block_defines(fw), comments)


def guidance_section(fw: FirmwareCascade, vertical: FirmwareCascade, vertical_name: str,
                     defect_note: str) -> str:
    """``GUIDANCE_INDI_HINF_{Ap..Dd}`` (horizontal) and ``{Apz..Ddz}`` (vertical), with the x-axis note."""
    comments = [
        f"horizontal (x and y): {fw.outer.name}: position error (m) -> speed setpoint (m/s); "
        f"{fw.inner.name}: speed error (m/s) -> acceleration setpoint (m/s^2), NED",
        f"vertical (z, NED): controller '{vertical_name}' of the same design (the design is for the x axis only)",
        f"run as y = C x + D u; x = A x + B u (output first) at {1 / fw.dt:.6g} Hz",
        defect_note,
    ]
    return _section(*GUIDANCE_SECTION, _block_defines(fw) + _block_defines(vertical, "z"), comments)


def read_fragment(text: str) -> dict[str, dict[str, float]]:
    """The defines of an exported fragment, by section prefix: ``{prefix: {name: value}}``.

    Values are parsed as the C compiler would read them (as double here; the firmware then stores float).
    """
    try:
        root = ET.fromstring(f"<fragment>{text}</fragment>")
    except ET.ParseError as exc:
        raise InputError(f"not an airframe fragment: {exc}") from None
    out: dict[str, dict[str, float]] = {}
    for section in root.iter("section"):
        values = out.setdefault(section.get("prefix", ""), {})
        for d in section.iter("define"):
            text_value = d.get("value", "")
            try:
                values[d.get("name")] = float(text_value)
            except ValueError:
                values[d.get("name")] = text_value  # arrays such as {1, 2, 3, 4}
    return out


def cascade_from_defines(values: dict, error_scale: float, dt: float, suffix: str = "") -> FirmwareCascade:
    """The blocks of a parsed fragment section (``read_fragment``), e.g. to fly or replay them."""
    def block(level: str) -> ScalarBlock:
        A, B, C, D = (float(values[f"{m}{level}{suffix}"]) for m in "ABCD")
        return ScalarBlock(level, A, B, C, D, order=int(B != 0.0 or C != 0.0 or A != 0.0), dt=dt)

    return FirmwareCascade(outer=block("p"), inner=block("d"), error_scale=error_scale, dt=dt)


# ---- INDI parameters --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class IndiParameters:
    """``STABILIZATION_INDI_*`` values in Paparazzi's units.

    Parameters
    ----------
    G1_P, G1_Q, G1_R : float
        Angular acceleration (rad/s^2) per unit of the roll, pitch, yaw command (commands in
        [-9600, 9600]), through a mixing of unit coefficients whose signs are those of the G1 rows.
    G2_R : float
        Yaw angular acceleration per yaw-command increment per sample at the firmware's rate.
    G1_rows : dict
        Per-actuator G1 (rad/s^2 per motor command in [0, 9600], times 1000) for the full INDI module:
        ROLL, PITCH, YAW, THRUST.
    act_dyn : float
        First-order actuator model per sample: u_act += act_dyn (u_in - u_act) at the firmware's rate.
    filt_omega_rad_s, filt_zeta : float
        The second-order filter the identification synchronized (H(s) of eq. 15).
    command_scale : float
        Log command units per Paparazzi unit (command_max / 9600).
    """

    G1_P: float
    G1_Q: float
    G1_R: float
    G2_R: float
    G1_rows: dict
    act_dyn: float
    filt_omega_rad_s: float
    filt_zeta: float
    command_scale: float


def indi_parameters(identified: IdentifiedFile, rate_hz: float, command_max: float) -> IndiParameters:
    """Convert an identification (per log command unit, at the log's rate) to Paparazzi's units and rate.

    Parameters
    ----------
    identified : IdentifiedFile
        ``identified.yaml``: G12 and G2 (rows p_dot, q_dot, r_dot, a_z; columns motors), tau_m, filter.
    rate_hz : float
        The firmware's loop rate, Hz.
    command_max : float
        The log's full-scale motor command (the unit G12 is per); Paparazzi's is 9600.

    Returns
    -------
    IndiParameters
    """
    if identified.actuator != "model":
        raise InputError("--identified: G12 is per rotor-speed unit (actuator: rpm); Paparazzi's G1 is per motor "
                         "command: identify from the command columns")
    if not (math.isfinite(command_max) and command_max > 0):
        raise InputError(f"--command-max must be positive, got {command_max}")
    scale = command_max / MAX_PPRZ  # log units per Paparazzi unit: G per Paparazzi unit = G per log unit x scale
    G12, G2 = np.asarray(identified.G12, dtype=float), np.asarray(identified.G2, dtype=float)
    G1 = G12 - G2
    # G2 acts on the command increment per sample: the same rotor acceleration is a smaller increment per
    # sample at a higher rate, so the coefficient per increment grows with the rate
    G2_fw = G2 * (rate_hz / identified.sample_rate_hz)
    signs = np.sign(G1[:3])

    def axis(row: int, G: np.ndarray) -> float:
        return float(np.sum(G[row] * signs[row]) * scale)

    return IndiParameters(
        G1_P=axis(0, G1), G1_Q=axis(1, G1), G1_R=axis(2, G1), G2_R=axis(2, G2_fw),
        G1_rows={name: (G1[i] * scale * INDI_G_SCALING).tolist()
                 for i, name in enumerate(("ROLL", "PITCH", "YAW", "THRUST"))},
        act_dyn=1.0 - math.exp(-1.0 / (rate_hz * identified.tau_m_s)),
        filt_omega_rad_s=identified.filter.omega_n_rad_s, filt_zeta=identified.filter.zeta, command_scale=scale)


def indi_section(params: IndiParameters | None, yaw_pd: tuple[float, float], rate_hz: float,
                 source: str | None) -> str:
    """The ``STABILIZATION_INDI_*`` section: yaw gains (the H-infinity module flies yaw with them) and, from
    an identification, G1/G2, actuator and filter."""
    K_angle, K_rate = yaw_pd
    defines = [Define("REF_ERR_R", number(2.0 * K_angle * K_rate), f"= 2 K_angle K_rate (q_z ~ psi_err/2), "
                                                                    f"K_angle {K_angle:g} 1/s"),
               Define("REF_RATE_R", number(K_rate), "K_rate, 1/s")]
    comments = ["yaw: the H-infinity module uses REF_ERR_R and REF_RATE_R (the attitude design's PD)"]
    if params is not None:
        arr = {k: "{" + ", ".join(f"{v:.6g}" for v in row) + "}" for k, row in params.G1_rows.items()}
        comments += [
            f"from {source}: commands converted with {params.command_scale:.6g} log units per Paparazzi unit "
            f"(full scale 9600); G1_P/Q/R per roll/pitch/yaw command through a mixing of unit coefficients "
            f"(stabilization_indi_simple); G1_ROLL..THRUST per motor command x {INDI_G_SCALING:g} "
            f"(stabilization_indi)",
        ]
        defines += [
            Define("G1_P", number(params.G1_P), "rad/s^2 per roll command unit"),
            Define("G1_Q", number(params.G1_Q), "rad/s^2 per pitch command unit"),
            Define("G1_R", number(params.G1_R), "rad/s^2 per yaw command unit"),
            Define("G2_R", number(params.G2_R), f"rad/s^2 per yaw command increment per sample at {rate_hz:g} Hz"),
            *(Define(f"G1_{k}", v, "per motor command, x 1000") for k, v in arr.items()),
            *(Define(f"ACT_DYN_{a}", number(params.act_dyn), f"1 - exp(-dt / tau_m) at {rate_hz:g} Hz")
              for a in "PQR"),
            Define("FILT_OMEGA", number(params.filt_omega_rad_s), "rad/s"),
            Define("FILT_ZETA", number(params.filt_zeta)),
            Define("FILT_OMEGA_R", number(params.filt_omega_rad_s), "rad/s"),
            Define("FILT_ZETA_R", number(params.filt_zeta)),
        ]
    return _section(*INDI_SECTION, defines, comments)


# ---- the guidance firmware's x axis -----------------------------------------------------------------------

@dataclass(frozen=True)
class StepResponse:
    """The x response to a reference step of the linear sampled loop (design plant, ZOH)."""

    t_s: np.ndarray
    x_m: np.ndarray
    stable: bool
    spectral_radius: float
    overshoot_percent: float
    settling_time_s: float
    final_value_m: float

    def summary(self) -> dict:
        return {"stable": self.stable, "spectral_radius": self.spectral_radius,
                "overshoot_percent": self.overshoot_percent, "settling_time_s": self.settling_time_s,
                "final_value_m": self.final_value_m}


@dataclass(frozen=True)
class DefectCase:
    """One realization of the horizontal blocks flown by the firmware as meant (Bp) and as written (Bd)."""

    realization: str
    Bp: float
    Bd: float
    as_meant: StepResponse
    as_written: StepResponse

    @property
    def max_difference_m(self) -> float:
        return float(np.max(np.abs(self.as_written.x_m - self.as_meant.x_m)))

    def summary(self) -> dict:
        return {"realization": self.realization, "Bp": self.Bp, "Bd": self.Bd,
                "max_difference_m": self.max_difference_m,
                "as_meant": self.as_meant.summary(), "as_written": self.as_written.summary()}


@dataclass(frozen=True)
class GuidanceDefect:
    """What ``pos_state.x = Ap * pos_state.x + Bd * pos_err.x`` does: a plain (balanced) export, and this
    export's realization (outer state scaled so that Bp = Bd)."""

    step_m: float
    balanced: DefectCase
    exported: DefectCase

    def summary(self) -> dict:
        return {"step_m": self.step_m, "balanced": self.balanced.summary(), "exported": self.exported.summary()}


def _step(plant: dict, K: Controller, dt: float, step_m: float, duration_s: float) -> StepResponse:
    sig = plant["signals"]
    A = np.array(plant["A"], dtype=float)
    B1, B2 = np.array(plant["B1"], dtype=float), np.array(plant["B2"], dtype=float)
    C2, D21 = np.array(plant["C2"], dtype=float), np.array(plant["D21"], dtype=float)
    r, u = sig["w"].index("r"), sig["u"].index("nu")
    ye, yr = sig["y"].index("e"), sig["y"].index("rate")
    Cy = C2[[ye, yr]]
    Dr = D21[[ye, yr], r]
    Ad, Bd, _, _, _ = cont2discrete((A, np.column_stack([B1[:, r], B2[:, u]]), Cy, np.zeros((2, 2))), dt,
                                    method="zoh")
    Br, Bu = Bd[:, :1], Bd[:, 1:]
    n, m = A.shape[0], K.order
    # closed loop, states [plant, controller]; y = Cy x + Dr r, nu = Ck xk + Dk y (the design plant has D22 = 0)
    Acl = np.block([[Ad + Bu @ K.D @ Cy, Bu @ K.C], [K.B @ Cy, K.A]]) if m else Ad + Bu @ K.D @ Cy
    Bcl = np.vstack([Br + Bu @ K.D @ Dr[:, None], K.B @ Dr[:, None]]) if m else Br + Bu @ K.D @ Dr[:, None]
    N = int(round(duration_s / dt))
    x = np.zeros(n + m)
    e = np.empty(N)
    for k in range(N):
        e[k] = Cy[0] @ x[:n] + Dr[0] * step_m
        x = Acl @ x + Bcl[:, 0] * step_m
    pos = step_m - e
    rho = float(np.max(np.abs(np.linalg.eigvals(Acl))))
    t = np.arange(N) * dt
    final = float(np.mean(pos[-max(1, N // 20):]))
    outside = np.nonzero(np.abs(pos - step_m) > 0.02 * abs(step_m))[0]
    settle = float(t[outside[-1] + 1]) if len(outside) and outside[-1] + 1 < N else (0.0 if not len(outside)
                                                                                      else math.inf)
    return StepResponse(t_s=t, x_m=pos, stable=rho < 1.0, spectral_radius=rho,
                        overshoot_percent=float(max(0.0, (np.max(pos) - step_m) / step_m * 100.0)),
                        settling_time_s=settle, final_value_m=final)


def _case(plant: dict, fw: FirmwareCascade, realization: str, step_m: float, duration_s: float) -> DefectCase:
    meant = _step(plant, fw.to_controller(), fw.dt, step_m, duration_s)
    written = _step(plant, fw.to_controller(outer_state_gain=fw.inner.B), fw.dt, step_m, duration_s)
    return DefectCase(realization, fw.outer.B, fw.inner.B, meant, written)


def guidance_defect(synth: SynthFile, balanced: FirmwareCascade, exported: FirmwareCascade, step_m: float = 1.0,
                    duration_s: float = 30.0) -> GuidanceDefect:
    """The x axis of ``guidance_indi_hinf.c`` as written against as meant, on a step of the x reference.

    The loop is the position design's plant (its attitude loop closed inside, as in synth.json) sampled
    with a zero-order hold at the blocks' rate.

    Parameters
    ----------
    synth : SynthFile
        The position design (its ``plant``: w = r, d, n, ...; u = nu; y = e, rate).
    balanced, exported : FirmwareCascade
        The same controller in a balanced realization (a plain export) and in the exported one.
    step_m, duration_s : float
        The reference step (m) and the simulated time (s).

    Returns
    -------
    GuidanceDefect
    """
    plant = synth.document.get("plant")
    if not isinstance(plant, dict) or "signals" not in plant:
        raise InputError(f"{synth.path}: no design plant with named signals; rerun 'indihinf synth'")
    return GuidanceDefect(step_m, _case(plant, balanced, "balanced (|B| = |C|)", step_m, duration_s),
                          _case(plant, exported, "exported (Bp = Bd)", step_m, duration_s))


def defect_note(defect: GuidanceDefect) -> str:
    """One comment line for the fragment: the firmware line, what it does to a plain export, what this one does."""
    b, x = defect.balanced, defect.exported
    head = ("guidance_indi_hinf.c updates the x-axis position state with Bd (pos_state.x = Ap * pos_state.x + "
            "Bd * pos_err.x) where the y axis uses Bp; ")
    if b.Bp == 0.0:
        return head + "the position block here is static (Bp = 0, its state unused), so the line has no effect"
    w = b.as_written
    effect = (f"with a balanced realization (Bp {b.Bp:.4g}, Bd {b.Bd:.4g}) the x axis would "
              + (f"overshoot {w.overshoot_percent:.1f} % (as meant {b.as_meant.overshoot_percent:.1f} %) on a "
                 f"{defect.step_m:g} m step, largest x difference {b.max_difference_m:.3g} m" if w.stable else
                 f"be unstable (spectral radius {w.spectral_radius:.6f})"))
    if x.Bp == x.Bd:
        fix = ("here the position block's state is scaled so that Bp = Bd, and the x axis flies as designed "
               f"(largest x difference on the step {x.max_difference_m:.2g} m)")
    else:
        fix = (f"Bp cannot equal Bd here (the speed block is static): x differs by up to "
               f"{x.max_difference_m:.3g} m on the step")
    return head + effect + "; " + fix


def defect_figure(defect: GuidanceDefect, path) -> None:
    """x step responses, as meant and as written, for the balanced and the exported realization."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for case, style in ((defect.balanced, "-"), (defect.exported, "--")):
        ax.plot(case.as_meant.t_s, case.as_meant.x_m, style, label=f"{case.realization}: as meant (Bp)")
        ax.plot(case.as_written.t_s, case.as_written.x_m, style, label=f"{case.realization}: as written (Bd)")
    ax.axhline(defect.step_m, color="0.6", lw=0.8)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("x (m)")
    ax.set_title("guidance_indi_hinf x axis: firmware as written vs as meant (linear loop, ZOH)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
