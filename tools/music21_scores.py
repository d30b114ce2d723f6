"""Export real scores from music21's corpus as General MIDI files with their beats, for
`conductor-train synth-dataset --scores DIR`.

For each piece: NAME.mid (one tempo throughout, the piece's first metronome mark or --bpm) and
NAME.beats.json (the beats, downbeats, time signatures and tempo, in seconds, in the layout of
the reference data's NAME.beats.json). Compound metres (6/8, 9/8, 12/8) are beaten in dotted
quarters, the others in their denominator's notes. Repeats are written out in both (music21's
MIDI writer plays them), so the beats last as long as the music; with --unexpanded they are
not, the beats end where the score's first pass does, and the audio must be cut there
(tools/bench_pieces.sh does).

usage: music21_scores.py OUT_DIR [--composer bach] [--count 20] [--bpm 90] [--max-seconds 75]
                         [--random-bpm LOW HIGH --seed N] [--unexpanded]
"""
import argparse
import json
import os
import random

from music21 import corpus, meter, stream, tempo

from beat_unit import beat_quarters


def export(score, path, out_dir, default_bpm, max_seconds, forced_bpm=None, expand=True):
    if expand:
        score = score.expandRepeats()
    marks = score.recurse().getElementsByClass(tempo.MetronomeMark)
    bpm = marks[0].getQuarterBPM() if marks and marks[0].getQuarterBPM() else default_bpm
    bpm = forced_bpm or bpm
    for m in list(marks):
        m.activeSite.remove(m)
    for part in score.parts:
        part.insert(0, tempo.MetronomeMark(number=bpm, referent=1.0))
    seconds_per_quarter = 60.0 / bpm
    measures = list(score.parts[0].getElementsByClass("Measure"))
    ts = (measures[0].timeSignature if measures else None) or meter.TimeSignature("4/4")
    signatures = {t.ratioString for t in score.recurse().getElementsByClass(meter.TimeSignature)}
    if len(signatures) > 1:
        raise ValueError("changes metre: only single-metre pieces are exported")
    unit = beat_quarters(ts.numerator, ts.denominator)
    full = ts.barDuration.quarterLength
    # The beat grid runs from the first full bar, so that a pickup holds the bar's last beats
    # and split bars (at repeats, phrase ends) keep the grid.
    pickup = measures[0].duration.quarterLength if measures else 0.0
    pickup = pickup if pickup < full else 0.0
    total = score.highestTime
    first_beat = pickup - unit * int(pickup / unit + 1e-9)
    beats, downbeats = [], []
    q = first_beat
    while q < total - 1e-9:
        beats.append(q * seconds_per_quarter)
        if abs(((q - pickup) / full) - round((q - pickup) / full)) < 1e-9 and q >= pickup - 1e-9:
            downbeats.append(q * seconds_per_quarter)
        q += unit
    signatures = [[ts.numerator, ts.denominator, 0.0]]
    # The MIDI file ends with the last note, not with the rests after it: beats beyond the
    # sound would mark silence as beats.
    notes = score.flatten().notes
    sounding = max((n.offset + n.duration.quarterLength for n in notes), default=0.0)
    end = min(score.highestTime, sounding) * seconds_per_quarter
    if end > max_seconds:
        return None
    name = path.replace("/", "_").replace(".", "_")
    score.write("midi", fp=os.path.join(out_dir, name + ".mid"))
    with open(os.path.join(out_dir, name + ".beats.json"), "w") as f:
        json.dump({
            "source": "music21 corpus: " + path,
            "beats": [round(b, 6) for b in beats if b < end],
            "downbeats": [d for d in downbeats if d < end],
            "time_signatures": signatures,
            "tempo_changes": [[0.0, bpm]],
        }, f, indent=1)
    return name, end


def main():
    p = argparse.ArgumentParser()
    p.add_argument("out_dir")
    p.add_argument("--composer", default="bach")
    p.add_argument("--count", type=int, default=20)
    p.add_argument("--bpm", type=float, default=90.0)
    p.add_argument("--max-seconds", type=float, default=75.0)
    p.add_argument("--random-bpm", type=float, nargs=2, metavar=("LOW", "HIGH"),
                   help="each piece at a tempo drawn log-uniformly (quarter notes per minute)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--unexpanded", action="store_true",
                   help="leave repeats out of the beats (the MIDI still plays them)")
    a = p.parse_args()
    os.makedirs(a.out_dir, exist_ok=True)
    rng = random.Random(a.seed)
    done = 0
    for path in sorted(str(x) for x in corpus.getComposer(a.composer)):
        if done >= a.count:
            break
        if not path.endswith((".mxl", ".xml", ".krn", ".abc")):
            continue
        rel = path.split("/corpus/")[-1]
        try:
            parsed = corpus.parse(rel)
        except Exception as e:  # a corpus file music21 cannot read is skipped
            print(f"skipped {rel}: {e}")
            continue
        # A collection of tunes (an ABC book) is an Opus: each of its scores is a piece.
        if isinstance(parsed, stream.Opus):
            scores = [(s, f"{rel}/{k}") for k, s in enumerate(parsed.scores)]
        else:
            scores = [(parsed, rel)]
        for score, name in scores:
            if done >= a.count:
                break
            forced = None
            if a.random_bpm:
                low, high = a.random_bpm
                forced = low * (high / low) ** rng.random()
            try:
                result = export(score, name, a.out_dir, a.bpm, a.max_seconds, forced,
                                not a.unexpanded)
            except Exception as e:  # a score music21 cannot expand or write is skipped
                print(f"skipped {name}: {e}")
                continue
            if result:
                done += 1
                print(f"{result[0]}: {result[1]:.1f} s")


if __name__ == "__main__":
    main()
