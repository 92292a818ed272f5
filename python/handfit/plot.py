"""Plots of tracker estimates over frames (needs matplotlib: ``pip install handfit[plot]``).

Example:
    >>> import handfit.plot  # doctest: +SKIP
    >>> ax = handfit.plot.parameter(estimates, "r_0_3", truth=35.0)  # doctest: +SKIP
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

    from ._handfit import Estimate

__all__ = ["parameter"]


def _pyplot() -> Any:
    try:
        import matplotlib.pyplot as plt
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("handfit.plot needs matplotlib: pip install 'handfit[plot]'") from e
    return plt


def parameter(
    estimates: Sequence["Estimate"],
    name: str,
    truth: Union[float, npt.ArrayLike, None] = None,
    ax: Optional["Axes"] = None,
    *,
    scale_free: bool = False,
    label: Optional[str] = None,
) -> "Axes":
    """Draws one state entry's estimate with its ±2σ band over frames (paper Fig. 15–18).

    Args:
        estimates: Estimates of consecutive steps (e.g. the results of ``Tracker.step``).
        name: State name, e.g. ``"r_0_3"`` or ``"theta_1_2"``.
        truth: The true value: a number (a constant, e.g. a length) or one value per
            estimate; drawn dashed. None draws no truth.
        ax: Axes to draw into; a new figure's axes if None.
        scale_free: Plot the scale-free length ``s·r`` (``Estimate.scale_free``) instead
            of the absolute value; only for shape entries.
        label: Legend label of the estimate (default: ``name``).

    Returns:
        matplotlib.axes.Axes: the axes drawn into.

    Raises:
        ValueError: No estimates, or ``truth`` with a length other than the estimates'.
        KeyError: ``name`` is not a state (or, with ``scale_free``, not a shape entry).
    """
    if len(estimates) == 0:
        raise ValueError("parameter: no estimates to plot")
    frames = np.array([e.frame for e in estimates], dtype=float)
    if scale_free:
        pairs = [e.scale_free[name] for e in estimates]
        value = np.array([p[0] for p in pairs])
        std = np.array([p[1] for p in pairs])
    else:
        value = np.array([e[name] for e in estimates])
        std = np.array([e.std_of(name) for e in estimates])
    if ax is None:
        _, ax = _pyplot().subplots()
    shown = label if label is not None else (f"s·{name}" if scale_free else name)
    (line,) = ax.plot(frames, value, label=shown)
    ax.fill_between(frames, value - 2 * std, value + 2 * std, color=line.get_color(), alpha=0.25, linewidth=0, label="±2σ")
    if truth is not None:
        t = np.asarray(truth, dtype=float)
        if t.ndim == 0:
            ax.axhline(float(t), color="k", linestyle="--", linewidth=1, label="truth")
        elif t.shape != value.shape:
            raise ValueError(f"parameter: truth has shape {t.shape}, expected a number or shape {value.shape}")
        else:
            ax.plot(frames, t, color="k", linestyle="--", linewidth=1, label="truth")
    ax.set_xlabel("frame")
    ax.set_ylabel(shown)
    ax.legend(loc="best")
    return ax
