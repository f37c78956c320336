"""Hand detection and tracking with MediaPipe's palm and landmark models (ONNX).

``HandDetector.detect`` finds at most two labelled hands in a still image;
``track_video`` follows them through a video into a ``HandTrack``;
``evaluate_folder`` scores the detector on VOC-annotated images.
"""

from apfd.hands.detect import Hand, HandDetector
from apfd.hands.evaluate import evaluate_folder
from apfd.hands.track import HandTrack, track_video

__all__ = ["Hand", "HandDetector", "HandTrack", "evaluate_folder", "track_video"]
