#!/usr/bin/env python3
"""Side-by-side timing of handfit against plain numpy, filterpy and OpenCV (the performance targets).

In one run, on the same simulated data as the criterion benchmarks (the paper's
experiment, seed 7, DESIGN.md §9):

(a) the filter step written plainly in numpy from DESIGN.md (dense predict with A and U,
    sequential rank-one truncation with erf-based moments, EKF update with a dense H from
    a numpy port of the observation model, Joseph form) against ``handfit.Tracker``
    through the Python module, after checking that both give the same estimate;
(b) filterpy's ``ExtendedKalmanFilter`` predict + update (no constraints) on the same data;
(c) the paper's eigendecomposition truncation (eq. 19–27) in numpy against the rank-one
    form, on the Gaussian the tracker predicts after 20 frames;
(d) OpenCV's contour pipeline (findContours, convexHull, convexityDefects,
    distanceTransform, fitLine; one thread) against ``handfit.extract_features`` on the
    masks of the criterion ids ``vision/features_*`` (``fixtures/bench/mask_*.png``).

Ratios are printed beside the absolute times. The Rust-side numbers come from criterion's
``estimates.json`` (run ``cargo bench --bench handfit`` first); without ``import handfit``
the script times the numpy/filterpy side on its own data and compares with those.

    .venv/bin/python benches/compare.py [--repeat 5] [--frames 200] [--criterion-dir DIR] [--vision-only]

Needs numpy, scipy, filterpy (benches/requirements.txt); opencv-python-headless for (d).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any, Callable, Optional

# Single-threaded BLAS/LAPACK, like the Rust side (and steadier on a shared 2-core machine);
# set before numpy loads its BLAS. Override from the environment to compare threaded numpy.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from numpy_ref import (  # noqa: E402  (benches/numpy_ref.py, beside this script)
    ANGLE,
    FILTER_NOISE,
    FIVE,
    FIVE_FINGER_SHAPE,
    PROCESS_NOISE,
    SEED,
    SKIP,
    TRUE_NOISE,
    TWO,
    TWO_FINGER_SHAPE,
    WARM_UP,
    Case,
    ConstraintArrays,
    Model,
    NumpyFilter,
    case_from_numpy,
    dynamics,
    linearize,
    truncate,
    truncate_eigen,
    wrap,
)

handfit: Any
try:
    import handfit
except ImportError:  # the module is built separately (maturin develop)
    handfit = None

ROOT = Path(__file__).resolve().parent.parent

def obs_dict(o) -> dict:
    return {"wrist": o.wrist, "joints": o.joints, "axes": o.axes, "palm_lines": o.palm_lines}


def case_from_handfit(model: Model, frames: int) -> Case:
    """The criterion scenario through handfit's simulator and rough prior."""
    assert handfit is not None
    if model.fingers == 2:
        hm, hc, shape = handfit.HandModel.two_finger(), handfit.Constraints.paper_table1(), TWO_FINGER_SHAPE
    else:
        hm = handfit.HandModel.five_finger()
        hc, shape = hm.default_constraints(), FIVE_FINGER_SHAPE
    sim = handfit.Simulator(hm, hc, np.array(shape, float), seed=SEED, noise=handfit.ObsNoise(*TRUE_NOISE))
    truth0 = sim.truth(0)
    mean, cov = handfit.RoughPrior().build(hm, hc, truth0, np.array(shape, float))
    mean[: 2 * model.m] = truth0[: 2 * model.m]
    hf_obs = [sim.next()[1] for _ in range(frames)]
    phi, lo, hi = hc.to_arrays()
    return Case(model, ConstraintArrays(phi, lo, hi), mean, cov, [obs_dict(o) for o in hf_obs], hf_obs, hm, hc)


def handfit_tracker(case: Case, update: str, plain_gaussian: bool = False):
    """handfit's tracker with the criterion settings (one hypothesis, default robust update);
    ``plain_gaussian`` turns the Huber weighting off and cuts every prediction by the joint
    limits (DESIGN.md §7 read literally, as the numpy port)."""
    kwargs: dict[str, Any] = {"robust_threshold": None, "pose_limits": "every_frame"} if plain_gaussian else {}
    return handfit.Tracker(
        case.hf_model,
        case.hf_cons,
        case.mean,
        case.cov,
        obs_noise=handfit.ObsNoise(*TRUE_NOISE).scaled_variance(2.0),
        process_noise=handfit.ProcessNoise(*PROCESS_NOISE),
        max_hypotheses=1,
        update=update,
        **kwargs,
    )


