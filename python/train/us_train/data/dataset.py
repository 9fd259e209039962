"""Demonstration episodes -> torch Dataset of (image, orientation, wrench) -> (action, label).

An episode is a dict with the keys of ``us_py.read_log`` (one per recorded scan): ``images``
uint8 (N,224,224), ``orientation`` (N,4) [w,x,y,z] probe in base, ``wrench`` (N,6)
[fx,fy,fz,tx,ty,tz] in ft_sensor, ``position`` (N,3) m, ``action`` (N,7)
[dpx,dpy,dpz,dow,dox,doy,doz] per sample, ``label`` uint8 (N,) 1 = acceptable,
``time_ns`` int64 (N,), ``joints`` (N,6) rad (NaN where unknown), ``phantom_seed`` int.
Episodes come from MCAP logs (through ``us_py.read_log``; Python does not re-parse MCAP) or
from ``.npz`` files with the same keys (``us-train ingest`` writes those).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset, DistributedSampler

from us_train.data.augment import (
    AugmentConfig,
    apply_image_augmentation,
    augment_wrench,
    draw_image_augmentation,
)
from us_train.data.history import episode_best_view, episode_history, episode_since_start
from us_train.data.oracle import target_in_probe
from us_train.policies.deng import NormStats
from us_train.policies.deng.configuration_deng import BEST_VIEW_DIM
from us_train.policies.deng.modeling_deng import DengPolicy

#: Per-sample array keys of an episode and their trailing shapes.
EPISODE_ARRAYS: dict[str, tuple[int, ...]] = {
    "images": (224, 224),
    "orientation": (4,),
    "wrench": (6,),
    "position": (3,),
    "action": (7,),
    "label": (),
    "time_ns": (),
    "joints": (6,),
}


#: Optional per-sample arrays: the history a policy with memory saw when the state was
#: visited in closed loop (post-optimization's labelled states are not contiguous, so their
#: history cannot be rebuilt from neighbours); without them it is rebuilt from the episode.
OPTIONAL_ARRAYS: dict[str, tuple[int, ...]] = {"prev_images": (224, 224), "motion": (6,)}
#: The compact form of ``prev_images`` where every previous frame is one of the episode's own
#: frames (a closed-loop scan recorded from reset): each sample's index into ``images``. A 10 Hz
#: DAgger run holds ~10^5 states; storing each previous frame again doubled its memory.
PREV_INDEX_KEY = "prev_index"
#: Recorded beside them by a memory with ``history_since_start`` (the probe's translation since
#: the scan began, which states that do not start at reset cannot rebuild); optional alone.
SINCE_START_SHAPE = (3,)
#: Recorded beside them by a memory with ``history_best_view`` (the best view since reset is
#: not in the states' neighbours either); optional alone.
BEST_VIEW_SHAPE = (BEST_VIEW_DIM,)


def closed_loop_episode(
    steps: dict[str, list],
    phantom_seed: int,
    history: tuple[list, ...] | None = None,
) -> dict[str, Any]:
    """An episode (read_log form) from per-step lists recorded in closed loop: ``steps`` has
    images, orientation, wrench, position, action (the labels), label (acceptable) and
    time_ns; joints are unknown (NaN). ``history`` = (previous frames, motions[, translations
    since the scan began]) a policy with memory saw at each state, stored as ``prev_images`` /
    ``motion`` / ``since_start`` (none: omitted; the previous frames as ``prev_index`` instead
    when every one of them is one of the episode's own frames); a fourth list, the best-view
    inputs, as ``best_view``."""
    n = len(steps["action"])
    ep = {
        "images": np.stack(steps["images"]).astype(np.uint8),
        "orientation": np.stack(steps["orientation"]),
        "wrench": np.stack(steps["wrench"]),
        "position": np.stack(steps["position"]),
        "action": np.stack(steps["action"]),
        "label": np.array(steps["label"], np.uint8),
        "time_ns": np.array(steps["time_ns"], np.int64),
        "joints": np.full((n, 6), np.nan),
        "phantom_seed": phantom_seed,
    }
    if history is not None and history[0]:
        prev_images = np.stack(history[0]).astype(np.uint8)
        prev_index = frame_indices(prev_images, ep["images"])
        if prev_index is None:
            ep["prev_images"] = prev_images
        else:
            ep[PREV_INDEX_KEY] = prev_index
        ep["motion"] = np.stack(history[1]).astype(np.float32)
        if len(history) > 2 and history[2]:
            ep["since_start"] = np.stack(history[2]).astype(np.float32)
        if len(history) > 3 and history[3]:
            ep["best_view"] = np.stack(history[3]).astype(np.float32)
    return ep


def frame_indices(frames: np.ndarray, images: np.ndarray) -> np.ndarray | None:
    """(len(frames),) int64: the index of each of ``frames`` among ``images`` (the first equal
    one), or None when one of them is not there."""
    first: dict[bytes, int] = {}
    for i, im in enumerate(images):
        first.setdefault(im.tobytes(), i)
    index = [first.get(f.tobytes()) for f in frames]
    if any(i is None for i in index):
        return None
    return np.array(index, np.int64)


def validate_episode(ep: dict[str, Any], origin: str = "episode") -> dict[str, Any]:
    """Checks keys, shapes and dtypes; returns the episode with canonical dtypes."""
    missing = sorted(set(EPISODE_ARRAYS) - set(ep))
    if missing:
        raise ValueError(f"{origin}: missing keys {missing}; expected {sorted(EPISODE_ARRAYS)}")
    n = len(ep["images"])
    if n == 0:
        raise ValueError(f"{origin}: the episode has no samples")
    out: dict[str, Any] = {"phantom_seed": int(ep.get("phantom_seed", -1))}
    for key, tail in EPISODE_ARRAYS.items():
        a = np.asarray(ep[key])
        if a.shape != (n, *tail):
            raise ValueError(f"{origin}: {key} has shape {a.shape}, expected {(n, *tail)}")
        if key == "images":
            if a.dtype != np.uint8:
                raise ValueError(f"{origin}: images have dtype {a.dtype}, expected uint8")
            a = np.ascontiguousarray(a)
        elif key == "label":
            a = a.astype(np.uint8)
        elif key == "time_ns":
            a = a.astype(np.int64)
        else:
            a = a.astype(np.float64)
            if key != "joints" and not np.isfinite(a).all():
                raise ValueError(f"{origin}: {key} contains non-finite values")
        out[key] = a
    if PREV_INDEX_KEY in ep:
        if "prev_images" in ep:
            raise ValueError(
                f"{origin}: has both prev_images and {PREV_INDEX_KEY}; expected one of them"
            )
        a = np.asarray(ep[PREV_INDEX_KEY])
        if a.shape != (n,) or a.dtype.kind not in "iu" or a.min() < 0 or a.max() >= n:
            raise ValueError(
                f"{origin}: {PREV_INDEX_KEY} has shape {a.shape} and dtype {a.dtype}: expected "
                f"{(n,)} integers indexing the episode's {n} images"
            )
        out[PREV_INDEX_KEY] = a.astype(np.int64)
    if any(k in ep for k in (*OPTIONAL_ARRAYS, PREV_INDEX_KEY)):
        for key, tail in OPTIONAL_ARRAYS.items():
            if key == "prev_images" and PREV_INDEX_KEY in ep:
                continue
            if key not in ep:
                raise ValueError(
                    f"{origin}: has {sorted(set(OPTIONAL_ARRAYS) & set(ep))} but "
                    f"not {key}; expected both {sorted(OPTIONAL_ARRAYS)} (or {PREV_INDEX_KEY} "
                    "and motion) or neither"
                )
            a = np.asarray(ep[key])
            if a.shape != (n, *tail):
                raise ValueError(f"{origin}: {key} has shape {a.shape}, expected {(n, *tail)}")
            out[key] = np.ascontiguousarray(a, np.uint8 if key == "prev_images" else np.float32)
    for key, tail in (("since_start", SINCE_START_SHAPE), ("best_view", BEST_VIEW_SHAPE)):
        if key in ep:
            a = np.asarray(ep[key])
            if a.shape != (n, *tail) or not np.isfinite(a).all():
                raise ValueError(
                    f"{origin}: {key} has shape {a.shape}: expected {(n, *tail)} finite numbers"
                )
            out[key] = np.ascontiguousarray(a, np.float32)
    return out


def _episode_files(path: Path) -> list[Path]:
    if path.is_dir():
        files = sorted([*path.glob("*.mcap"), *path.glob("*.npz")])
        if not files:
            raise FileNotFoundError(f"{path}: no .mcap or .npz episode files in this directory")
        return files
    if not path.exists():
        raise FileNotFoundError(f"episode source {path} does not exist")
    if path.suffix not in (".mcap", ".npz"):
        raise ValueError(f"{path}: expected an .mcap log, an .npz episode or a directory")
    return [path]


def load_episodes(sources: str | os.PathLike | Sequence[str | os.PathLike]) -> list[dict]:
    """Episodes of every MCAP log / npz file / directory in ``sources``, in order."""
    if isinstance(sources, str | os.PathLike):
        sources = [sources]
    episodes: list[dict] = []
    for src in sources:
        for f in _episode_files(Path(src)):
            if f.suffix == ".mcap":
                import us_py  # the Rust reader; Python never re-parses the logs

                for i, ep in enumerate(us_py.read_log(str(f))):
                    episodes.append(validate_episode(ep, f"{f} episode {i}"))
            else:
                with np.load(f) as z:
                    ep = {k: z[k] for k in z.files}
                episodes.append(validate_episode(ep, str(f)))
    if not episodes:
        raise ValueError(f"no episodes found in {list(map(str, sources))}")
    return episodes


def save_episode_npz(path: str | os.PathLike, ep: dict[str, Any]) -> Path:
    """Writes one episode as an ``.npz`` with the ``read_log`` keys."""
    ep = validate_episode(ep, str(path))
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(p, **{k: np.asarray(v) for k, v in ep.items()})
    return p


def split_by_episode(
    n_episodes: int, val_fraction: float = 0.2, seed: int = 0
) -> tuple[list[int], list[int]]:
    """Shuffled episode indices split train/val (8:2 by default); both non-empty when n >= 2."""
    if not 0.0 < val_fraction < 1.0:
        raise ValueError(f"val_fraction = {val_fraction}: expected a number in (0, 1)")
    if n_episodes < 2:
        raise ValueError(f"need at least 2 episodes to split by episode, got {n_episodes}")
    perm = np.random.default_rng(seed).permutation(n_episodes)
    n_val = min(n_episodes - 1, max(1, round(val_fraction * n_episodes)))
    return sorted(perm[n_val:].tolist()), sorted(perm[:n_val].tolist())


def compute_stats(episodes: Sequence[dict], history_lag: int = 0) -> NormStats:
    """Normalisation statistics of the given (training-split) episodes (and of the motion
    input of a policy with memory, ``history_lag`` > 0)."""
    cat = {k: np.concatenate([e[k] for e in episodes]) for k in ("orientation", "wrench", "action")}
    images = np.concatenate([e["images"][:: max(1, len(e["images"]) // 50)] for e in episodes])
    motion = None
    if history_lag > 0:
        motion = np.concatenate([episode_history(e, history_lag)[1] for e in episodes])
    return NormStats.from_arrays(images, cat["orientation"], cat["wrench"], cat["action"], motion)


def collate_batch(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Collate function for a dataset that already returns whole batches (``__getitems__``)."""
    return batch


def _best_view_of(ep: dict, view_scorer: DengPolicy | None) -> np.ndarray:
    """The best-view input of an episode's samples: recorded where its states were visited in
    closed loop, rebuilt by the scorer otherwise, zeros where not asked for."""
    if "best_view" in ep:
        return ep["best_view"].astype(np.float32)
    if view_scorer is not None:
        return episode_best_view(ep, view_scorer)
    return np.zeros((len(ep["images"]), BEST_VIEW_DIM), np.float32)


class FrameBank:
    """Frames of many arrays (the episodes' own) under one sample index, gathered per batch
    instead of concatenated: the dataset holds no second copy of the images (a 10 Hz DAgger
    run's aggregated frames alone are several GB)."""

    def __init__(self, blocks: Sequence[np.ndarray]):
        self.blocks = list(blocks)
        self.starts = np.cumsum([0] + [len(b) for b in self.blocks])

    def __len__(self) -> int:
        """Number of frames."""
        return int(self.starts[-1])

    def __getitem__(self, index: torch.Tensor | np.ndarray) -> torch.Tensor:
        """The frames at the given sample indices, stacked: (len(index), H, W)."""
        index = np.asarray(index, np.int64).reshape(-1)
        if len(index) and (index.min() < 0 or index.max() >= len(self)):
            raise IndexError(f"frame index out of range: the bank holds {len(self)} frames")
        block = np.searchsorted(self.starts, index, side="right") - 1
        local = index - self.starts[block]
        return torch.from_numpy(
            np.stack(
                [self.blocks[b][i] for b, i in zip(block.tolist(), local.tolist(), strict=True)]
            )
        )


class DemoDataset(Dataset):
    """Samples of many episodes, concatenated; batches are gathered at once (``__getitems__``).

    Every sample also carries its history (``us_train.data.history``): the frame
    ``history_lag`` samples earlier in its episode and the probe's motion since (with lag 0,
    the frame itself and no motion), which a policy with memory reads and others ignore; and,
    given each phantom's standard-plane position (``us_train.data.oracle``), the standard
    position in the probe frame: the oracle diagnostic's input and the auxiliary offset
    head's target (zeros otherwise); given ``view_scorer`` (a policy with
    ``history_best_view``), the best-view input its frozen scorer gives each sample
    (``us_train.data.history.episode_best_view``; zeros otherwise).
    """

    def __init__(
        self,
        episodes: Sequence[dict],
        augment: AugmentConfig | None = None,
        seed: int = 0,
        actions: Sequence[np.ndarray] | None = None,
        history_lag: int = 0,
        plane_positions: dict[int, np.ndarray] | None = None,
        view_scorer: DengPolicy | None = None,
    ):
        if not episodes:
            raise ValueError("DemoDataset: no episodes")
        # Frames of every episode, then the recorded previous frames of those that carry their
        # own history (post-optimization's labelled states), read in place.
        own = [e["prev_images"] for e in episodes if "prev_images" in e]
        self.images = FrameBank([e["images"] for e in episodes] + own)
        f32 = {"dtype": torch.float32}
        self.orientation = torch.as_tensor(
            np.concatenate([e["orientation"] for e in episodes]), **f32
        )
        self.wrench = torch.as_tensor(np.concatenate([e["wrench"] for e in episodes]), **f32)
        acts = actions if actions is not None else [e["action"] for e in episodes]
        self.action = torch.as_tensor(np.concatenate(acts), **f32)
        self.label = torch.as_tensor(np.concatenate([e["label"] for e in episodes]), **f32)
        self.episode = torch.cat(
            [torch.full((len(e["images"]),), i, dtype=torch.long) for i, e in enumerate(episodes)]
        )
        prev, motion, offset = [], [], 0
        extra = sum(len(e["images"]) for e in episodes)
        for e in episodes:
            n = len(e["images"])
            if "prev_images" in e:
                prev.append(np.arange(extra, extra + n))
                motion.append(e["motion"].astype(np.float32))
                extra += n
            elif PREV_INDEX_KEY in e:
                prev.append(e[PREV_INDEX_KEY] + offset)
                motion.append(e["motion"].astype(np.float32))
            else:
                p, m = episode_history(e, history_lag)
                prev.append(p + offset)
                motion.append(m)
            offset += n
        self.prev = torch.from_numpy(np.concatenate(prev))
        self.motion = torch.from_numpy(np.concatenate(motion))
        # Recorded where the states were visited in closed loop (they may not start at reset),
        # rebuilt from the episode's first sample otherwise.
        self.since_start = torch.from_numpy(
            np.concatenate(
                [
                    e["since_start"].astype(np.float32)
                    if "since_start" in e
                    else episode_since_start(e)
                    for e in episodes
                ]
            )
        )
        self.best_view = torch.from_numpy(
            np.concatenate([_best_view_of(e, view_scorer) for e in episodes])
        )
        # The oracle diagnostic's input (us_train.data.oracle), zeros where not asked for.
        oracle = [
            target_in_probe(e["position"], e["orientation"], plane_positions[e["phantom_seed"]])
            if plane_positions is not None
            else np.zeros((len(e["images"]), 3), np.float32)
            for e in episodes
        ]
        self.oracle = torch.from_numpy(np.concatenate(oracle))
        #: Whether ``oracle`` holds the true standard position (plane positions were given).
        self.has_plane = plane_positions is not None
        self.augment = augment
        self.seed = seed
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        """Changes the augmentation draw; (seed, epoch, index) gives the same frame on any rank."""
        self.epoch = epoch

    def __len__(self) -> int:
        """Number of samples."""
        return len(self.label)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        """One sample (the batch path below with a batch of one)."""
        return {k: v[0] for k, v in self.__getitems__([i]).items()}

    def __getitems__(self, indices: Sequence[int]) -> dict[str, torch.Tensor]:
        """A whole batch at once (torch's DataLoader calls this instead of per-item fetches)."""
        idx = torch.as_tensor(list(indices), dtype=torch.long)
        images = self.images[idx]
        prev_images = self.images[self.prev[idx]]
        wrench = self.wrench[idx]
        if self.augment is not None:
            w = wrench.numpy()
            wrench = torch.from_numpy(
                np.stack(
                    [
                        augment_wrench(
                            w[j],
                            np.random.default_rng([self.seed, self.epoch, int(i), 1]),
                            self.augment,
                        )
                        for j, i in enumerate(idx.tolist())
                    ]
                )
            )

            # The frame and its predecessor get the same draw (same gain, shift, speckle
            # crop), so what differs between them is what the probe's motion changed.
            frame_shape = tuple(images.shape[1:])
            draws = [
                draw_image_augmentation(
                    np.random.default_rng([self.seed, self.epoch, int(i)]),
                    self.augment,
                    frame_shape,
                )
                for i in idx.tolist()
            ]
            both = apply_image_augmentation(
                np.concatenate([images.numpy(), prev_images.numpy()]), draws + draws, self.augment
            )
            images = torch.from_numpy(both[: len(draws)])
            prev_images = torch.from_numpy(both[len(draws) :])
        return {
            "image": images.unsqueeze(1),
            "prev_image": prev_images.unsqueeze(1),
            "motion": self.motion[idx],
            "since_start": self.since_start[idx],
            "best_view": self.best_view[idx],
            "oracle": self.oracle[idx],
            "orientation": self.orientation[idx],
            "wrench": wrench,
            "action": self.action[idx],
            "label": self.label[idx],
            "episode": self.episode[idx],
        }


def make_loader(
    dataset: DemoDataset,
    batch_size: int,
    shuffle: bool,
    seed: int,
    world_size: int = 1,
    rank: int = 0,
    drop_last: bool = False,
) -> torch.utils.data.DataLoader:
    """Loader of per-rank batches of ``batch_size // world_size`` samples.

    One process uses the same ``DistributedSampler`` permutation as ``world_size`` processes,
    so a global batch holds the same samples either way (the DDP equivalence test relies on it).
    """
    if batch_size % world_size:
        raise ValueError(f"batch_size {batch_size} is not divisible by world size {world_size}")
    sampler = DistributedSampler(
        dataset, num_replicas=world_size, rank=rank, shuffle=shuffle, seed=seed, drop_last=False
    )
    return torch.utils.data.DataLoader(
        dataset,
        batch_size=batch_size // world_size,
        sampler=sampler,
        collate_fn=collate_batch,
        drop_last=drop_last,
    )
