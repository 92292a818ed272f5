"""Regenerates docs/paper_r03.png: the paper's Fig. 17–18 with handfit.

    python docs/make_figure.py    (needs `pip install .[plot]`)
"""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import handfit
import handfit.plot

fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
for ax, r03 in zip(axes, (35.0, 40.0)):
    model = handfit.HandModel.two_finger()
    cons = handfit.Constraints.paper_table1()
    shape = handfit.paper_hand_shape(r03)
    sim = handfit.Simulator(model, cons, shape, seed=7, noise=handfit.ObsNoise(position=1.0, angle=0.01, offset=1.0))
    mean, cov = handfit.RoughPrior().build(model, cons, sim.truth(0), shape)
    tracker = handfit.Tracker(
        model, cons, mean, cov, fixed_scale=1.0,
        obs_noise=handfit.ObsNoise(position=2**0.5, angle=0.01 * 2**0.5, offset=2**0.5),
        process_noise=handfit.ProcessNoise(translation=0.2, quaternion=0.002, angle=0.06),
    )
    estimates, truths = [], []
    for _ in range(56):
        truth, obs = sim.next()
        estimates.append(tracker.step(obs))
        truths.append(truth[model.index("r_0_3")])
    handfit.plot.parameter(estimates, "r_0_3", truth=np.array(truths), ax=ax)
    ax.set_title(f"finger length r_0_3, true {r03:.0f} px (scale fixed)")
    ax.set_xlabel("frame")
axes[0].set_ylabel("px")
fig.tight_layout()
fig.savefig("docs/paper_r03.png", dpi=110)
print("wrote docs/paper_r03.png")