# ---------------------------------------------------------------------------------------
# Timing helpers
# ---------------------------------------------------------------------------------------


def calls(fn: Callable[[], object], n: int) -> Callable[[], int]:
    """A runner for `per_call` that calls `fn` n times (for calls too short to time alone)."""

    def run() -> int:
        for _ in range(n):
            fn()
        return n

    return run


def per_call(run: Callable[[], int], repeat: int) -> float:
    """Median over `repeat` runs of (elapsed / calls) in seconds; `run` returns its call count."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        n = run()
        times.append((time.perf_counter() - start) / n)
    return statistics.median(times)


def criterion_median(criterion_dir: Optional[Path], bench_id: str) -> Optional[float]:
    """Median (s) of a criterion benchmark id from its estimates.json, if present."""
    if criterion_dir is None:
        return None
    path = criterion_dir.joinpath(*bench_id.split("/"), "new", "estimates.json")
    try:
        return json.loads(path.read_text())["median"]["point_estimate"] * 1e-9
    except (OSError, KeyError, ValueError):
        return None


def find_criterion_dir(given: Optional[str]) -> Optional[Path]:
    candidates = [Path(given)] if given else []
    if os.environ.get("CARGO_TARGET_DIR"):
        candidates.append(Path(os.environ["CARGO_TARGET_DIR"]) / "criterion")
    candidates += [ROOT / "target-bench" / "criterion", ROOT / "target" / "criterion"]
    return next((c for c in candidates if c.is_dir()), None)


def us(t: Optional[float]) -> str:
    return "n/a" if t is None else f"{t * 1e6:10.1f} µs"


def ratio(a: Optional[float], b: Optional[float]) -> str:
    return "n/a" if a is None or b is None else f"{a / b:8.1f}×"


class Report:
    """Collects rows (label, seconds, ratio text) and prints them as an aligned table."""

    def __init__(self, title: str) -> None:
        print(f"\n## {title}")

    def row(self, label: str, t: Optional[float], note: str = "") -> None:
        print(f"  {label:<52} {us(t)}  {note}")


# ---------------------------------------------------------------------------------------
# (a), (b): filter step
# ---------------------------------------------------------------------------------------


def check_same_estimate(case: Case, frames: int) -> tuple[float, float]:
    """Runs numpy and handfit (EKF update) side by side; returns max |Δmean| and max |Δmean|/σ."""
    nf = NumpyFilter(case.model, case.cons, case.mean.copy(), case.cov.copy())
    tr = handfit_tracker(case, "ekf", plain_gaussian=True)
    worst_abs = worst_sd = 0.0
    for k in range(frames):
        if k == 0:
            nf.update(case.obs[0])
            tr.update(case.hf_obs[0])
        else:
            nf.step(case.obs[k])
            tr.advance(case.hf_obs[k])
        mean, cov = nf.reported()
        diff = np.abs(mean - tr.mean)
        worst_abs = max(worst_abs, float(diff.max()))
        worst_sd = max(worst_sd, float((diff / np.sqrt(np.diag(cov))).max()))
    return worst_abs, worst_sd


def filterpy_runner(case: Case, frames: list[dict]):
    """Unconstrained filterpy EKF over `frames` from the numpy filter's warmed-up state."""
    from filterpy.kalman import ExtendedKalmanFilter

    model = case.model
    a, u = dynamics(model)

    def make(x0, p0):
        ekf = ExtendedKalmanFilter(dim_x=model.d, dim_z=1)
        ekf.x, ekf.P, ekf.F, ekf.Q = x0.copy(), p0.copy(), a, u
        return ekf

    def one(ekf, obs):
        cache = {}

        def jac(x):
            y, h, hmat, kind = linearize(model, x, obs)
            cache["h"], cache["kind"] = h, kind
            return hmat

        def residual(y, h):
            res = y - h
            res[cache["kind"] == ANGLE] = wrap(res[cache["kind"] == ANGLE])
            return res

        ekf.predict()
        ekf.update(obs["y"], jac, lambda x: cache["h"], R=obs["r"], residual=residual)

    # The observed values and kinds per frame do not depend on x: precompute them once.
    prepared = []
    for obs in frames:
        y, _, _, kind = linearize(model, case.mean, obs)
        prepared.append({**obs, "y": y, "r": np.diag(np.array(FILTER_NOISE)[kind] ** 2)})
    return make, one, prepared


