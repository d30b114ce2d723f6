"""Reference timings for `conductor bench`: librosa's mel features and onnxruntime's generator.

Run by the benchmark itself, one thread, on the very inputs the Rust side timed. Prints one JSON
object: {"best_s": ..., "median_s": ..., "runs": N}.

    reference.py mel AUDIO.npy RUNS
    reference.py generate MODEL.onnx MEL.npy NOISE.npy RUNS
"""
import os

# One thread everywhere, before numpy or onnxruntime start their pools.
for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[var] = "1"

import json
import statistics
import sys
import time

import numpy as np


def timed(fn, runs):
    fn()  # warm-up: imports, caches, JIT
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return {"best_s": min(times), "median_s": statistics.median(times), "runs": runs}


def bench_mel(audio_path, runs):
    import librosa

    y = np.load(audio_path).astype(np.float32)

    def features():
        mel = librosa.feature.melspectrogram(y=y, sr=22050, n_fft=2048, hop_length=256, n_mels=128)
        return librosa.power_to_db(mel, ref=np.max)

    return timed(features, runs)


def bench_generate(model_path, mel_path, noise_path, runs):
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    session = ort.InferenceSession(model_path, options, providers=["CPUExecutionProvider"])
    feeds = {"mel": np.load(mel_path).astype(np.float32), "noise": np.load(noise_path).astype(np.float32)}
    return timed(lambda: session.run(["motion"], feeds), runs)


def main(argv):
    if len(argv) >= 3 and argv[0] == "mel":
        result = bench_mel(argv[1], int(argv[2]))
    elif len(argv) >= 5 and argv[0] == "generate":
        result = bench_generate(argv[1], argv[2], argv[3], int(argv[4]))
    else:
        print(__doc__, file=sys.stderr)
        return 2
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
