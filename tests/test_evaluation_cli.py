"""evaluate() and the ``odolib eval`` command (odolib.evaluation), on files written to a tmp dir.

The printed numbers are checked against evo's APE/RPE on the same files, and against
odolib.metrics on the same associated poses.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from odolib.cli import main
from odolib.evaluation import evaluate, format_report
from odolib.geometry import se3_exp
from odolib.metrics import ate, kitti_drift, rpe
from odolib.trajectory import (
    Trajectory, write_euroc_groundtruth, write_kitti_poses, write_kitti_times, write_tum,
)

evo_fi = pytest.importorskip("evo.tools.file_interface")
evo_sync = pytest.importorskip("evo.core.sync")
evo_metrics = pytest.importorskip("evo.core.metrics")
evo_ape = pytest.importorskip("evo.main_ape").ape
evo_rpe = pytest.importorskip("evo.main_rpe").rpe


def drive(n: int, step: float, seed: int = 0, dt: float = 0.1, t0: float = 50.0):
    rng = np.random.default_rng(seed)
    G, P = [np.eye(4)], [np.eye(4)]
    for i in range(n - 1):
        M = se3_exp([step, 0, 0, 0, 0, 0.03 * np.sin(i / 40)])
        G.append(G[-1] @ M)
        P.append(P[-1] @ M @ se3_exp(rng.normal(scale=[0.01, 0.01, 0.005, 0.001, 0.001, 0.002])))
    P = np.einsum("ij,njk->nik", se3_exp([1.0, 2.0, 0.0, 0.0, 0.0, 0.5]), np.array(P))
    t = t0 + dt * np.arange(n)
    return Trajectory(t, np.array(G)), Trajectory(t, P)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A 150 m drive at 10 Hz (ground truth, TUM) and a 5 Hz estimate with jittered stamps."""
    d = tmp_path_factory.mktemp("eval")
    gt, est = drive(1500, step=0.1)
    rng = np.random.default_rng(1)
    est_t = est.timestamps + rng.uniform(-0.004, 0.004, len(est))
    est = Trajectory(est_t, est.poses)[::2]
    write_tum(d / "gt.txt", gt)
    write_tum(d / "est.txt", est)
    return d, gt, est


def run_cli(*argv) -> tuple[int, str, str]:
    proc = subprocess.run([sys.executable, "-m", "odolib.cli", *map(str, argv)],
                          capture_output=True, text=True, timeout=120)
    return proc.returncode, proc.stdout, proc.stderr


def evo_traj(path):
    return evo_fi.read_tum_trajectory_file(str(path))


