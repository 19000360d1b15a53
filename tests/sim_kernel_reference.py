"""The pinned flights of tests/test_sim_kernel.py: their kernel inputs and what a reference kernel flew from them.

tests/data/sim_kernel_reference.npz holds, per case ``<case>`` (a scenario and a variant of it, names in
``CASES``):

* the kernel's inputs: ``<case>/fleet/<field>`` and ``<case>/schedules/<field>`` (the arrays of
  ``kernel.Fleet`` and ``kernel.Schedules``) and ``<case>/options`` (the twelve ``kernel.Options`` values, as
  float64, in their order);
* what the reference kernel flew: ``<case>/met``, the metrics as they are, and ``<case>/rec_sha256``, one
  SHA-256 hex digest per recorded channel (``kernel.CHANNELS``) of ``rec[:, :, c]`` in C order after NaN is
  made the one quiet NaN and -0.0 is made 0.0 (the record itself is megabytes; its digests find any bit that
  changed, and which channel it is in).

The inputs are stored, not rebuilt from the scenarios, so that a new design (the shipped configs' controllers)
does not change these flights: the test is of the kernel alone.

Regenerate (when the kernel's results change on purpose; say what changed in the commit)::

    .venv/bin/python tests/sim_kernel_reference.py --kernel current
    .venv/bin/python tests/sim_kernel_reference.py --kernel 4cfe2c2   # a git revision's kernel (needs history)

It designs configs/attitude.yaml and configs/position.yaml through the library (as the session fixtures do),
builds the two scenarios shortened to 3 s and their variants, flies them with that kernel and writes the file.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PATH = ROOT / "tests" / "data" / "sim_kernel_reference.npz"
SCENARIOS = ("position-disturbance", "attitude-disturbance")
VARIANTS = ("as shipped", "delay 3 ms", "delay 4 ms", "exact noise", "norm increment",
            "f_Bf from the accelerometer", "rpm feedback", "8 seeds")
CASES = tuple(f"{s}: {v}" for s in SCENARIOS for v in VARIANTS)


def rec_digests(rec: np.ndarray) -> list[str]:
    """SHA-256 of each channel of a record (V x rows x N_CH), NaN and signed zeros made canonical."""
    canonical = np.where(np.isnan(rec), np.nan, rec + 0.0)
    return [hashlib.sha256(np.ascontiguousarray(canonical[:, :, c]).tobytes()).hexdigest()
            for c in range(rec.shape[2])]


def load() -> dict[str, dict]:
    """Per case: ``batch`` (a ``scenario.Batch`` of the stored inputs), ``met`` and ``rec_sha256``."""
    from indihinf.sim import kernel as K
    from indihinf.sim.scenario import Batch

    with np.load(PATH) as data:
        stored = {key: data[key] for key in data.files}
    cases = {}
    for case in CASES:
        fleet = K.Fleet(*(stored[f"{case}/fleet/{f}"] for f in K.Fleet._fields))
        schedules = K.Schedules(*(stored[f"{case}/schedules/{f}"] for f in K.Schedules._fields))
        values = stored[f"{case}/options"]
        options = K.make_options(**{f: (float(v) if f == "dt" else int(v)) for f, v in zip(K.Options._fields, values)})
        names = tuple(f"vehicle {i}" for i in range(len(fleet.par)))
        cases[case] = {"batch": Batch(names, fleet, schedules, options), "met": stored[f"{case}/met"],
                       "rec_sha256": [str(d) for d in stored[f"{case}/rec_sha256"]]}
    return cases


# ---- making the file -------------------------------------------------------------------------------------

def _short(doc: dict) -> None:
    """3 s of flight, the disturbances moved in proportion (they still act)."""
    scale = 3.0 / doc["duration_s"]
    for d in doc.get("disturbances", []):
        d["start_s"], d["end_s"] = d["start_s"] * scale, d["end_s"] * scale
    doc.update(duration_s=3.0)
    doc["metrics"]["windows"] = [[0.5, 3.0]]


def _synth_dirs(folder: Path) -> dict[str, Path]:
    from indihinf.config import load_design_config
    from indihinf.synth.design import synthesize_config
    from indihinf.synth.output import write_synth_outputs

    out = {}
    for key in ("attitude", "position"):
        config = ROOT / "configs" / f"{key}.yaml"
        out[key] = folder / key
        write_synth_outputs(synthesize_config(load_design_config(config), config), out[key])
    return out


def _batches(folder: Path) -> dict:
    """Every case's batch, built from the shipped scenarios with fresh designs."""
    import yaml

    from indihinf.config import load_scenario_config
    from indihinf.sim import kernel as K
    from indihinf.sim.scenario import build_batch

    synth = _synth_dirs(folder)
    scenarios = ROOT / "configs" / "scenarios"
    batches = {}
    for name in SCENARIOS:
        doc = yaml.safe_load((scenarios / f"{name}.yaml").read_text())
        for loop, ref in doc["synth"].items():
            key = ref.removeprefix("../../results/").removesuffix("/synth.json")
            doc["synth"][loop] = str(synth[key] / "synth.json")
        doc["vehicle"] = str((scenarios / doc["vehicle"]).resolve())
        _short(doc)
        path = folder / f"{name}.yaml"
        path.write_text(yaml.safe_dump(doc))
        base = build_batch(load_scenario_config(path), path).batch
        delayed = [replace(base, fleet=base.fleet._replace(par=base.fleet.par.copy())) for _ in range(2)]
        for batch, delay in zip(delayed, (0.003, 0.004)):   # 1.5 and 2 control periods
            batch.fleet.par[:, K.P_DELAY] = delay
        variants = (base, delayed[0], delayed[1], base.with_options(noise=K.NOISE_EXACT),
                    base.with_options(thrust_increment=K.INCREMENT_NORM),
                    base.with_options(thrust_estimate=K.THRUST_ACCELEROMETER), base.with_options(rpm_feedback=1),
                    base.repeated(8, seed=5).with_options(rec_every=0))
        batches.update({f"{name}: {v}": b for v, b in zip(VARIANTS, variants, strict=True)})
    return batches


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--kernel", default="current", help="'current' or a git revision of indihinf/sim/kernel.py")
    parser.add_argument("--out", type=Path, default=PATH)
    args = parser.parse_args(argv)
    from indihinf.sim import kernel as K
    from indihinf.sim.scenario import fly

    if args.kernel == "current":
        kernel = K
    else:
        sys.path.insert(0, str(ROOT))
        from benchmarks.sim import kernel_at

        kernel = kernel_at(args.kernel)
    data = {}
    with tempfile.TemporaryDirectory() as tmp:
        for case, batch in _batches(Path(tmp)).items():
            for field, value in zip(K.Fleet._fields, batch.fleet):
                data[f"{case}/fleet/{field}"] = np.asarray(value)
            for field, value in zip(K.Schedules._fields, batch.schedules):
                data[f"{case}/schedules/{field}"] = np.asarray(value)
            data[f"{case}/options"] = np.array([float(v) for v in batch.options])
            out = fly(batch, kernel)
            data[f"{case}/met"] = out.met
            data[f"{case}/rec_sha256"] = np.array(rec_digests(out.rec))
            print(f"{case}: {len(batch.names)} vehicles, {batch.n_steps} steps")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out, **data)
    print(f"wrote {args.out} ({args.out.stat().st_size / 1e3:.0f} kB, kernel {args.kernel})")


if __name__ == "__main__":
    main()
