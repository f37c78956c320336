"""Find the piano keyboard in video frames and name its keys.

The keyboard is found from its most distinctive structure, the row of black
keys: narrow dark blobs of equal size whose tops (back edge) and bottoms lie on
two lines and whose spacing follows the 2+3 pattern of an octave. Matching the
blobs to that pattern gives each black key's rectified position, from which a
first homography is fitted (so perspective and rotation are handled, and keys
are placed from the image rather than by interpolating between corners). It is
refitted on the gaps between white keys, which lie on the key plane (black-key
tops stand above it and shift with parallax), with a near-minimax fit that
spreads lens distortion over the keyboard. The back and front edges are
refined on the rectified image, the white keys are followed outwards to the
ends of the keyboard (or the frame edge), the instrument is chosen by the keys
each candidate mispredicts, and the fit is verified key by key (never silently
wrong: an unreliable fit is an error unless explicitly allowed). A radial lens term
is fitted where the key row is bent (barrel or pincushion).

Modules, in pipeline order (import them by name; this package re-exports nothing):

- ``geometry``: ``KeyboardGeometry`` / ``KeyboardLayout`` / ``Lens``, the result: the quad,
  the key names, the lens and the homography to rectified coordinates; what other stages use.
- ``orientation``: ``Orientation``, how the frames are turned so that the keyboard is upright
  (quarter turns, mirrored, an angle); applied to every frame the pipeline decodes.
- ``detect``: the driver, ``detect_keyboard`` (frames) and ``detect_keyboard_in_video``;
  combines frames, looks for the keyboard in each orientation and keeps the one the evidence
  chooses (an unsettled one is an unreliable fit).
- ``upright``: the keyboard of an image that shows it upright: runs the steps below and rejects
  what is not a keyboard.
- ``pattern``: the black-key pattern of an octave and the 1-D match of blob positions to it.
- ``rows``: the black-key row in the combined image (dark blobs on two lines, matched to the pattern).
- ``rectified``: the image resampled in rectified key coordinates, where the later steps measure.
- ``fit``: the homographies: first from the black keys, then refitted on the white-key gaps.
- ``edges``: the back and front edges of the keys, refined on the rectified image.
- ``extent``: the two ends, white keys followed outwards until the keyboard or the frame ends.
- ``layout``: naming the keys: the instrument (size, lowest key) whose lattice the image shows, by
  evidence per key; the piece's pitch range breaks ties and names a run cut by the frame.
- ``verify``: the fit checked key by key (``KeyboardFit``, ``video.json``'s ``keyboard.fit``);
  ``KeyboardFitError`` where it is unreliable.
- ``evaluate``: accuracy against annotated frames or a synthetic video's truth.
- ``draw``: the debug image (quad, key outlines and names, the worst residuals, the verdict).
"""