def compare_steps(case: Case, repeat: int, frames: int, crit: Optional[Path]) -> dict:
    name = case.model.name
    n_frames = len(case.obs)
    rep = Report(
        f"filter step, {name} (d = {case.model.d}; {frames} frames after {WARM_UP} of warm-up, median of {repeat})"
    )
    results: dict[str, Optional[float]] = {}
    if handfit is not None:
        worst_abs, worst_sd = check_same_estimate(case, n_frames)
        verdict = "same estimate" if worst_sd < 1e-6 else "DIFFERENT ESTIMATE"
        print(
            f"  numpy vs handfit (update='ekf'), {n_frames} frames: max |Δmean| = {worst_abs:.2e}, "
            f"max |Δmean|/σ = {worst_sd:.2e} → {verdict}"
        )
    # numpy, warmed up
    warm = NumpyFilter(case.model, case.cons, case.mean.copy(), case.cov.copy())
    warm.update(case.obs[0])
    for k in range(1, WARM_UP):
        warm.step(case.obs[k])
    timed = case.obs[WARM_UP : WARM_UP + frames]

    def run_numpy() -> int:
        f = warm.copy()
        for o in timed:
            f.step(o)
        return len(timed)

    results["numpy"] = per_call(run_numpy, repeat)
    make, one, prepared = filterpy_runner(case, timed)

    def run_filterpy() -> int:
        ekf = make(warm.x, warm.p)
        for o in prepared:
            one(ekf, o)
        return len(prepared)

    results["filterpy"] = per_call(run_filterpy, repeat)
    # filterpy's own algebra only: H and h(x) precomputed (at the warm state) per frame.
    fixed = [linearize(case.model, warm.x, o) for o in timed]

    def run_filterpy_algebra() -> int:
        ekf = make(warm.x, warm.p)
        for o, (_, h, hmat, _) in zip(prepared, fixed):
            ekf.predict()
            ekf.update(o["y"], lambda x, hmat=hmat: hmat, lambda x, h=h: h, R=o["r"])
        return len(prepared)

    results["filterpy_algebra"] = per_call(run_filterpy_algebra, repeat)

    def run_linearize() -> int:
        for o in timed:
            linearize(case.model, warm.x, o)
        return len(timed)

    results["linearize"] = per_call(run_linearize, repeat)
    if handfit is not None:
        for update in ("ekf", "iterated"):
            tr = handfit_tracker(case, update)
            tr.update(case.hf_obs[0])
            for k in range(1, WARM_UP):
                tr.advance(case.hf_obs[k])
            hf_timed = case.hf_obs[WARM_UP : WARM_UP + frames]
            for method in ("advance", "step"):

                def run_handfit(tr=tr, method=method) -> int:
                    t = tr.copy()
                    call = getattr(t, method)
                    for o in hf_timed:
                        call(o)
                    return len(hf_timed)

                results[f"py_{method}_{update}"] = per_call(run_handfit, repeat)
                # The same loop inside Rust, timed around the Rust calls only, in this process
                # and interleaved with Python runs: overhead = Python per call − this per frame.
                py_times, rust_times = [], []
                for _ in range(repeat):
                    t = tr.copy()
                    rust_times.append(t.timed_steps(hf_timed, estimate=(method == "step")) / len(hf_timed))
                    t = tr.copy()
                    call = getattr(t, method)
                    start = time.perf_counter()
                    for o in hf_timed:
                        call(o)
                    py_times.append((time.perf_counter() - start) / len(hf_timed))
                diffs = sorted(p - r for p, r in zip(py_times, rust_times))
                results[f"inproc_{method}_{update}"] = statistics.median(rust_times)
                results[f"overhead_{method}_{update}"] = (statistics.median(diffs), diffs[0], diffs[-1])
    results["rust_ekf"] = criterion_median(crit, f"step_ekf/{name}")
    results["rust_iterated"] = criterion_median(crit, f"step/{name}")
    results["rust_step_estimate"] = criterion_median(crit, f"step_estimate/{name}")

    base = results["numpy"]
    rep.row("numpy step (dense predict, rank-one truncation, EKF)", base, "= 1")
    fp = results["filterpy"]
    rep.row("filterpy EKF predict+update (no constraints)", fp, f"numpy/filterpy {ratio(base, fp)}")
    rep.row("  of which filterpy's algebra (H, h(x) given)", results["filterpy_algebra"], "")
    rep.row("  numpy observation model h(x), H alone", results["linearize"], "")
    if handfit is not None:
        for update in ("ekf", "iterated"):
            for method in ("advance", "step"):
                t = results[f"py_{method}_{update}"]
                label = f"handfit Tracker.{method} from Python, update='{update}'"
                rep.row(label, t, f"numpy/handfit {ratio(base, t)}")
    else:
        print("  handfit: `import handfit` failed — Rust side from criterion only")
    rust_rows = (("rust_ekf", "step_ekf"), ("rust_iterated", "step"), ("rust_step_estimate", "step_estimate"))
    for key, group in rust_rows:
        bench = f"{group}/{name}"
        t = results[key]
        rep.row(
            f"criterion {bench} (Rust)",
            t,
            f"numpy/Rust {ratio(base, t)}   filterpy/Rust {ratio(results['filterpy'], t)}"
            f"   filterpy algebra/Rust {ratio(results['filterpy_algebra'], t)}",
        )
    if handfit is not None:
        pairs = (
            ("advance", "ekf", "rust_ekf", "Tracker::advance"),
            ("advance", "iterated", "rust_iterated", "Tracker::advance"),
            ("step", "iterated", "rust_step_estimate", "Tracker::step"),
        )
        for method, update, key, rust_name in pairs:
            py, rust = results[f"py_{method}_{update}"], results[key]
            if py is not None and rust is not None:
                print(
                    f"  Python overhead of Tracker.{method} ('{update}') over criterion's Rust {rust_name}: "
                    f"{(py - rust) * 1e6:+.1f} µs (different processes and times)"
                )
            med, lo, hi = results[f"overhead_{method}_{update}"]
            inproc = results[f"inproc_{method}_{update}"]
            print(
                f"  Python overhead of Tracker.{method} ('{update}') over the same loop in Rust, same process "
                f"(Rust {inproc * 1e6:.1f} µs/frame): {med * 1e6:+.1f} µs, runs {lo * 1e6:+.1f} … {hi * 1e6:+.1f} µs "
                f"(target ≤ 5 µs)"
            )
    return results


