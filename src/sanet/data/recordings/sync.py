"""Stamp synchronisation: which colour and depth messages make a frame, and which frames are kept.

All stamps are header stamps in integer nanoseconds.

1. **Order**: a topic whose stamps go backwards is an error naming it (a clock reset or
   two recordings in one bag: sorting would silently interleave them); repeated stamps
   keep the first message and give a warning.
2. **Pairing**: each colour frame takes the depth frame nearest in stamp, if it is within
   ``tolerance`` seconds; colour frames without one are dropped (counted in a warning).
3. **Episodes**: a pause longer than ``split_gap`` seconds between consecutive frames
   starts a new episode (``None``: one episode per recording).
4. **Rate**: with ``fps``, frames are kept on a grid of ``1 / fps`` from each episode's
   first frame: per grid slot, the frame nearest to it if it is within about half the
   recording's frame interval of the slot (slots with no such frame stay empty;
   the labels' times are the frames' own stamps, so an empty slot is a longer step).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sanet.data.format import DataFormatError

NS = 1_000_000_000


@dataclass
class FramePlan:
    """The frames of one episode: message indices of colour and depth, colour stamps (ns)."""

    rgb: np.ndarray
    depth: np.ndarray
    stamps: np.ndarray

    def __len__(self) -> int:
        return len(self.stamps)


def ordered(stamps: np.ndarray, topic: str, notes: list[str]) -> np.ndarray:
    """Indices of the messages to use: all, minus repeats of a stamp; error if stamps go back."""
    s = np.asarray(stamps, dtype=np.int64)
    if len(s) == 0:
        raise DataFormatError(f"topic {topic}: no messages")
    d = np.diff(s)
    back = np.flatnonzero(d < 0)
    if len(back):
        i = int(back[0]) + 1
        raise DataFormatError(
            f"topic {topic}: header stamps are not monotonic: message {i} is stamped "
            f"{(s[i - 1] - s[i]) / NS:.6f} s before message {i - 1} ({len(back)} such step(s) "
            "back); the bag mixes clocks or recordings (split it, or re-stamp the topic)"
        )
    keep = np.concatenate([[True], d > 0])
    if not keep.all():
        notes.append(
            f"topic {topic}: {int((~keep).sum())} message(s) repeat the previous stamp; "
            "the first of each is used"
        )
    if s[0] == 0:
        notes.append(f"topic {topic}: header stamps start at 0 (not set by the driver?)")
    return np.flatnonzero(keep)


def pair_frames(
    rgb: np.ndarray,
    depth: np.ndarray,
    tolerance: float,
    topics: tuple[str, str],
    notes: list[str],
) -> FramePlan:
    """Colour frames paired with the nearest depth frame within ``tolerance`` seconds."""
    rgb_topic, depth_topic = topics
    ri = ordered(rgb, rgb_topic, notes)
    di = ordered(depth, depth_topic, notes)
    rs, ds = np.asarray(rgb, np.int64)[ri], np.asarray(depth, np.int64)[di]
    hi = np.clip(np.searchsorted(ds, rs), 0, len(ds) - 1)
    lo = np.clip(hi - 1, 0, len(ds) - 1)
    near = np.where(np.abs(ds[lo] - rs) <= np.abs(ds[hi] - rs), lo, hi)
    gap = np.abs(ds[near] - rs)
    ok = gap <= round(tolerance * NS)
    if not ok.any():
        raise DataFormatError(
            f"no frame of colour topic {rgb_topic} has a depth frame of {depth_topic} within "
            f"{tolerance:g} s (nearest {gap.min() / NS:.4f} s away); are they from the same "
            "camera? a larger --tolerance pairs them"
        )
    if not ok.all():
        notes.append(
            f"{int((~ok).sum())} of {len(ok)} frames of {rgb_topic} have no depth frame of "
            f"{depth_topic} within {tolerance:g} s and are dropped"
        )
    return FramePlan(ri[ok], di[near[ok]], rs[ok])


def split_episodes(plan: FramePlan, split_gap: float | None) -> list[FramePlan]:
    """One plan per stretch without a pause longer than ``split_gap`` seconds."""
    if split_gap is None or len(plan) < 2:
        return [plan]
    cuts = np.flatnonzero(np.diff(plan.stamps) > round(split_gap * NS)) + 1
    bounds = [0, *cuts.tolist(), len(plan)]
    return [
        FramePlan(plan.rgb[a:b], plan.depth[a:b], plan.stamps[a:b])
        for a, b in zip(bounds[:-1], bounds[1:], strict=True)
    ]


def at_rate(plan: FramePlan, fps: float | None, topic: str, notes: list[str]) -> FramePlan:
    """The frames nearest to a ``1 / fps`` grid from the first frame (all frames if fps is None)."""
    if fps is None or len(plan) < 2:
        return plan
    t = (plan.stamps - plan.stamps[0]) / NS
    rate = (len(t) - 1) / t[-1] if t[-1] > 0 else float("inf")
    if rate < fps * 0.98:
        notes.append(
            f"topic {topic} runs at {rate:.2f} Hz, below --fps {fps:g}: every frame is kept"
        )
    slot = np.rint(t * fps).astype(np.int64)
    err = np.abs(t - slot / fps)
    order = np.lexsort((err, slot))  # by slot, then nearest first
    first = np.concatenate([[True], np.diff(slot[order]) > 0])
    # a slot is filled only by a frame near it: within half the recording's frame interval
    near = err[order] <= 0.55 * float(np.median(np.diff(t)))
    keep = np.sort(order[first & near])
    return FramePlan(plan.rgb[keep], plan.depth[keep], plan.stamps[keep])
