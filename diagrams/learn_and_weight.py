"""Learn an HSMM from the LASA S-shape demonstrations and plot every mechanism's weights.

    python diagrams/learn_and_weight.py --out outputs/learn_and_weight
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hsmm_drake.data import load_lasa  # noqa: E402
from hsmm_drake.learning import GaussianHSMM  # noqa: E402
from hsmm_drake.weighting import make_weighting  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("outputs/learn_and_weight"))
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    demos, _ = load_lasa("Sshape", 200)
    model = GaussianHSMM(6).fit(demos)
    names = ["time", "gmm", "hmm", "thmm", "hsmm", "thsmm"]
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 9), sharex=True)
    for ax, name in zip(axes, names):
        ax.plot(make_weighting(name, model).run(demos[0]))
        ax.set_ylabel(name)
    axes[-1].set_xlabel("step")
    fig.suptitle("weights h_i on the first demonstration")
    path = args.out / "weights.png"
    fig.savefig(path, dpi=100)
    print(f"weights: {path}")


if __name__ == "__main__":
    main()
