"""What a training run tells its user: the start and resume lines, the expected time, the progress bar.

Messages go through :mod:`logging` (logger ``"torchrl_robust"``): under ``run.py`` Hydra sends
them to the console and to the run folder's ``run.log``; a Python caller sees them once it
configures logging (``logging.basicConfig(level=logging.INFO)``).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from torchrl_robust.config import Config

__all__ = ["LearningClock", "announce_start", "format_duration", "log", "progress_bar", "start_learning_bar"]

#: The package's logger (``torchrl_robust``): start, resume, ETA and warning lines.
log = logging.getLogger("torchrl_robust")


def format_duration(seconds: float) -> str:
    """``3725`` → ``'1 h 02 min'``; ``95`` → ``'1.6 min'``.

    Examples:
        >>> format_duration(3725), format_duration(95), format_duration(12)
        ('1 h 02 min', '1.6 min', '12 s')
    """
    if seconds >= 3600:
        hours, rest = divmod(round(seconds), 3600)
        return f"{hours} h {rest // 60:02d} min"
    if seconds >= 60:
        return f"{seconds / 60:.1f} min"
    return f"{seconds:.0f} s"


def announce_start(cfg: Config, run_dir: str | Path, label: str, resumed: dict[str, Any] | None) -> None:
    """The run's first lines: what trains where, for how long, and where it resumed from."""
    t = cfg.train
    seeds = f"seeds {list(cfg.seeds)}" if cfg.seeds else f"seed {cfg.seed}"
    log.info(
        "training %s on %s (alpha %s, %s): %s frames, the first %s uniform-random -> %s",
        label, cfg.env.name, cfg.alpha, seeds, f"{t.total_frames:,}", f"{t.init_random_frames:,}", run_dir,
    )  # fmt: skip
    if resumed is None:
        log.info("new run: no checkpoint to resume from")
    else:
        log.info(
            "resumed from %s (%s frames, %s updates, %s transitions in the replay buffer)",
            resumed["checkpoint"], f"{resumed['frame']:,}", f"{resumed['updates']:,}",
            f"{resumed['buffer_size']:,}",
        )  # fmt: skip


class LearningClock:
    """Times the learning phase and says, once, how long the rest of the run will take.

    The uniform-random warm-up runs many times faster than learning (no gradient steps),
    so a rate measured over it promises far too little; this one starts at the first
    learning frame and reports after ``after`` learning frames.
    """

    def __init__(self, cfg: Config, frames: int, after: int = 2000) -> None:
        self.total = cfg.train.total_frames
        self.learning_from = cfg.train.init_random_frames
        # a short run reports after a quarter of its learning frames
        learning = max(0, self.total - self.learning_from)
        self.after = max(cfg.train.frames_per_batch, min(after, learning // 4))
        self.start: tuple[float, int] | None = None
        self.reported = False
        self.update(frames)

    @property
    def learning(self) -> bool:
        """Whether the run is past its random warm-up."""
        return self.start is not None

    def update(self, frames: int) -> float | None:
        """Call after each batch; returns the seconds per 1k learning frames once, when first known."""
        now = time.perf_counter()
        if self.start is None:
            if frames >= self.learning_from:
                self.start = (now, frames)
            return None
        t0, f0 = self.start
        if self.reported or frames - f0 < self.after:
            return None
        self.reported = True
        per_frame = (now - t0) / (frames - f0)
        left = self.total - frames
        log.info(
            "learning at %.2f s / 1k frames: about %s for the remaining %s frames",
            1000 * per_frame, format_duration(per_frame * left), f"{left:,}",
        )  # fmt: skip
        return 1000 * per_frame


def progress_bar(cfg: Config, frames: int) -> tqdm:
    """The run's tqdm bar: labelled fields, and no time estimate during the random warm-up."""
    warmup = frames < cfg.train.init_random_frames
    no_eta = "{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]"
    return tqdm(
        total=cfg.train.total_frames,
        initial=frames,
        unit="frames",
        unit_scale=True,
        desc="random warm-up" if warmup else "learning",
        disable=None,
        # the warm-up's rate says nothing about learning's: show no ETA until learning starts
        bar_format=no_eta if warmup else None,
    )


def start_learning_bar(pbar: tqdm) -> None:
    """Switches the bar to the learning phase: its rate and ETA then count learning frames only."""
    if pbar.disable:  # no terminal: tqdm built no timer to reset
        return
    pbar.set_description("learning", refresh=False)
    pbar.bar_format = None
    pbar.initial = pbar.n
    pbar.start_t = pbar._time()
    pbar.last_print_t = pbar.start_t
    pbar.last_print_n = pbar.n
    pbar.avg_time = None  # the smoothed rate restarts too
