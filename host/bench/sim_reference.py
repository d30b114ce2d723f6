"""Reference timing for `conductor bench --sim`: MuJoCo 3.17.0 stepping the same MJCF.

    sim_reference.py MJCF SECONDS

Steps the robot for SECONDS of simulated time at the file's time step, its position actuators
driven by the same conducting beat the simulator's servos get, 10 steps (one 100 Hz control
period) per call of mj_step so that Python's loop is not what is timed. Prints
{"best_s": wall time, "median_s": wall time, "runs": 1, "steps": n}.
"""
import json
import math
import sys
import time

import mujoco


def main(path, seconds):
    model = mujoco.MjModel.from_xml_path(path)
    data = mujoco.MjData(model)
    periods = int(round(float(seconds) / (10 * model.opt.timestep)))
    mid = [1.0, 0.6, 0.0, 1.0, 1.0, 0.6, 0.0, 1.0, 0.0, 0.1][: model.nu]
    amplitude = [0.5, 0.25, 0.2, 0.4]
    start = time.perf_counter()
    for k in range(periods):
        t = k * 10 * model.opt.timestep
        for i in range(model.nu):
            data.ctrl[i] = mid[i] + amplitude[i % 4] * math.sin(2 * math.pi * t + 0.3 * i)
        mujoco.mj_step(model, data, nstep=10)
    wall = time.perf_counter() - start
    print(json.dumps({"best_s": wall, "median_s": wall, "runs": 1, "steps": periods * 10}))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