def test_cli_prints_the_numbers_evo_computes(files):
    d, gt, est = files
    code, out, err = run_cli("eval", d / "gt.txt", d / "est.txt", "--align", "se3", "--plot",
                             d / "plot.png")
    assert code == 0, err
    ref, es = evo_sync.associate_trajectories(evo_traj(d / "gt.txt"), evo_traj(d / "est.txt"),
                                              max_diff=0.02)
    e_ape = evo_ape(ref, es, evo_metrics.PoseRelation.translation_part, align=True)
    ref, es = evo_sync.associate_trajectories(evo_traj(d / "gt.txt"), evo_traj(d / "est.txt"),
                                              max_diff=0.02)
    e_rpe = evo_rpe(ref, es, evo_metrics.PoseRelation.translation_part, delta=1,
                    delta_unit=evo_metrics.Unit.frames, pairs_from_reference=True)
    assert f"{e_ape.stats['rmse']:.6g}" in out
    assert f"{e_ape.stats['max']:.6g}" in out
    assert f"{e_rpe.stats['rmse']:.6g}" in out
    assert "750 pose pairs by timestamp" in out
    assert "ATE translation [m]" in out and "RPE rotation [deg]" in out
    assert "KITTI drift over" in out and "100..800 m" in out
    png = (d / "plot.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_evaluate_equals_the_metrics_on_associated_poses(files):
    _, gt, est = files
    rep = evaluate(gt, est, align="se3", delta=5)
    assert len(rep.idx_gt) == len(est) and rep.association == "timestamps"
    np.testing.assert_array_equal(rep.idx_gt, np.arange(0, len(gt), 2))
    direct = ate(gt[rep.idx_gt], est, "se3")
    assert rep.ate.rmse == pytest.approx(direct.rmse, rel=1e-12)
    r = rpe(gt[rep.idx_gt], est, delta=5)
    np.testing.assert_allclose(rep.rpe.trans_errors, r.trans_errors, rtol=1e-9)
    dr = kitti_drift(gt[rep.idx_gt], est)
    assert rep.drift.trans_pct == pytest.approx(dr.trans_pct, rel=1e-9)
    s = rep.summary()
    assert s["ate_rmse_m"] == rep.ate.rmse and s["pairs"] == len(est)
    text = format_report(rep)
    assert f"{rep.drift.trans_pct:.6g} %" in text


def test_short_paths_use_short_drift_segments_or_none():
    gt, est = drive(400, step=0.1)  # 40 m
    rep = evaluate(gt, est)
    np.testing.assert_array_equal(rep.drift.lengths, np.arange(10.0, 81.0, 10.0))
    assert any("shorter than 100 m" in n for n in rep.notes)
    gt, est = drive(50, step=0.1)  # 5 m
    rep = evaluate(gt, est)
    assert rep.drift is None and any("too short" in n for n in rep.notes)
    assert "KITTI drift: not computed" in format_report(rep)
    rep = evaluate(gt, est, drift_lengths=(1.0, 2.0))
    assert rep.drift is not None and rep.drift.counts.sum() > 0


def test_sim3_alignment_and_metre_deltas_in_process(files, capsys):
    d, gt, est = files
    code = main(["eval", str(d / "gt.txt"), str(d / "est.txt"), "--align", "sim3", "--delta",
                 "10", "--delta-unit", "m", "--drift-lengths", "20,40"])
    out = capsys.readouterr().out
    assert code == 0
    rep = evaluate(gt, est, align="sim3", delta=10.0, delta_unit="m", drift_lengths=(20.0, 40.0))
    assert f"{rep.ate.rmse:.6g}" in out and f"{rep.rpe.trans.rmse:.6g}" in out
    assert "RPE over delta = 10 m" in out and "20..40 m" in out
    assert f"scale s = {rep.ate.s:.6g}" in out


def test_kitti_files_without_times_are_associated_by_index(tmp_path, capsys):
    gt, est = drive(300, step=0.5)
    write_kitti_poses(tmp_path / "gt.txt", gt)
    write_kitti_poses(tmp_path / "est.txt", est[:290])
    assert main(["eval", str(tmp_path / "gt.txt"), str(tmp_path / "est.txt")]) == 0
    out = capsys.readouterr().out
    assert "290 pose pairs by index" in out and "compared the first 290" in out
    assert f"{ate(gt[:290], est[:290]).rmse:.6g}" in out
    # with times.txt files the stamps are matched instead
    write_kitti_times(tmp_path / "t_gt.txt", gt.timestamps)
    write_kitti_times(tmp_path / "t_est.txt", est.timestamps[:290])
    assert main(["eval", str(tmp_path / "gt.txt"), str(tmp_path / "est.txt"), "--format", "kitti",
                 "--gt-times", str(tmp_path / "t_gt.txt"),
                 "--est-times", str(tmp_path / "t_est.txt")]) == 0
    assert "290 pose pairs by timestamp" in capsys.readouterr().out


def test_mixed_formats_and_time_offset(tmp_path, capsys):
    gt, est = drive(200, step=0.5)
    write_euroc_groundtruth(tmp_path / "data.csv", gt)
    shifted = Trajectory(est.timestamps - 0.3, est.poses)  # the estimate's clock runs 0.3 s early
    write_tum(tmp_path / "est.txt", shifted)
    assert main(["eval", str(tmp_path / "data.csv"), str(tmp_path / "est.txt"), "--offset", "0.3",
                 "--align", "origin"]) == 0
    out = capsys.readouterr().out
    assert "[euroc, 200 poses]" in out and "[tum, 200 poses]" in out
    assert "200 pose pairs by timestamp" in out
    assert f"{ate(gt, est, 'origin').rmse:.6g}" in out


def test_errors_name_the_file(files, tmp_path):
    d, _, _ = files
    code, out, err = run_cli("eval", d / "gt.txt", tmp_path / "missing.txt")
    assert code == 2 and "missing.txt" in err and "no such" in err
    bad = tmp_path / "bad.txt"
    bad.write_text("0 0 0 0 0 0 0 1\n1 0 0 0 0 0 1\n")
    assert main(["eval", str(d / "gt.txt"), str(bad), "--format", "tum"]) == 2


def test_no_overlap_in_time_is_a_clear_error(tmp_path, capsys):
    gt, est = drive(100, step=0.5)
    write_tum(tmp_path / "gt.txt", gt)
    write_tum(tmp_path / "est.txt", Trajectory(est.timestamps + 1000.0, est.poses))
    assert main(["eval", str(tmp_path / "gt.txt"), str(tmp_path / "est.txt")]) == 2
    assert "no timestamps of est within 0.02 s of gt" in capsys.readouterr().err


def test_evaluate_rejects_arrays():
    with pytest.raises(TypeError, match="gt: expected a Trajectory"):
        evaluate(np.zeros((3, 4, 4)), np.zeros((3, 4, 4)))
