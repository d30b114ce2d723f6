"""Beat alignment as the field's reference tools compute it, for the parity test of
conductor's ictus and F-measure: the ictus as scipy's peak finder sees them (the right wrist's
lowest points: prominence 0.01 within half a second either side, 0.2 s apart) and mir_eval's
beat F-measure (±70 ms).

usage: beat_reference.py MOTION.npy BEATS.json ICTUS.json
  MOTION.npy (T, 13, 2) at 30 Hz; BEATS.json {"beats": [s...]} (the beats within the motion);
  ICTUS.json [s...] (conductor's ictus)
  ->  JSON {scipy_ictus, f_of_ours, f_of_scipy, tempo_ratio_of_ours}
"""
import json
import sys

import mir_eval
import numpy as np
from scipy import signal

RATE_HZ = 30.0
RIGHT_WRIST = 10


def main():
    motion = np.load(sys.argv[1]).astype(np.float64).reshape(-1, 26)
    with open(sys.argv[2]) as f:
        beats = np.array(json.load(f)["beats"], dtype=np.float64)
    with open(sys.argv[3]) as f:
        ours = np.array(json.load(f), dtype=np.float64)
    y = motion[:, 2 * RIGHT_WRIST + 1]  # image y grows downwards: an ictus is a maximum
    peaks, _ = signal.find_peaks(
        y, prominence=0.01, wlen=int(2 * 0.5 * RATE_HZ) + 1, distance=int(0.2 * RATE_HZ)
    )
    scipy_ictus = peaks / RATE_HZ
    print(
        json.dumps(
            {
                "scipy_ictus": scipy_ictus.tolist(),
                "f_of_ours": mir_eval.beat.f_measure(beats, ours, 0.07),
                "f_of_scipy": mir_eval.beat.f_measure(beats, scipy_ictus, 0.07),
                "tempo_ratio_of_ours": float(np.median(np.diff(beats)) / np.median(np.diff(ours))),
            }
        )
    )


if __name__ == "__main__":
    main()
