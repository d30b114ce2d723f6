"""Export real scores from music21's corpus as General MIDI files with their beats, for
`conductor-train synth-dataset --scores DIR`.

For each piece: NAME.mid (one tempo throughout, the piece's first metronome mark or --bpm) and
NAME.beats.json (the beats, downbeats, time signatures and tempo, in seconds, in the layout of
the reference data's NAME.beats.json). Compound metres (6/8, 9/8, 12/8) are beaten in dotted
quarters, the others in their denominator's notes.

usage: music21_scores.py OUT_DIR [--composer bach] [--count 20] [--bpm 90] [--max-seconds 75]
"""
import argparse
import json
import os

from music21 import corpus, meter, tempo


def beat_unit_quarters(ts):
    """Quarter notes per conducted beat."""
    if ts.numerator in (6, 9, 12) and ts.denominator == 8:
        return 1.5
    return 4.0 / ts.denominator


def export(path, out_dir, default_bpm, max_seconds):
    score = corpus.parse(path)
    marks = score.recurse().getElementsByClass(tempo.MetronomeMark)
    bpm = marks[0].getQuarterBPM() if marks and marks[0].getQuarterBPM() else default_bpm
    for m in list(marks):
        m.activeSite.remove(m)
    for part in score.parts:
        part.insert(0, tempo.MetronomeMark(number=bpm, referent=1.0))
    seconds_per_quarter = 60.0 / bpm
    measures = list(score.parts[0].getElementsByClass("Measure"))
    ts = (measures[0].timeSignature if measures else None) or meter.TimeSignature("4/4")
    if len(score.recurse().getElementsByClass(meter.TimeSignature)) > len(score.parts):
        raise ValueError("changes metre: only single-metre pieces are exported")
    unit = beat_unit_quarters(ts)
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
    end = score.highestTime * seconds_per_quarter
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
    a = p.parse_args()
    os.makedirs(a.out_dir, exist_ok=True)
    done = 0
    for path in sorted(str(x) for x in corpus.getComposer(a.composer)):
        if done >= a.count:
            break
        if not path.endswith((".mxl", ".xml", ".krn")):
            continue
        rel = path.split("/corpus/")[-1]
        try:
            result = export(rel, a.out_dir, a.bpm, a.max_seconds)
        except Exception as e:  # a corpus file music21 cannot read or write is skipped
            print(f"skipped {rel}: {e}")
            continue
        if result:
            done += 1
            print(f"{result[0]}: {result[1]:.1f} s")


if __name__ == "__main__":
    main()
