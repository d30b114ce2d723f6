"""Re-time exported scores (tools/music21_scores.py's NAME.mid + NAME.beats.json) so that each
piece's conducted beat, not its quarter note, is at a tempo drawn log-uniformly from a range.

music21_scores.py --random-bpm draws quarter notes per minute whatever the metre, so a reel in
2/2 (beaten in halves) and the same reel in 2/4 (beaten in quarters) get the same surface of
eighths at the same speeds with beats an octave apart: for a beat network that is label noise on
the metrical level. Drawn per beat, the 2/2 reel's eighths run twice as fast as the 2/4 one's
for the same beat tempo, as they are played.

Each MIDI file's tempo events are rewritten in place (a file whose tempo changes is refused) and
its beats, downbeats and tempo scaled alike; the draw depends on --seed and the piece's name
only, so a piece gets the same tempo in whichever folder it is.

usage: retime_scores.py SRC_DIR DST_DIR --beat-bpm LOW HIGH [--seed N]
"""
import argparse
import hashlib
import json
import os
import struct
import sys

from beat_unit import beat_quarters

MICROSECONDS_PER_MINUTE = 60_000_000


def read_varlen(data, i):
    """A MIDI variable-length quantity at data[i]: (value, next index)."""
    value = 0
    while True:
        byte = data[i]
        i += 1
        value = (value << 7) | (byte & 0x7F)
        if byte < 0x80:
            return value, i


def tempo_event_offsets(midi):
    """Offsets of the 3 data bytes of every Set Tempo event (FF 51 03) of a standard MIDI file."""
    if midi[:4] != b"MThd":
        raise ValueError("not a standard MIDI file (no MThd)")
    header_len = struct.unpack(">I", midi[4:8])[0]
    i = 8 + header_len
    offsets = []
    while i < len(midi):
        kind, length = midi[i:i + 4], struct.unpack(">I", midi[i + 4:i + 8])[0]
        start, end = i + 8, i + 8 + length
        if kind == b"MTrk":
            j, status = start, None
            while j < end:
                _, j = read_varlen(midi, j)
                if midi[j] >= 0x80:
                    status = midi[j]
                    j += 1
                if status is None:
                    raise ValueError(f"running status with no status byte at {j}")
                if status == 0xFF:
                    meta = midi[j]
                    size, j = read_varlen(midi, j + 1)
                    if meta == 0x51 and size == 3:
                        offsets.append(j)
                    j += size
                    status = None
                elif status in (0xF0, 0xF7):
                    size, j = read_varlen(midi, j)
                    j += size
                    status = None
                else:
                    j += 1 if status & 0xF0 in (0xC0, 0xD0) else 2
        i = end
    return offsets


def draw_beat_bpm(name, low, high, seed):
    """A tempo log-uniform in [low, high], fixed by the seed and the piece's name."""
    digest = hashlib.sha256(f"{seed}:{name}".encode()).digest()
    u = int.from_bytes(digest[:8], "big") / 2**64
    return low * (high / low) ** u


def retime(src_dir, dst_dir, name, low, high, seed):
    """Writes NAME re-timed into dst_dir; returns (old, new) beats per minute."""
    with open(os.path.join(src_dir, name + ".beats.json")) as f:
        beats = json.load(f)
    with open(os.path.join(src_dir, name + ".mid"), "rb") as f:
        midi = bytearray(f.read())
    if len(beats["tempo_changes"]) != 1:
        raise ValueError("its tempo changes")
    numerator, denominator = beats["time_signatures"][0][:2]
    unit = beat_quarters(numerator, denominator)
    old_quarter_bpm = beats["tempo_changes"][0][1]
    new_beat_bpm = draw_beat_bpm(name, low, high, seed)
    new_quarter_bpm = new_beat_bpm * unit
    offsets = tempo_event_offsets(midi)
    if not offsets:
        raise ValueError("its MIDI file has no tempo event")
    if len({bytes(midi[o:o + 3]) for o in offsets}) != 1:
        raise ValueError("its MIDI file changes tempo")
    micros = round(MICROSECONDS_PER_MINUTE / new_quarter_bpm)
    for o in offsets:
        midi[o:o + 3] = micros.to_bytes(3, "big")
    # The MIDI file's tempo is rounded to whole microseconds a quarter: the beats follow it.
    scale = (MICROSECONDS_PER_MINUTE / old_quarter_bpm) / micros
    exact_quarter_bpm = MICROSECONDS_PER_MINUTE / micros
    beats["beats"] = [round(t / scale, 6) for t in beats["beats"]]
    beats["downbeats"] = [t / scale for t in beats["downbeats"]]
    beats["time_signatures"] = [[n, d, t / scale] for n, d, t in beats["time_signatures"]]
    beats["tempo_changes"] = [[0.0, exact_quarter_bpm]]
    beats["source"] += f" (re-timed: beat at {exact_quarter_bpm / unit:.1f} BPM)"
    with open(os.path.join(dst_dir, name + ".mid"), "wb") as f:
        f.write(midi)
    with open(os.path.join(dst_dir, name + ".beats.json"), "w") as f:
        json.dump(beats, f, indent=1)
    return old_quarter_bpm / unit, exact_quarter_bpm / unit


def main():
    p = argparse.ArgumentParser()
    p.add_argument("src_dir")
    p.add_argument("dst_dir")
    p.add_argument("--beat-bpm", type=float, nargs=2, metavar=("LOW", "HIGH"), required=True,
                   help="the range of the beat's tempo, beats per minute (log-uniform)")
    p.add_argument("--seed", type=int, default=1)
    a = p.parse_args()
    low, high = a.beat_bpm
    if not 0 < low <= high:
        sys.exit(f"--beat-bpm {low} {high}: need 0 < LOW <= HIGH")
    os.makedirs(a.dst_dir, exist_ok=True)
    names = sorted(f[:-4] for f in os.listdir(a.src_dir) if f.endswith(".mid"))
    done = 0
    for name in names:
        try:
            old, new = retime(a.src_dir, a.dst_dir, name, low, high, a.seed)
        except (OSError, ValueError, KeyError, IndexError) as e:
            print(f"skipped {name}: {e}")
            continue
        done += 1
        print(f"{name}: beat {old:.1f} -> {new:.1f} BPM")
    print(f"{done} of {len(names)} pieces re-timed into {a.dst_dir}")


if __name__ == "__main__":
    main()