# ---------------------------------------------------------------------------------------
# (c): truncation
# ---------------------------------------------------------------------------------------


def predicted_gaussian(case: Case) -> tuple[np.ndarray, np.ndarray]:
    """What the truncation of frame WARM_UP + 1 receives (as in benches/setup.rs)."""
    a, u = dynamics(case.model)
    if handfit is not None:
        tr = handfit_tracker(case, "iterated")
        tr.update(case.hf_obs[0])
        for k in range(1, WARM_UP):
            tr.advance(case.hf_obs[k])
        x, p = tr.mean, tr.cov
    else:
        nf = NumpyFilter(case.model, case.cons, case.mean.copy(), case.cov.copy())
        nf.update(case.obs[0])
        for k in range(1, WARM_UP):
            nf.step(case.obs[k])
        x, p = nf.reported()
    p = a @ p @ a.T + u
    return a @ x, 0.5 * (p + p.T)


def compare_truncation(case: Case, repeat: int, crit: Optional[Path]) -> None:
    name = case.model.name
    x, p = predicted_gaussian(case)
    rep = Report(f"truncation, {name} ({len(case.cons.lower)} constraints, predicted Gaussian after {WARM_UP} frames)")
    xr, pr = truncate(x, p, case.cons)
    xe, pe = truncate_eigen(x, p, case.cons)
    print(
        f"  rank-one vs eigendecomposition form: max |Δmean| = {np.abs(xr - xe).max():.1e}, "
        f"max |ΔP| = {np.abs(pr - pe).max():.1e}"
    )
    inner = max(1, 2000 // (case.model.d * 4))
    t_rank = per_call(calls(lambda: truncate(x, p, case.cons), inner), repeat)
    t_eig = per_call(calls(lambda: truncate_eigen(x, p, case.cons), 1), repeat)
    t_py = None
    if handfit is not None:
        arrays = (case.cons.phi, case.cons.lower, case.cons.upper)
        t_py = per_call(calls(lambda: handfit.truncate_gaussian(x, p, *arrays, SKIP), inner), repeat)
        hx, hp = handfit.truncate_gaussian(x, p, *arrays, SKIP)
        print(
            f"  handfit.truncate_gaussian vs numpy rank-one: max |Δmean| = {np.abs(hx - xr).max():.1e}, "
            f"max |ΔP| = {np.abs(hp - pr).max():.1e}"
        )
    rust = criterion_median(crit, f"truncate/{name}")
    rust_ref = criterion_median(crit, f"truncate_reference/{name}")
    rep.row("numpy eigendecomposition form (paper eq. 19–27)", t_eig, "= 1")
    rep.row("numpy rank-one form", t_rank, f"eig/rank-one {ratio(t_eig, t_rank)}")
    if t_py is not None:
        rep.row("handfit.truncate_gaussian from Python (rank-one)", t_py, f"numpy eig/handfit {ratio(t_eig, t_py)}")
    rep.row(
        f"criterion truncate/{name} (Rust rank-one)",
        rust,
        f"numpy eig/Rust {ratio(t_eig, rust)}   numpy rank-one/Rust {ratio(t_rank, rust)}",
    )
    rep.row(
        f"criterion truncate_reference/{name} (Rust eig)",
        rust_ref,
        f"Rust eig/Rust rank-one {ratio(rust_ref, rust)} (target ≥ 20 for five_finger)",
    )


# ---------------------------------------------------------------------------------------
# (d): vision — OpenCV against handfit.extract_features
# ---------------------------------------------------------------------------------------


def bench_mask(width: int, height: int):
    """The criterion feature ids' mask (fixtures/bench/mask_WxH.png, written by benches/vision.rs)
    as uint8 0/255, and the PNG's bytes."""
    import cv2

    path = ROOT / "fixtures" / "bench" / f"mask_{width}x{height}.png"
    data = path.read_bytes()
    gray = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
    if gray is None or gray.shape != (height, width):
        raise RuntimeError(f"{path}: not a {width}x{height} gray PNG")
    return np.where(gray > 127, 255, 0).astype(np.uint8), data


def opencv_features(mask, dist_mask: int) -> int:
    """findContours → convexHull → convexityDefects → distanceTransform (+ its maximum: the palm)
    → fitLine on the contour between consecutive deep defects (the finger candidates).

    `dist_mask`: cv2.DIST_MASK_PRECISE (exact, as handfit's) or 5 (OpenCV's 5×5 approximation)."""
    import cv2

    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    contour = max(contours, key=cv2.contourArea)
    hull = cv2.convexHull(contour, returnPoints=False)
    defects = cv2.convexityDefects(contour, hull)
    dist = cv2.distanceTransform(mask, cv2.DIST_L2, dist_mask)
    cv2.minMaxLoc(dist)
    # Depths are fixed-point (× 256): deeper than 4 px.
    # (OpenCV 4 returns them as n × 1 × 4, OpenCV 5 as n × 4.)
    rows = defects.reshape(-1, 4) if defects is not None else np.zeros((0, 4), dtype=np.int32)
    deep = sorted(int(f) for _, _, f, depth in rows if depth > 256 * 4)
    lines = 0
    for a, b in zip(deep, deep[1:] + deep[:1]):
        pts = contour[a : b + 1] if a < b else np.concatenate([contour[a:], contour[: b + 1]])
        if len(pts) >= 5:
            cv2.fitLine(pts, cv2.DIST_L2, 0, 0.01, 0.01)
            lines += 1
    return lines


def ratio2(a: Optional[float], b: Optional[float]) -> str:
    """A ratio with two decimals (the vision ratios are near 1)."""
    return "n/a" if a is None or b is None else f"{a / b:.2f}×"


def compare_vision(repeat: int, crit: Optional[Path]) -> None:
    """OpenCV's contour pipeline against handfit.extract_features on the criterion ids' masks."""
    rep = Report("vision: OpenCV contour pipeline vs handfit.extract_features (same masks)")
    if handfit is None or not hasattr(handfit, "extract_features"):
        print("  skipped: the handfit module has no extract_features")
        return
    try:
        import cv2
    except ImportError:
        print("  skipped: OpenCV is not installed (pip install opencv-python-headless)")
        return
    cv2.setNumThreads(1)
    print(f"  OpenCV {cv2.__version__}, single thread; masks fixtures/bench/mask_*.png (criterion's vision/features_*)")
    extract = getattr(handfit, "extract_features")
    for width, height in ((320, 240), (640, 480)):
        mask, png = bench_mask(width, height)
        hand = mask > 0  # handfit.extract_features takes a bool (H, W) mask
        f = extract(hand)
        inner = 200 if width == 320 else 100
        t_cv = per_call(calls(lambda: opencv_features(mask, 5), inner), repeat)
        t_exact = per_call(calls(lambda: opencv_features(mask, cv2.DIST_MASK_PRECISE), inner), repeat)
        t_dt = per_call(calls(lambda: cv2.distanceTransform(mask, cv2.DIST_L2, 5), inner), repeat)
        t_hf = per_call(calls(lambda: extract(hand), inner), repeat)
        t_dec = per_call(calls(lambda: cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE), inner), repeat)
        rust = criterion_median(crit, f"vision/features_{width}x{height}")
        lines = opencv_features(mask, 5)
        print(f"  {width}×{height}: handfit finds {len(f.protrusions)} protrusions, OpenCV fits {lines} lines")
        rep.row(f"OpenCV contour pipeline {width}×{height} (5×5 distance mask)", t_cv, "= 1")
        rep.row("  … of which distanceTransform (5×5)", t_dt, "")
        rep.row(f"OpenCV contour pipeline {width}×{height} (exact distance)", t_exact, f"{ratio2(t_exact, t_cv)}")
        rep.row(f"handfit.extract_features {width}×{height} (Python)", t_hf, f"handfit/OpenCV {ratio2(t_hf, t_cv)} (target ≤ 1)")
        rep.row(f"criterion vision/features_{width}x{height} (Rust)", rust, f"Rust/OpenCV {ratio2(rust, t_cv)}, Rust/OpenCV exact {ratio2(rust, t_exact)}")
        rep.row(f"cv2.imdecode of the mask's PNG {width}×{height}", t_dec, "(for scale)")
    rust = criterion_median(crit, "vision/silhouette_320x240")
    rep.row("criterion vision/silhouette_320x240 (decode + mask)", rust, "")
    rust = criterion_median(crit, "pipeline/frame_320x240")
    rep.row("criterion pipeline/frame_320x240", rust, "target ≤ 2 ms")



