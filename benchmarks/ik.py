"""Inverse-kinematics accuracy: the worst end-effector error over random reachable targets.

Moves the arm under motor control (physics running) along Cartesian paths to N targets over the
table (the same distribution as tests/test_sim.py) and prints the worst and median residuals.

    python benchmarks/ik.py [--targets 50] [--seed 0]
"""

import argparse
import time

import numpy as np

from litebot.rotations import euler_xyz_to_quat, pose_to_matrix
from litebot.sim import World
from litebot.sim.panda import pose_error


def targets(n, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        x = rng.uniform(0.3, 0.6)
        position = [x, rng.uniform(-0.2, 0.2), rng.uniform(0.5, 0.82 - 0.5 * x)]
        euler = [np.pi + rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-np.pi / 2, np.pi / 2)]
        yield pose_to_matrix(position, euler_xyz_to_quat(euler))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    errors, seconds = [], []
    with World(image_size=32) as world:
        for X in targets(args.targets, args.seed):
            t0 = time.perf_counter()
            world.move_to(X)
            seconds.append(time.perf_counter() - t0)
            errors.append(pose_error(world.ee_pose(), X))
    errors = np.array(errors)
    print(f"{args.targets} targets, motor control along Cartesian paths (seed {args.seed})")
    print(f"| | worst | median |\n|---|---|---|")
    print(f"| position error (mm) | {errors[:, 0].max() * 1e3:.4f} | {np.median(errors[:, 0]) * 1e3:.4f} |")
    print(f"| rotation error (deg) | {np.rad2deg(errors[:, 1].max()):.4f} | {np.rad2deg(np.median(errors[:, 1])):.4f} |")
    print(f"| time per move (s) | {max(seconds):.3f} | {np.median(seconds):.3f} |")


if __name__ == "__main__":
    main()
