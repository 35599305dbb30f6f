"""Evaluate an estimated trajectory against ground truth, and the ``odolib eval`` command.

:func:`evaluate` reads as its steps: associate the poses (by timestamp, or by index for KITTI
files without times), align the estimate (ATE), then measure the relative errors (RPE) and,
where the ground-truth path is long enough, the KITTI drift. :func:`format_report` prints the
numbers as a table; :func:`plot_report` draws a top view and the error over time.

Command line::

    odolib eval GT EST [--format kitti|tum|euroc] [--align none|se3|sim3|origin]
                [--delta N --delta-unit frames|m] [--plot out.png] ...
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .metrics import (
    ALIGNMENTS, KITTI_LENGTHS, ATEResult, DriftResult, ErrorStats, RPEResult, ate, kitti_drift, rpe,
)
from .trajectory import FORMATS, Trajectory, associate, detect_format, read_trajectory

__all__ = ["EvaluationReport", "evaluate", "format_report", "plot_report", "add_eval_command",
           "SHORT_LENGTHS"]

#: Segment lengths [m] for the drift of sequences shorter than KITTI's shortest 100 m segment.
SHORT_LENGTHS = (10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0)


@dataclass(eq=False)
class EvaluationReport:
    """Everything :func:`evaluate` measured.

    gt, est: the associated trajectories (pose k of one belongs to pose k of the other; ``est``
        as given, before alignment); idx_gt, idx_est: (K,) indices into the inputs.
    association: "timestamps" or "index"; max_difference, offset: the association tolerance and
        the time offset added to the estimate's timestamps [s].
    ate: ATEResult (errors [m], rot_errors [rad]); rpe: RPEResult (trans [m], rot [rad]);
    drift: DriftResult or None when the path is too short (see ``notes``).
    notes: sentences about choices made on the way (fallbacks, truncations).
    """

    gt: Trajectory
    est: Trajectory
    idx_gt: np.ndarray
    idx_est: np.ndarray
    association: str
    max_difference: float
    offset: float
    ate: ATEResult
    rpe: RPEResult
    drift: DriftResult | None
    notes: list[str] = field(default_factory=list)

    def summary(self) -> dict[str, float]:
        """The headline numbers: ATE RMSE [m], RPE translation RMSE [m] and rotation RMSE [deg],
        drift [%] and [deg/m] (NaN without drift)."""
        return {
            "ate_rmse_m": self.ate.rmse,
            "rpe_trans_rmse_m": self.rpe.trans.rmse,
            "rpe_rot_rmse_deg": self.rpe.rot_deg.rmse,
            "drift_trans_pct": self.drift.trans_pct if self.drift else float("nan"),
            "drift_rot_deg_per_m": self.drift.rot_deg_per_m if self.drift else float("nan"),
            "pairs": float(len(self.idx_gt)),
        }


def evaluate(gt: Trajectory, est: Trajectory, align: str = "se3", max_difference: float = 0.02,
             offset: float = 0.0, delta: float = 1, delta_unit: str = "frames",
             all_pairs: bool = False, by_index: bool = False,
             drift_lengths="auto", drift_step: int = 10) -> EvaluationReport:
    """Associate, align and measure an estimate against the ground truth.

    gt, est: the two trajectories (timestamps [s], poses ``T_w_b``).
    align: alignment of the ATE ("none", "se3", "sim3", "origin"); the RPE and the drift are
        measured on the aligned estimate, so "sim3" also corrects their scale (rigid alignments
        do not change them).
    max_difference: association tolerance [s]; offset: added to est's timestamps [s].
    delta, delta_unit, all_pairs: the RPE pairs (see :func:`odolib.metrics.rpe`).
    by_index: pair pose i with pose i instead of matching timestamps (KITTI files without
        times.txt); the longer trajectory is cut to the shorter one.
    drift_lengths: KITTI segment lengths [m]; "auto" takes KITTI's 100..800 m when the
        ground-truth path exceeds 100 m, else ``SHORT_LENGTHS`` (10..80 m) when it exceeds 10 m,
        else no drift; None: no drift.
    drift_step: first frame of a segment every ``drift_step`` frames.
    """
    for name, tr in (("gt", gt), ("est", est)):
        if not isinstance(tr, Trajectory):
            raise TypeError(f"{name}: expected a Trajectory, got {type(tr).__name__}")
    notes: list[str] = []

    # 1. associate
    if by_index:
        k = min(len(gt), len(est))
        if len(gt) != len(est):
            notes.append(f"gt has {len(gt)} poses and est {len(est)}: compared the first {k}")
        idx_gt = idx_est = np.arange(k)
        how = "index"
    else:
        idx_gt, idx_est = associate(gt.timestamps, est.timestamps, max_difference, offset)
        how = "timestamps"
        if len(idx_gt) == 0:
            raise ValueError(
                f"no timestamps of est within {max_difference} s of gt (gt {gt.timestamps[0]:.3f} .. "
                f"{gt.timestamps[-1]:.3f} s, est {est.timestamps[0]:.3f} .. {est.timestamps[-1]:.3f} s, "
                f"offset {offset} s); are both in seconds of the same clock? try --offset, "
                f"--max-diff, or associate by index")
    if len(idx_gt) < 3:
        raise ValueError(f"only {len(idx_gt)} associated poses; at least 3 are needed")
    g, e = gt[idx_gt], est[idx_est]

    # 2. align and measure the absolute error
    ate_result = ate(g, e, align=align)
    aligned = Trajectory(g.timestamps, ate_result.aligned)

    # 3. relative errors, on the aligned estimate
    rpe_result = rpe(g, aligned, delta=delta, unit=delta_unit, all_pairs=all_pairs)

    # 4. drift over segments of ground-truth path, if it is long enough
    drift = None
    length = g.path_length
    if isinstance(drift_lengths, str) and drift_lengths == "auto":
        if length > KITTI_LENGTHS[0]:
            lengths = KITTI_LENGTHS
        elif length > SHORT_LENGTHS[0]:
            lengths = SHORT_LENGTHS
            notes.append(f"path of {length:.1f} m is shorter than 100 m: drift over short segments "
                         f"of 10..80 m (not comparable with KITTI's 100..800 m figures)")
        else:
            lengths = None
            notes.append(f"path of {length:.2f} m is too short for a drift figure (needs > 10 m)")
    else:
        lengths = drift_lengths
    if lengths is not None:
        if length <= min(lengths):
            notes.append(f"path of {length:.2f} m is shorter than every drift segment length: no drift")
        else:
            drift = kitti_drift(g, aligned, lengths=lengths, step=drift_step)
    return EvaluationReport(g, e, np.asarray(idx_gt), np.asarray(idx_est), how,
                            float(max_difference), float(offset), ate_result, rpe_result, drift, notes)


# --------------------------------------------------------------------------------------------
# Output
# --------------------------------------------------------------------------------------------

_ALIGN_WORDS = {"none": "none (compared as given)", "se3": "se3 (Umeyama, rigid)",
                "sim3": "sim3 (Umeyama with scale)", "origin": "origin (first poses coincide)"}


def _row(label: str, st: ErrorStats) -> str:
    vals = "".join(f"{getattr(st, k):>12.6g}" for k in ("rmse", "mean", "median", "std", "min", "max"))
    return f"{label:<30}{vals}{st.count:>8d}"


def format_report(report: EvaluationReport, gt_label: str = "gt", est_label: str = "est") -> str:
    """The report as a readable text table (numbers with 6 significant digits)."""
    r = report
    lines = [
        f"ground truth: {gt_label} ({len(r.gt)} associated poses, {r.gt.duration:.3f} s, "
        f"path {r.gt.path_length:.3f} m)",
        f"estimate:     {est_label}",
    ]
    if r.association == "timestamps":
        lines.append(f"association:  {len(r.idx_gt)} pose pairs by timestamp (max difference "
                     f"{r.max_difference:g} s, offset {r.offset:g} s)")
    else:
        lines.append(f"association:  {len(r.idx_gt)} pose pairs by index")
    a = r.ate
    lines.append(f"alignment:    {_ALIGN_WORDS[a.align]}, scale s = {a.s:.6g}")
    lines.append("")
    header = f"{'metric':<30}" + "".join(f"{k:>12}" for k in
                                         ("rmse", "mean", "median", "std", "min", "max")) + f"{'n':>8}"
    lines += [header, "-" * len(header)]
    lines.append(_row("ATE translation [m]", a.stats))
    lines.append(_row("ATE rotation [deg]", a.rot.scaled(np.degrees(1.0))))
    d = f"{r.rpe.delta:g} {'frames' if r.rpe.unit == 'frames' else 'm'}"
    pairs = "all pairs" if r.rpe.all_pairs else "consecutive"
    lines.append(_row(f"RPE translation [m]", r.rpe.trans))
    lines.append(_row(f"RPE rotation [deg]", r.rpe.rot_deg))
    lines.append(f"  (RPE over delta = {d}, {pairs})")
    lines.append("")
    if r.drift is not None:
        dr = r.drift
        lines.append(f"KITTI drift over {int(dr.counts.sum())} segments of "
                     f"{dr.lengths.min():g}..{dr.lengths.max():g} m: translation "
                     f"{dr.trans_pct:.6g} %, rotation {dr.rot_deg_per_m:.6g} deg/m")
        lines.append(f"  {'length [m]':>10} {'trans [%]':>12} {'rot [deg/m]':>12} {'segments':>9}")
        for L, tp, rd, c in zip(dr.lengths, dr.trans_pct_per_length, dr.rot_deg_per_m_per_length,
                                dr.counts):
            lines.append(f"  {L:>10g} {tp:>12.6g} {rd:>12.6g} {int(c):>9d}")
    else:
        lines.append("KITTI drift: not computed")
    for note in r.notes:
        lines.append(f"note: {note}")
    return "\n".join(lines)


def plot_report(report: EvaluationReport, path=None, title: str | None = None):
    """Top view (ground truth and aligned estimate) and the ATE over time; saved to ``path``
    (PNG, ...) when given. Returns the matplotlib figure."""
    from .plotting import new_axes, plot_errors, plot_topview

    fig, (ax_top, ax_err) = new_axes(2, width=5.5, height=4.5)
    label = f"estimate ({report.ate.align} aligned)"
    plot_topview({"gt": report.gt.positions, "estimate": report.ate.aligned[:, :3, 3]}, ax=ax_top,
                 labels={"gt": "ground truth", "estimate": label}, title=title or "top view")
    t = report.gt.timestamps - report.gt.timestamps[0]
    plot_errors(t, {"estimate": report.ate.errors}, ax=ax_err, ylabel="position error [m]",
                labels={"estimate": f"ATE (RMSE {report.ate.rmse:.3g} m)"},
                title="absolute error over time")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


# --------------------------------------------------------------------------------------------
# odolib eval
# --------------------------------------------------------------------------------------------

def add_eval_command(subparsers) -> argparse.ArgumentParser:
    """Register ``odolib eval`` on an argparse subparsers object."""
    p = subparsers.add_parser(
        "eval", help="ATE, RPE and KITTI drift of an estimated trajectory",
        description="Compare an estimated trajectory with the ground truth: absolute trajectory "
                    "error after alignment, relative pose error, and the KITTI drift.")
    p.add_argument("gt", help="ground-truth trajectory file")
    p.add_argument("est", help="estimated trajectory file")
    p.add_argument("--format", choices=FORMATS, default=None,
                   help="format of both files (default: detect each from its content)")
    p.add_argument("--align", choices=ALIGNMENTS, default="se3", help="ATE alignment (default: se3)")
    p.add_argument("--delta", type=float, default=1, help="RPE pair distance (default: 1)")
    p.add_argument("--delta-unit", choices=("frames", "m"), default="frames",
                   help="unit of --delta (default: frames)")
    p.add_argument("--all-pairs", action="store_true",
                   help="RPE from every pose instead of consecutive, non-overlapping pairs")
    p.add_argument("--max-diff", type=float, default=0.02,
                   help="timestamp association tolerance [s] (default: 0.02)")
    p.add_argument("--offset", type=float, default=0.0,
                   help="time offset added to the estimate's timestamps [s] (default: 0)")
    p.add_argument("--gt-times", default=None, help="KITTI times.txt of the ground truth")
    p.add_argument("--est-times", default=None, help="KITTI times.txt of the estimate")
    p.add_argument("--drift-lengths", default="auto",
                   help="comma-separated drift segment lengths [m], 'auto' (default) or 'none'")
    p.add_argument("--plot", default=None, metavar="OUT.png",
                   help="write a top view and the error over time to this image file")
    p.set_defaults(func=_run_eval)
    return p


def _read(path: str, fmt: str | None, times: str | None) -> tuple[Trajectory, str, bool]:
    """(trajectory, format, timed): timed is False for a KITTI file read without times."""
    fmt = fmt or detect_format(path)
    if fmt == "kitti":
        return read_trajectory(path, "kitti", timestamps=times), fmt, times is not None
    if times is not None:
        raise ValueError(f"{path}: --gt-times/--est-times apply to KITTI files only, this is {fmt}")
    return read_trajectory(path, fmt), fmt, True


def _parse_lengths(text: str):
    t = text.strip().lower()
    if t == "auto":
        return "auto"
    if t == "none":
        return None
    try:
        values = tuple(float(v) for v in t.split(",") if v.strip())
    except ValueError:
        raise ValueError(f"--drift-lengths: expected comma-separated numbers [m], 'auto' or 'none', "
                         f"got {text!r}") from None
    if not values:
        raise ValueError("--drift-lengths: no lengths given")
    return values


def _run_eval(args) -> int:
    gt, gt_fmt, gt_timed = _read(args.gt, args.format, args.gt_times)
    est, est_fmt, est_timed = _read(args.est, args.format, args.est_times)
    by_index = not (gt_timed and est_timed)
    delta = int(args.delta) if args.delta_unit == "frames" and float(args.delta).is_integer() else args.delta
    report = evaluate(gt, est, align=args.align, max_difference=args.max_diff, offset=args.offset,
                      delta=delta, delta_unit=args.delta_unit, all_pairs=args.all_pairs,
                      by_index=by_index, drift_lengths=_parse_lengths(args.drift_lengths))
    if by_index:
        report.notes.append("a KITTI file without times: poses associated by index "
                            "(pass --gt-times/--est-times to match timestamps)")
    print(format_report(report, gt_label=f"{args.gt} [{gt_fmt}, {len(gt)} poses]",
                        est_label=f"{args.est} [{est_fmt}, {len(est)} poses]"))
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        out = Path(args.plot)
        out.parent.mkdir(parents=True, exist_ok=True)
        fig = plot_report(report, out, title=f"{Path(args.est).name} vs {Path(args.gt).name}")
        plt.close(fig)
        print(f"plot written to {out}")
    return 0
