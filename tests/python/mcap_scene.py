"""A recording's run.mcap read with the `mcap` package (Foxglove's own reader), checked as
Foxglove's 3D panel would use it. Prints JSON: messages per topic, each topic's schema name,
whether every frame's parent is known, how far the measured robot's body origins (its
foxglove.FrameTransforms chained from the world) are from robot_points.npy at the same control
cycle, and what /robot, /figure, /beats and /audio hold.

Usage: mcap_scene.py RECORDING_DIR
"""

import base64
import json
import sys
import wave
from collections import Counter
from pathlib import Path

import numpy as np
from mcap.reader import make_reader


def quaternion_matrix(q):
    x, y, z, w = q["x"], q["y"], q["z"], q["w"]
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def main():
    recording = Path(sys.argv[1])
    points = np.load(recording / "robot_points.npy")
    joints = json.loads((recording / "joints.json").read_text())
    bodies = joints["right_hand_point"]  # the bodies come first, then the wrists
    # What /beats and /audio should hold: the file's beats and music heard during the run.
    heard = np.load(recording / "time_s.npy")
    first, last = float(heard.min()), float(heard.max())
    known = json.loads((recording / "beats.json").read_text())["beats"]
    with wave.open(str(recording / "audio.wav")) as w:
        music_s = w.getnframes() / w.getframerate()

    topics = Counter()
    schemas = {}
    cycle_of_time = {}
    measured_tf = []
    frames_known = {"world"}
    orphans = set()
    robot_entities = []
    figure_points = []
    beats = []
    audio_samples = 0
    audio_rates = set()
    with open(recording / "run.mcap", "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            topic = channel.topic
            topics[topic] += 1
            schemas[topic] = schema.name
            data = json.loads(message.data)
            if topic == "/joints/measured":
                cycle_of_time[message.log_time] = topics[topic] - 1
            elif topic == "/tf":
                for t in data["transforms"]:
                    if t["parent_frame_id"] not in frames_known:
                        orphans.add(t["child_frame_id"])
                    frames_known.add(t["child_frame_id"])
                if data["transforms"][-1]["child_frame_id"].startswith("measured/"):
                    measured_tf.append((message.log_time, data["transforms"]))
            elif topic == "/robot":
                robot_entities.extend(data["entities"])
            elif topic == "/figure":
                entity = data["entities"][0]
                figure_points.append(len(entity["spheres"]))
            elif topic == "/beats":
                beats.append(data["audio_s"])
            elif topic == "/audio":
                raw = base64.b64decode(data["data"])
                audio_samples += len(raw) // 2
                audio_rates.add(data["sample_rate"])

    # The measured robot's body origins from its transforms, against robot_points.npy.
    worst = 0.0
    compared = 0
    for log_time, transforms in measured_tf:
        cycle = cycle_of_time.get(log_time)
        if cycle is None:
            continue
        world = {"world": (np.eye(3), np.zeros(3))}
        origins = []
        for t in transforms:
            r0, p0 = world[t["parent_frame_id"]]
            r = quaternion_matrix(t["rotation"])
            p = np.array([t["translation"][k] for k in "xyz"])
            world[t["child_frame_id"]] = (r0 @ r, p0 + r0 @ p)
            origins.append(p0 + r0 @ p)
        origins = np.array(origins)
        assert len(origins) == bodies, (len(origins), bodies)
        worst = max(worst, float(np.abs(origins - points[cycle, :bodies]).max()))
        compared += 1

    print(
        json.dumps(
            {
                "topics": topics,
                "schemas": schemas,
                "orphan_frames": sorted(orphans),
                "frames": len(frames_known),
                "measured_transforms_compared": compared,
                "worst_origin_difference_m": worst,
                "robot_entities": len(robot_entities),
                "robot_frames_locked": all(e["frame_locked"] for e in robot_entities),
                "robot_shapes": sum(
                    len(e["cubes"]) + len(e["spheres"]) + len(e["cylinders"])
                    for e in robot_entities
                ),
                "figure_joints": sorted(set(figure_points)),
                "beats": len(beats),
                "beats_heard": sum(first <= b <= last for b in known),
                "beats_increasing": all(a < b for a, b in zip(beats, beats[1:])),
                "audio_s": audio_samples / max(audio_rates) if audio_rates else 0.0,
                "audio_rates": sorted(audio_rates),
                "audio_heard_s": max(0.0, min(last, music_s) - max(first, 0.0)),
                "bodies": bodies,
            }
        )
    )


if __name__ == "__main__":
    main()
