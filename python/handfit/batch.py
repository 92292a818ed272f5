"""Many sequences at once: ``track_many`` tracks folders of PNG frames on a thread pool.

``track_pngs`` releases the GIL while it tracks, so sequences in different threads run in
parallel on separate cores; ``track_many`` is ``track_pngs`` mapped over folders with a
``concurrent.futures.ThreadPoolExecutor``. The CLI's ``handfit batch`` does the same from
the command line.

Example:
    >>> import handfit
    >>> results = handfit.track_many(["fixtures/two_finger"], handfit.HandModel.two_finger(),
    ...                              workers=2, max_hypotheses=2)  # doctest: +SKIP
    >>> [(r.folder.name, len(r.estimates)) for r in results if r.ok]  # doctest: +SKIP
    [('two_finger', 40)]
"""

from __future__ import annotations

import inspect
import os
import re
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, List, Optional, Tuple, Union

from ._handfit import Constraints, Estimate, HandfitError, HandModel, track_pngs

__all__ = ["FolderResult", "sequence_frames", "track_many"]

#: A sequence's background frame (the hand absent), beside its frames: not a frame.
BACKGROUND_NAME = "background.png"

_DIGITS = re.compile(r"(\d+)")


def _natural_key(name: str) -> Tuple[Tuple[Tuple[int, Union[int, str]], ...], str]:
    # Runs of digits compare by value (frame_2 < frame_10), the rest as text; ties
    # (07 vs 7) fall back to the plain name, as the CLI's order does.
    parts = tuple((0, int(p)) if p.isdigit() else (1, p) for p in _DIGITS.split(name) if p)
    return parts, name


def sequence_frames(folder: Union[str, "os.PathLike[str]"]) -> List[Path]:
    """The frames of a sequence folder, as ``handfit track DIR`` and ``handfit batch`` take them.

    Args:
        folder: A folder of PNG frames.

    Returns:
        Its ``*.png`` files (any case of the extension) in natural order (``frame_2.png``
        before ``frame_10.png``), without a ``background.png``.

    Raises:
        NotADirectoryError: ``folder`` is not a folder.
        FileNotFoundError: It holds no PNG frame.
    """
    path = Path(folder)
    if not path.is_dir():
        raise NotADirectoryError(f"{path}: not a folder")
    frames = [
        p
        for p in path.iterdir()
        if p.suffix.lower() == ".png" and p.name != BACKGROUND_NAME and p.is_file()
    ]
    if not frames:
        raise FileNotFoundError(f"{path}: folder has no PNG frames (*.png)")
    return sorted(frames, key=lambda p: _natural_key(p.name))


@dataclass(frozen=True)
class FolderResult:
    """The outcome of one folder of ``track_many``: its estimates, or the error that stopped it.

    Attributes:
        folder: The folder as given.
        frames: Its frames in the order tracked (empty if they could not be listed).
        estimates: One estimate per frame, or None if the folder failed.
        error: The exception that stopped the folder (a ``HandfitError`` from the pipeline,
            or an ``OSError`` from listing its frames), or None.
    """

    folder: Path
    frames: List[Path] = field(default_factory=list)
    estimates: Optional[List[Estimate]] = None
    error: Optional[Exception] = None

    @property
    def ok(self) -> bool:
        """True when the folder was tracked (``estimates`` holds one estimate per frame)."""
        return self.error is None


def _track_folder(
    folder: Path, model: HandModel, constraints: Optional[Constraints], options: dict[str, Any]
) -> FolderResult:
    try:
        frames = sequence_frames(folder)
    except OSError as e:
        return FolderResult(folder, error=e)
    try:
        estimates = track_pngs(frames, model, constraints, **options)
    except (HandfitError, OSError) as e:
        return FolderResult(folder, frames, error=e)
    return FolderResult(folder, frames, estimates)


def track_many(
    folders: Iterable[Union[str, "os.PathLike[str]"]],
    model: Optional[HandModel] = None,
    constraints: Optional[Constraints] = None,
    *,
    workers: Optional[int] = None,
    raise_on_error: bool = False,
    **track_options: Any,
) -> List[FolderResult]:
    """Tracks every folder of PNG frames, ``workers`` folders at a time.

    Each folder's frames (``sequence_frames``) go through ``track_pngs`` with ``model``,
    ``constraints`` and ``track_options`` (its keywords: ``prior``, ``fixed_scale``,
    ``max_hypotheses``, ``smooth``, ``outline``, …), on a pool of ``workers`` threads. A
    folder that fails does not stop the others: its result carries the error.

    Args:
        folders: Sequence folders (a list, not one path).
        model: The hand model of every sequence (default: ``HandModel.two_finger()``, as the
            CLI's ``--model`` default).
        constraints: Their constraints (default: the model's own set).
        workers: Threads (default: the number of CPUs). The figures do not depend on it.
        raise_on_error: Once every folder has run, raise the first failed folder's error
            (in the order of ``folders``) instead of returning it in its result.
        **track_options: Keywords of ``track_pngs``.

    Returns:
        One ``FolderResult`` per folder, in the order of ``folders``.

    Raises:
        ValueError: ``workers`` below 1.
        TypeError: A keyword that ``track_pngs`` does not take, or ``folders`` given as one
            path (raised before any tracking).
        HandfitError, OSError: With ``raise_on_error``, the first failed folder's error.
    """
    if isinstance(folders, (str, bytes, os.PathLike)):
        raise TypeError(f"track_many: folders must be a list of folders, not one path ({folders!r})")
    if workers is not None and workers < 1:
        raise ValueError(f"workers = {workers}: must be at least 1")
    unknown = sorted(set(track_options) - _TRACK_OPTIONS)
    if unknown:
        raise TypeError(f"track_many: track_pngs takes no keyword {', '.join(map(repr, unknown))}")
    paths = [Path(f) for f in folders]
    hand = model if model is not None else HandModel.two_finger()
    n = workers if workers is not None else (os.cpu_count() or 1)
    with ThreadPoolExecutor(max_workers=max(1, min(n, len(paths) or 1))) as pool:
        results = list(pool.map(lambda p: _track_folder(p, hand, constraints, track_options), paths))
    if raise_on_error:
        for r in results:
            if r.error is not None:
                raise r.error
    return results


#: The keyword arguments of ``track_pngs`` that ``track_many`` passes on (its keyword-only ones).
_TRACK_OPTIONS = frozenset(
    p.name for p in inspect.signature(track_pngs).parameters.values() if p.kind is inspect.Parameter.KEYWORD_ONLY
)
