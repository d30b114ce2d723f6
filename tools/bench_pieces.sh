#!/usr/bin/env bash
# The pieces of README's "Keeping time" tables: music21 scores of composers the bundled models
# never heard, rendered by fluidsynth with the FluidR3 SoundFont (not the dataset's TimGM6mb),
# cut where their exported beats end (exported --unexpanded: the beats of the first pass only),
# plus Mozart K. 156 made 1.2x faster from 30 s (a tempo change). With --more, also the first
# 60 s of every other single-metre piece of the same three composers in the corpus (about 25
# more: the wider bench, where one piece moves the median less). Then:
#   conductor bench --beats --pieces DIR      conductor bench --conduct --pieces DIR
# Needs: pip music21==10.5.1; apt fluidsynth fluid-soundfont-gm sox.
# usage: tools/bench_pieces.sh DIR [--more]
set -euo pipefail
out=${1:?usage: tools/bench_pieces.sh DIR [--more]}
more=${2:-}
here="$(cd "$(dirname "$0")" && pwd)"
scores="$(mktemp -d)"
trap 'rm -rf "$scores"' EXIT
mkdir -p "$out"
for composer in haydn mozart monteverdi; do
  python3 "$here/music21_scores.py" "$scores" --composer "$composer" --count 2 --max-seconds 90 --unexpanded
done
python3 "$here/music21_scores.py" "$scores" --composer joplin --count 1 --max-seconds 400 --unexpanded
for mid in "$scores"/*.mid; do
  name=$(basename "$mid" .mid)
  end=$(python3 -c "import json,sys; b=json.load(open(sys.argv[1]))['beats']; print(b[-1] + b[-1] - b[-2])" "$scores/$name.beats.json")
  fluidsynth -ni -g 0.8 -F "$scores/$name.wav" -r 44100 /usr/share/sounds/sf2/FluidR3_GM.sf2 "$mid" >/dev/null
  sox "$scores/$name.wav" -c 1 -r 22050 "$out/$name.wav" trim 0 "$end" norm -1
  cp "$scores/$name.beats.json" "$out/"
done
python3 - "$out" <<'PY'
import json, subprocess, sys
out = sys.argv[1]
src = f"{out}/mozart_k156_movement4_mxl"
beats = json.load(open(src + ".beats.json"))
change = next(b for b in beats["beats"] if b >= 30.0)
subprocess.run(["sox", src + ".wav", f"{out}/.a.wav", "trim", "0", str(change)], check=True)
subprocess.run(["sox", src + ".wav", f"{out}/.b.wav", "trim", str(change), "tempo", "-m", "1.2"], check=True)
subprocess.run(["sox", f"{out}/.a.wav", f"{out}/.b.wav", f"{out}/mozart_k156_tempo_change.wav"], check=True)
subprocess.run(["rm", f"{out}/.a.wav", f"{out}/.b.wav"], check=True)
faster = lambda t: t if t < change else change + (t - change) / 1.2
beats["beats"] = [faster(b) for b in beats["beats"]]
beats["downbeats"] = [faster(b) for b in beats["downbeats"]]
beats["tempo_changes"] = [[0.0, 90.0], [change, 108.0]]
beats["source"] += f" (1.2x faster from {change:.2f} s, sox tempo)"
json.dump(beats, open(f"{out}/mozart_k156_tempo_change.beats.json", "w"), indent=1)
PY
cp "$here/../models/demo/bach-bwv101.7.flac" "$here/../models/demo/bach-bwv101.7.beats.json" "$out/"
if [ "$more" = "--more" ]; then
  rm -rf "$scores"/*
  for composer in haydn mozart monteverdi; do
    python3 "$here/music21_scores.py" "$scores" --composer "$composer" --count 12 --max-seconds 900 --unexpanded
  done
  for mid in "$scores"/*.mid; do
    name=$(basename "$mid" .mid)
    [ -e "$out/$name.wav" ] && continue
    # The first 61 s only: fluidsynth stops when head has had them (some exports' MIDI files
    # end hours after their last note).
    fluidsynth -ni -g 0.8 -T raw -F /dev/stdout -r 44100 /usr/share/sounds/sf2/FluidR3_GM.sf2 "$mid" 2>/dev/null \
      | head -c $((61 * 44100 * 4)) > "$scores/$name.raw" || true
    end=$(python3 - "$scores/$name.beats.json" "$out/$name.beats.json" <<'PY'
import json, sys
beats = json.load(open(sys.argv[1]))
end = min(60.0, beats["beats"][-1])
beats["beats"] = [b for b in beats["beats"] if b <= end]
beats["downbeats"] = [b for b in beats["downbeats"] if b <= end]
beats["source"] += " (its first 60 s)"
json.dump(beats, open(sys.argv[2], "w"), indent=1)
print(end + 0.3)
PY
)
    sox -t raw -r 44100 -e signed -b 16 -c 2 "$scores/$name.raw" -c 1 -r 22050 "$out/$name.wav" trim 0 "$end" norm -1
  done
fi
echo "pieces in $out"
