"""Datasets from demonstration logs, augmentation, and the reference setup's video preprocessing."""

from us_train.data.augment import (
    AugmentConfig,
    ImageDraw,
    apply_image_augmentation,
    augment_image,
    augment_wrench,
    draw_image_augmentation,
)
from us_train.data.dataset import (
    DemoDataset,
    closed_loop_episode,
    compute_stats,
    load_episodes,
    make_loader,
    save_episode_npz,
    split_by_episode,
    validate_episode,
)
from us_train.data.video import Mp4Writer, ingest_video, preprocess_frame, write_mp4

__all__ = [
    "AugmentConfig",
    "DemoDataset",
    "ImageDraw",
    "Mp4Writer",
    "apply_image_augmentation",
    "augment_image",
    "augment_wrench",
    "closed_loop_episode",
    "compute_stats",
    "draw_image_augmentation",
    "ingest_video",
    "load_episodes",
    "make_loader",
    "preprocess_frame",
    "save_episode_npz",
    "split_by_episode",
    "validate_episode",
    "write_mp4",
]
