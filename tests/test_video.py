"""Decoding: strided iteration, keyframe-aware random access, cheap sampling."""

from __future__ import annotations

import numpy as np

import pytest

from apfd.errors import InputError
from apfd.sparse_decode import cheap_sample_indices, decode_cost, keyframe_indices, read_frames, sample_frame_indices
from apfd.video import LazyFrame, as_bgr, iter_frames, iter_lazy_frames, probe


def test_strided_iteration_yields_the_same_frames(sample_dir) -> None:
    video = sample_dir / "video.mp4"
    full = dict(iter_frames(video, 0, 40))
    strided = dict(iter_frames(video, 3, 40, step=4))
    assert list(strided) == list(range(3, 40, 4))
    for i, frame in strided.items():
        np.testing.assert_array_equal(frame, full[i])


def test_lazy_frames_are_the_same_frames_as_opencv_reads(sample_dir) -> None:
    # the tracker's decoder (PyAV, converted on demand) gives OpenCV's pixels, frame for frame
    video = sample_dir / "video.mp4"
    cv = dict(iter_frames(video))
    lazy = list(iter_lazy_frames(video))
    assert [i for i, _ in lazy] == list(cv) == list(range(probe(video).n_frames))
    for i, frame in lazy[:: max(1, len(lazy) // 12)]:
        assert isinstance(frame, LazyFrame)
        np.testing.assert_array_equal(as_bgr(frame), cv[i])
        assert as_bgr(frame) is as_bgr(frame)  # converted once
    assert [i for i, _ in iter_lazy_frames(video, step=4)] == list(range(0, len(cv), 4))
    assert as_bgr(cv[0]) is cv[0]  # plain arrays pass through


def test_lazy_frames_of_a_damaged_video(tmp_path, sample_dir) -> None:
    whole = (sample_dir / "video.mp4").read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(whole[: len(whole) // 3])
    try:
        n = sum(1 for _ in iter_lazy_frames(cut))
    except InputError:
        n = 0  # the container itself is unreadable: a one-line error
    assert n < probe(sample_dir / "video.mp4").n_frames  # a damaged stream ends where it breaks
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(b"not a video" * 100)
    with pytest.raises(InputError, match="cannot decode video"):
        list(iter_lazy_frames(junk))


def test_random_access_matches_sequential_decode(sample_dir) -> None:
    video = sample_dir / "video.mp4"
    info = probe(video)
    keys = keyframe_indices(video, info.fps)
    assert keys and keys[0] == 0 and all(0 <= k < info.n_frames for k in keys)
    wanted = sorted({0, 1, 37, info.n_frames // 2, info.n_frames - 1, *keys[:3]})
    got = read_frames(video, reversed(wanted))  # any order in
    seq = {i: f for i, f in iter_frames(video) if i in set(wanted)}
    assert sorted(got) == wanted
    for i in wanted:
        np.testing.assert_array_equal(got[i], seq[i])


def test_decode_cost_counts_the_cheaper_of_decoding_on_and_seeking() -> None:
    keys = [0, 250, 500]
    assert decode_cost([10], keys) == 11  # from keyframe 0
    assert decode_cost([10, 20], keys) == 21  # then on from 10
    assert decode_cost([10, 260], keys) == 11 + 11  # seek to 250 rather than decode 250 frames on
    assert decode_cost([250, 500], keys) == 2


def test_cheap_sample_keeps_the_spread_when_it_is_cheap() -> None:
    # a short video: decoding it on from target to target costs < budget, so nothing moves
    assert cheap_sample_indices(500, 24, [0, 250], seed=0) == sample_frame_indices(500, 24, 0)


def test_cheap_sample_moves_far_targets_to_their_keyframe() -> None:
    keys = [0, 250, 500, 750, 1000, 1250, 1500, 1750, 2000, 2250, 2500, 2750, 3000, 3250]
    idx = cheap_sample_indices(3292, 24, keys, seed=0, reach=50)  # Bach's GOP
    assert len(idx) >= 8 and idx[-1] - idx[0] > 0.8 * 3292  # still spread over the video
    kset = np.array(keys)
    assert all(i - kset[kset <= i].max() <= 50 for i in idx)
    assert decode_cost(idx, keys) < decode_cost(sample_frame_indices(3292, 24, 0), keys) / 4
    # no keyframe index: the plain stratified sample
    assert cheap_sample_indices(3292, 24, [], seed=0) == sample_frame_indices(3292, 24, 0)


def test_cheap_sample_fills_up_when_keyframes_are_rare() -> None:
    idx = cheap_sample_indices(30000, 24, [0], seed=1, reach=10)  # a single keyframe
    assert len(idx) == 8 and 0 in idx


def test_prefetch_keeps_order_and_reraises() -> None:
    import pytest

    from apfd.video import prefetch

    assert list(prefetch(iter(range(100)), depth=3)) == list(range(100))

    def broken():
        yield 1
        raise ValueError("bad frame")

    got = []
    with pytest.raises(ValueError, match="bad frame"):
        for x in prefetch(broken()):
            got.append(x)
    assert got == [1]
    gen = prefetch(iter(range(10**6)), depth=2)
    assert next(gen) == 0
    gen.close()  # leaving early stops the producer (it would otherwise block on a full queue)
