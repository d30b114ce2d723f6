"""The M²S-GAN evaluation metrics as the official code computes them (scipy Welch, torch-style
pooling), written with numpy/scipy for the parity test of conductor's metrics.

usage: official_metrics.py PRED.npy TRUTH.npy  ->  JSON {mse, rde, sce, sd, sd_truth, sdp}
"""
import json
import sys

import numpy as np
from scipy import signal


def rde(pred, truth):
    def mean_psd(m):
        flat = m.reshape(m.shape[0], -1)
        return sum(signal.welch(flat[:, j], 30)[1] for j in range(flat.shape[1])) / flat.shape[1]

    diff = mean_psd(truth)[6:26] - mean_psd(pred)[6:26]
    return float(np.log((diff ** 2).mean() * 1e7 + 1))


def sce(pred, truth):
    def contour(m):
        v = np.zeros_like(m)
        v[1:] = m[:-1] - m[1:]
        speed = np.abs(v.reshape(m.shape[0], -1).mean(axis=1))
        windows = (len(speed) - 60) // 30 + 1
        return np.array([speed[30 * w:30 * w + 60].mean() for w in range(windows)])

    return float(np.log(((contour(pred) - contour(truth)) ** 2).mean() * 1e7 + 1))


def sd(m):
    return float(m.reshape(m.shape[0], -1).std(axis=0, ddof=1).mean())


def main():
    pred = np.load(sys.argv[1]).astype(np.float64)
    truth = np.load(sys.argv[2]).astype(np.float64)
    out = {
        "mse": float(((pred - truth) ** 2).mean()),
        "rde": rde(pred, truth),
        "sce": sce(pred, truth),
        "sd": sd(pred),
        "sd_truth": sd(truth),
    }
    out["sdp"] = 100 * out["sd"] / out["sd_truth"]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
