"""MediaPipe 0.10.14 Hands (video mode, model complexity 1) frames/s on a video's frames.

Runs inside .venv-mediapipe (not the project's venv); prints one JSON line: ``fps`` over the
whole loop, the video's decoding and the colour conversion included (as `apfd extract` is timed
over everything it does), from the graph's creation on; ``fps_process`` over its
``process`` calls alone, as earlier reports gave it.
"""

import json
import sys
import time

import cv2

t_start = time.perf_counter()
import mediapipe as mp  # noqa: E402  (its import is part of its cost, as apfd's is of apfd's)

video, max_frames = sys.argv[1], int(sys.argv[2])
hands = mp.solutions.hands.Hands(static_image_mode=False, max_num_hands=2, model_complexity=1)
cap = cv2.VideoCapture(video)
n, busy = 0, 0.0
while n < max_frames:
    ok, frame = cap.read()
    if not ok:
        break
    rgb = cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
    t0 = time.perf_counter()
    hands.process(rgb)
    busy += time.perf_counter() - t0
    n += 1
wall = time.perf_counter() - t_start
print(json.dumps({"frames": n, "fps": n / wall, "fps_process": n / busy, "wall_s": wall}))
