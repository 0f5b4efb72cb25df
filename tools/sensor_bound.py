"""The guard's sensor error bound: quantiles of |CGM - BG| of simglucose's CGM noise model.

simglucose's CGM adds a noise sequence independent of the glucose (Johnson SU, 15-min
samples interpolated to the sensor's sample time) and clips to the sensor's range, so
|CGM - BG| is the noise's magnitude away from the clip limits. Prints the quantiles of 100 000
samples (seed 777, used by no study); ClinicalSettings.guard_sensor_mg_dl is the 99 % one.

    .venv/bin/python tools/sensor_bound.py [--sensor GuardianRT] [--n 100000]
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sensor", default="GuardianRT")
    p.add_argument("--n", type=int, default=100_000)
    p.add_argument("--seed", type=int, default=777)
    a = p.parse_args()
    from simglucose.sensor.cgm import CGMSensor

    s = CGMSensor.withName(a.sensor, seed=a.seed)
    noise = np.array([next(s._noise_generator) for _ in range(a.n)])
    q = {str(k): round(float(np.quantile(np.abs(noise), k)), 2)
         for k in (0.9, 0.95, 0.99, 0.995, 0.999)}
    print(json.dumps({"sensor": a.sensor, "n": a.n, "seed": a.seed,
                      "abs_noise_quantiles_mg_dl": q}))


if __name__ == "__main__":
    main()
