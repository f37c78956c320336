"""MediaPipe 0.10.14 Hands (video mode, model complexity 1) frames/s on a video's frames.

Runs inside .venv-mediapipe (not the project's venv); prints one JSON line.
"""

import json
import sys
import time

import cv2
import mediapipe as mp

video, max_frames = sys.argv[1], int(sys.argv[2])
cap = cv2.VideoCapture(video)
hands = mp.solutions.hands.Hands(static_image_mode=False, max_num_hands=2, model_complexity=1)
n, busy = 0, 0.0
while n < max_frames:
    ok, frame = cap.read()
    if not ok:
        break
    t0 = time.perf_counter()
    hands.process(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))
    busy += time.perf_counter() - t0
    n += 1
print(json.dumps({"frames": n, "fps": n / busy}))
