"""A parameter sweep: the local gait over its bellow push force and cycle period, written to a
resumable CSV table, then its speed and energy maps. The same kind of sweep from the command line:

    crawler sweep --grid period_s=11,22 bellow_push_N=1.65,2.5 --fixed n_cycles=1 warmup_cycles=0 --serial --out sweep.csv

    python examples/03_sweep.py               # ~1-2 min
"""

import matplotlib.pyplot as plt
import numpy as np

from crawler.experiments.sweep import run_sweep
from crawler.gaits.run import local_gait_for
from crawler.experiments.sweep_spec import SweepSpec
from _common import output_folder

out, _ = output_folder("03_sweep", __doc__)
push = local_gait_for("robot").push_force  # N: 1.5 x the robot law's forward switching force at eps = 0.06
pushes, periods = [round(push, 3), round(1.5 * push, 3)], [11.0, 22.0]
spec = SweepSpec(grid={"bellow_push_N": pushes, "period_s": periods}, fixed={"n_cycles": 1, "warmup_cycles": 0})
rows = run_sweep(spec, out=out / "sweep.csv", workers=1)  # serial; workers=None uses every core (Dask)
speed = np.full((len(periods), len(pushes)), np.nan)
energy = np.full_like(speed, np.nan)
for row in rows:
    # the evaluator echoes period_s: the table keeps the parameter as period_s, the metric as result.period_s
    i, j = periods.index(row["period_s"]), pushes.index(row["bellow_push_N"])
    if row["status"] == "ok":
        speed[i, j], energy[i, j] = 1e3 * row["speed_m_s"], 1e3 * row["energy_positive_J"]
    print(f"push {row['bellow_push_N']} N, period {row['period_s']} s: {row['status']}, "
          f"speed {speed[i, j]:.3f} mm/s, energy {energy[i, j]:.1f} mJ per cycle")

fig, axes = plt.subplots(1, 2, figsize=(8, 3.2), layout="constrained")
for ax, values, label in zip(axes, (speed, energy), ("speed (mm/s)", "energy per cycle (mJ)")):
    image = ax.pcolormesh(pushes, periods, values, shading="nearest")
    fig.colorbar(image, ax=ax, label=label)
    ax.set_xticks(pushes)
    ax.set_yticks(periods)
    ax.set_xlabel("bellow push force (N)")
    ax.set_ylabel("period (s)")
fig.savefig(out / "sweep_maps.png", dpi=120)
print(f"wrote {out / 'sweep.csv'} and {out / 'sweep_maps.png'}")
