"""Split exported scores (tools/music21_scores.py's NAME.mid + NAME.beats.json) into a training
and a held-out folder for `conductor-train synth-dataset --scores`: every tenth piece in name
order, from the sixth, is held out; pieces of more than four beats a bar (no conducted pattern)
or whose median beat is slower than 42 BPM are left out of both.

usage: split_scores.py SRC_DIR TRAIN_DIR HELD_OUT_DIR
"""
import json
import os
import shutil
import statistics
import sys

SLOWEST_BPM = 42.0
MOST_BEATS_PER_BAR = 4


def reason_to_leave_out(beats):
    """Why a piece is not conducted by the trackers' training, or None."""
    times, downbeats = beats["beats"], beats["downbeats"]
    if len(times) < 8:
        return "fewer than 8 beats"
    per_bar = [sum(1 for t in times if a <= t < b) for a, b in zip(downbeats, downbeats[1:])]
    if per_bar and statistics.median(per_bar) > MOST_BEATS_PER_BAR:
        return f"more than {MOST_BEATS_PER_BAR} beats a bar"
    gap = statistics.median(b - a for a, b in zip(times, times[1:]))
    if gap > 60.0 / SLOWEST_BPM:
        return f"beats slower than {SLOWEST_BPM:.0f} BPM"
    return None


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    src, train, held_out = sys.argv[1:]
    for d in (train, held_out):
        os.makedirs(d, exist_ok=True)
    names = sorted(f[: -len(".mid")] for f in os.listdir(src) if f.endswith(".mid"))
    counts = {train: 0, held_out: 0}
    left_out = {}
    for i, name in enumerate(names):
        with open(os.path.join(src, name + ".beats.json")) as f:
            why = reason_to_leave_out(json.load(f))
        if why:
            left_out[why] = left_out.get(why, 0) + 1
            continue
        dst = held_out if i % 10 == 5 else train
        for ext in (".mid", ".beats.json"):
            shutil.copy(os.path.join(src, name + ext), os.path.join(dst, name + ext))
        counts[dst] += 1
    print(f"{counts[train]} to {train}, {counts[held_out]} to {held_out}; left out: {left_out}")


if __name__ == "__main__":
    main()
