"""The beat trackers `conductor bench --beats` compares with, and the scoring of every tracker.

    beats_reference.py PIECES.json

PIECES.json: {"pieces": [{"name", "audio" (a wav path), "reference" (beat times, s),
"estimates": {TRACKER: [beat times, s], ...}}]}. Adds, per piece, aubio's causal tracker
(`aubio.tempo`, method "default", 1024/512 at 44.1 kHz scaled to the file's rate) and librosa's
offline `beat_track`, then scores every tracker with mir_eval 0.8 (F-measure within ±70 ms,
CMLt and AMLt at mir_eval's thresholds), over the whole piece (no trimming of the first five
seconds: a robot conducts from the first beat). Prints one JSON object:
{"pieces": [{"name", "scores": {TRACKER: {"f", "cmlt", "amlt", "beats", "seconds"}}}]}, where
"seconds" is the tracker's processing time (for the Python trackers; the Rust side times its own).
"""
import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[var] = "1"

import json
import sys
import time

import numpy as np


def aubio_beats(path):
    import aubio

    probe = aubio.source(path, 0, 512)
    rate = probe.samplerate
    probe.close()
    hop = max(64, int(round(512 * rate / 44100)))
    window = 2 * hop
    source = aubio.source(path, rate, hop)
    tracker = aubio.tempo("default", window, hop, rate)
    beats = []
    while True:
        samples, read = source()
        if tracker(samples)[0]:
            beats.append(float(tracker.get_last_s()))
        if read < hop:
            break
    return beats


def librosa_beats(path):
    import librosa

    y, sr = librosa.load(path, sr=None, mono=True)
    _, times = librosa.beat.beat_track(y=y, sr=sr, units="time")
    return [float(t) for t in times]


def score(reference, estimated):
    import mir_eval

    reference = np.asarray(reference, dtype=float)
    estimated = np.asarray(estimated, dtype=float)
    f = mir_eval.beat.f_measure(reference, estimated, f_measure_threshold=0.07)
    _, cmlt, _, amlt = mir_eval.beat.continuity(reference, estimated)
    return {"f": float(f), "cmlt": float(cmlt), "amlt": float(amlt), "beats": int(estimated.size)}


def main(path):
    with open(path) as f:
        pieces = json.load(f)["pieces"]
    out = []
    for piece in pieces:
        estimates = {name: (beats, None) for name, beats in piece["estimates"].items()}
        for name, tracker in (("aubio (online)", aubio_beats), ("librosa (offline)", librosa_beats)):
            start = time.process_time()
            beats = tracker(piece["audio"])
            estimates[name] = (beats, time.process_time() - start)
        scores = {}
        for name, (beats, seconds) in estimates.items():
            scores[name] = score(piece["reference"], beats)
            scores[name]["seconds"] = seconds
            scores[name]["estimated"] = beats
        out.append({"name": piece["name"], "scores": scores})
    json.dump({"pieces": out}, sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1])