# ---------------------------------------------------------------------------------------


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=5, help="timed runs per measurement (median)")
    parser.add_argument("--frames", type=int, default=200, help="frames per timed run")
    parser.add_argument(
        "--criterion-dir", help="criterion output (default: $CARGO_TARGET_DIR/criterion, target-bench/criterion)"
    )
    parser.add_argument("--only", choices=["two_finger", "five_finger"], help="one preset only")
    parser.add_argument("--vision-only", action="store_true", help="only the vision section (d)")
    args = parser.parse_args()
    crit = find_criterion_dir(args.criterion_dir)
    print(f"# handfit side-by-side (numpy {np.__version__}, python {sys.version.split()[0]})")
    where = f"imported from {Path(handfit.__file__).parent}" if handfit else "NOT available"
    print(f"handfit Python module: {where}")
    print(f"criterion results: {crit or 'not found (run cargo bench --bench handfit first)'}")
    for model in (TWO, FIVE):
        if args.vision_only or (args.only and model.name != args.only):
            continue
        frames = WARM_UP + args.frames
        case = case_from_handfit(model, frames) if handfit is not None else case_from_numpy(model, frames)
        if handfit is None:
            print(f"\n(data for {model.name}: numpy stand-in simulator, not the criterion scenario; ratios indicative)")
        compare_steps(case, args.repeat, args.frames, crit)
        compare_truncation(case, args.repeat, crit)
    compare_vision(args.repeat, crit)
    return 0


if __name__ == "__main__":
    sys.exit(main())
