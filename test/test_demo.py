"""End-to-end test of the demo: a real detector node, a bag replay over DDS, a real bundle.

The tiny bundle stores flag-filter defaults, so the node publishes a filtered flag: the
demo scores that flag, and the raw scores (``object_score``) for the ROC AUC.
"""

import dataclasses
import json
import os

from gaze_object_detector.bags import format as bag
from gaze_object_detector.cli.main import main
from gaze_object_detector.core.bundle import load_bundle, save_bundle
from gaze_object_detector.core.detector import window_cells
from gaze_object_detector.core.flag_filter import FlagFilter
from gaze_object_detector.core.heatmap import FeatureConfig, SlidingHeatmap
from gaze_object_detector.data.simulate.dataset import simulate_recordings
from gaze_object_detector.data.simulate.simulation import simulate_recording
from gaze_object_detector.learning.training import fit_bundle
from gaze_object_detector.ros import demo
import numpy as np
import pytest
from sklearn.metrics import balanced_accuracy_score, roc_auc_score
from test_bundle import one_window

DOMAIN_ID = 1 + (os.getpid() + 50) % 100
FILTER = {'min_on_s': 0.1, 'min_off_s': 0.2}


@pytest.fixture(scope='module')
def setup(tmp_path_factory):
    """Train a small bundle and convert two simulated 15 s recordings into bags."""
    tmp = tmp_path_factory.mktemp('demo')
    train = simulate_recordings(2, 0.5, seed=11)
    model = save_bundle(fit_bundle(train, FeatureConfig(dims=3, grid=5, window=100),
                                   metadata={'flag_filter': FILTER}), tmp / 'tiny.npz')
    recs = [simulate_recording(f'tiny{k}', 's9', seed=500 + k, minutes=0.25) for k in range(2)]
    bag.convert_recordings(recs, tmp / 'bags', progress=False)
    return model, tmp / 'bags', recs


@pytest.fixture(scope='module')
def result(setup):
    model, bags, _ = setup
    return demo.run_demo(bags=bags, model=model, rate=5.0, eval_rate_hz=30.0,
                         domain_id=DOMAIN_ID, progress=False,
                         node_params={'fallback_model_path': 'none'})   # the tiny bundle's


def test_everything_published_was_received(result, setup):
    _, _, recs = setup
    n_gaze = sum(len(r.gaze_t) for r in recs)
    assert result.gaze_published == result.gaze_received == n_gaze
    assert len(result.eval_stamp) == result.evaluations_node > 0
    # Ground truth is what the replay sent: every scene frame, flags as in the bags.
    np.testing.assert_array_equal(result.gt_t, np.concatenate([r.frame_t for r in recs]))
    np.testing.assert_array_equal(result.gt_detected,
                                  np.concatenate([r.frame_has_box() for r in recs]))
    for k, rec in enumerate(recs):
        stamps = result.eval_stamp[result.eval_recording == k]
        assert np.all(np.diff(stamps) > 0) and np.isin(stamps, rec.gaze_t).all()


def test_summary_is_computed_from_what_the_node_published(result):
    m = result.metrics()
    # Recompute the matching naively: latest evaluation of the same recording at or
    # before each frame.
    preds, gts, errors = [], [], []
    for k, t, gt, gt_box in zip(result.gt_recording, result.gt_t, result.gt_detected,
                                result.gt_box):
        mine = [i for i in range(len(result.eval_stamp))
                if result.eval_recording[i] == k and result.eval_stamp[i] <= t]
        if not mine:
            continue
        i = mine[-1]
        preds.append(bool(result.eval_detected[i]))
        gts.append(bool(gt))
        box = result.eval_box[i]
        if gt and result.eval_detected[i] and np.isfinite(gt_box).all():
            errors.append(np.abs([(gt_box[0] + gt_box[2] - box[0] - box[2]) / 2,
                                  (gt_box[1] + gt_box[3] - box[1] - box[3]) / 2]))
    assert m['frames_evaluated'] == len(preds) > 0
    assert m['frames_total'] == len(result.gt_t) > len(preds)  # windows must fill first
    assert m['accuracy'] == pytest.approx(np.mean(np.array(preds) == np.array(gts)))
    tp = sum(p and g for p, g in zip(preds, gts))
    if sum(preds):
        assert m['precision'] == pytest.approx(tp / sum(preds))
    assert m['recall'] == pytest.approx(tp / sum(gts))
    assert m['box_frames'] == len(errors)
    if errors:
        assert [m['box_mae_px']['cx'], m['box_mae_px']['cy']] == pytest.approx(
            np.mean(errors, axis=0).tolist())
    assert np.isfinite(result.eval_latency_s).all() and (result.eval_latency_s > 0).all()
    assert m['latency_p50_ms'] == pytest.approx(np.median(result.eval_latency_s) * 1e3)
    text = result.summary()
    assert f'scene frames evaluated: {len(preds)} of {len(result.gt_t)}' in text
    assert f'accuracy {m["accuracy"]:.3f}' in text


def test_honest_metrics_per_scene_frame(result):
    """Baseline, balanced accuracy, ROC AUC of the scores and flips/min, recomputed naively."""
    m = result.metrics()
    assert result.score_pairing == 'ok' and result.scores_received == len(result.eval_stamp)
    frames = []   # (bag, frame time, truth, published flag, score) of every evaluated frame
    for k, t, gt in zip(result.gt_recording, result.gt_t, result.gt_detected):
        mine = [i for i in range(len(result.eval_stamp))
                if result.eval_recording[i] == k and result.eval_stamp[i] <= t]
        if mine:
            frames.append((k, t, bool(gt), bool(result.eval_detected[mine[-1]]),
                           result.eval_score[mine[-1]]))
    gts = np.array([f[2] for f in frames])
    preds = np.array([f[3] for f in frames])
    assert 0 < gts.sum() < len(gts)
    assert m['majority'] == pytest.approx(max(gts.mean(), 1 - gts.mean()))
    assert m['balanced_accuracy'] == pytest.approx(balanced_accuracy_score(gts, preds))
    assert m['roc_auc'] == pytest.approx(roc_auc_score(gts, [f[4] for f in frames]))
    flips = {'flag': 0, 'truth': 0}
    minutes = 0.0
    for k in {f[0] for f in frames}:
        mine = [f for f in frames if f[0] == k]
        minutes += (mine[-1][1] - mine[0][1]) / 60e9
        for a, b in zip(mine, mine[1:]):
            flips['truth'] += a[2] != b[2]
            flips['flag'] += a[3] != b[3]
    assert m['flips_per_min'] == pytest.approx(flips['flag'] / minutes)
    assert m['truth_flips_per_min'] == pytest.approx(flips['truth'] / minutes)
    text = result.summary()
    for figure in (f'majority baseline {m["majority"]:.3f}',
                   f'balanced accuracy {m["balanced_accuracy"]:.3f}',
                   f'ROC AUC {m["roc_auc"]:.3f}', f'published {m["flips_per_min"]:.1f}',
                   f'ground truth {m["truth_flips_per_min"]:.1f}',
                   'flag filter min_on_s / min_off_s: 0.1 / 0.2 s'):
        assert figure in text, figure


def test_received_detections_are_the_bundles_predictions_at_their_stamps(result, setup):
    """Pairing check: each received flag, score and box is the model's on its window.

    The flag is the raw one (score > the bundle's rule) through the bundle's flag filter.
    """
    model, _, recs = setup
    bundle = load_bundle(model)
    changed = 0
    for k, rec in enumerate(recs):
        sel = np.flatnonzero(result.eval_recording == k)
        wanted = dict(zip(result.eval_stamp[sel].tolist(), sel.tolist()))
        heatmap = SlidingHeatmap(bundle.config)
        raw = {}
        for t, (x, y, z) in zip(rec.gaze_t.tolist(), rec.gaze_xyz.tolist()):
            if heatmap.push(t, x, y, z) and t in wanted:
                raw[t] = one_window(bundle, *window_cells(heatmap, bundle))
        assert sorted(raw) == result.eval_stamp[sel].tolist()
        flags = FlagFilter.from_dict(FILTER).run(list(raw), [r[1] for r in raw.values()])
        changed += int(np.sum(flags != np.array([r[1] for r in raw.values()])))
        checked = 0
        for (t, (score, _, box)), detected in zip(raw.items(), flags):
            i = wanted[t]
            assert bool(detected) == bool(result.eval_detected[i]), f'stamp {t}'
            assert np.float32(score) == np.float32(result.eval_score[i])
            if detected:  # the node's box: corners in pixels, clamped to the image
                cx, cy, w, h = box
                W, H = rec.width, rec.height
                expected = [np.clip((cx - abs(w) / 2) * W, 0, W),
                            np.clip((cy - abs(h) / 2) * H, 0, H),
                            np.clip((cx + abs(w) / 2) * W, 0, W),
                            np.clip((cy + abs(h) / 2) * H, 0, H)]
                np.testing.assert_allclose(result.eval_box[i], expected, atol=0.01)
            else:
                assert np.isnan(result.eval_box[i]).all()
            checked += 1
        assert checked == len(sel)
    assert changed > 0   # the filter changed some published flags


def test_plot_and_json(result, tmp_path):
    png = demo.plot_result(result, tmp_path / 'demo.png')
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    data = json.loads(demo.write_json(result, tmp_path / 'demo.json').read_text())
    assert data['metrics']['frames_evaluated'] == result.metrics()['frames_evaluated']
    assert data['eval_detected'] == result.eval_detected.tolist()
    assert sorted(p.name for p in tmp_path.iterdir()) == ['demo.json', 'demo.png']


def test_demo_command_errors(tmp_path, setup, capsys):
    _, bags, _ = setup
    assert main(['demo', '--bag', str(tmp_path), '--quiet']) == 1
    assert 'not a rosbag2 bag' in capsys.readouterr().err
    assert main(['demo', '--bag', str(bags), '--model', str(tmp_path / 'missing.npz'),
                 '--domain-id', str(DOMAIN_ID), '--quiet']) == 1
    assert 'missing.npz' in capsys.readouterr().err


def test_default_model_is_the_shipped_bundle(setup):
    from gaze_object_detector.resources import default_bundle_path

    _, bags, recs = setup
    result = demo.run_demo(bags=bags / 'tiny0', rate=5.0, domain_id=DOMAIN_ID, progress=False)
    assert result.model == str(default_bundle_path())
    assert result.gaze_received == result.gaze_published == len(recs[0].gaze_t)
    assert result.metrics()['frames_evaluated'] > 0
    assert result.simulated and 'data: simulated recordings' in result.summary()


def test_scores_are_paired_by_order_and_checked_against_the_stamped_ones():
    keys = [(0, 10), (0, 20), (1, 5)]
    score, why = demo.pair_scores([0.1, 0.7, 0.4], keys, {(0, 20): 0.7, (1, 5): 0.4})
    assert why == 'ok' and score.tolist() == pytest.approx([0.1, 0.7, 0.4])
    # A lost message or a shifted pairing: no scores (AUC NaN), and why.
    score, why = demo.pair_scores([0.1, 0.7], keys, {})
    assert np.isnan(score).all() and len(score) == 3 and '2 object_score messages' in why
    score, why = demo.pair_scores([0.7, 0.1, 0.4], keys, {(0, 20): 0.7})
    assert np.isnan(score).all() and 'disagree' in why


def test_unpaired_scores_leave_the_auc_undefined_and_say_why(result):
    broken = dataclasses.replace(result, eval_score=np.full(len(result.eval_stamp), np.nan),
                                 score_pairing='3 object_score messages for 9 evaluations')
    m = broken.metrics()
    assert np.isnan(m['roc_auc']) and m['accuracy'] == result.metrics()['accuracy']
    assert '(scores: 3 object_score messages for 9 evaluations)' in broken.summary()


def test_frames_inside_protocol_phases_are_marked_per_bag():
    """The deployment-true figure leaves out exactly the frames inside a bag's phases."""
    infos = [{'meta': {'protocol': {'calibration': [10, 20], 'validation': [50, 60]}}},
             None, {'meta': {}}]
    recording = np.array([0, 0, 0, 0, 1, 2, 0])
    t = np.array([9, 10, 20, 21, 15, 15, 55])
    assert demo.in_protocol(recording, t, infos).tolist() == \
        [False, True, True, False, False, False, True]


def test_summary_leads_with_the_figures_outside_the_protocol_phases(result, setup):
    """Outside the phases: accuracy, majority, balanced accuracy, AUC, flips; recomputed."""
    _, _, recs = setup
    inside = np.zeros(len(result.gt_t), bool)
    for k, rec in enumerate(recs):
        sel = result.gt_recording == k
        for lo, hi in rec.meta['protocol'].values():
            inside[sel] |= (result.gt_t[sel] >= lo) & (result.gt_t[sel] <= hi)
    np.testing.assert_array_equal(result.gt_protocol, inside)
    assert inside.any() and not inside.all()
    frames = []   # (bag, time, truth, flag, score) of every evaluated frame outside
    for k, t, gt, phase in zip(result.gt_recording, result.gt_t, result.gt_detected, inside):
        mine = [i for i in range(len(result.eval_stamp))
                if result.eval_recording[i] == k and result.eval_stamp[i] <= t]
        if mine and not phase:
            frames.append((k, t, bool(gt), bool(result.eval_detected[mine[-1]]),
                           result.eval_score[mine[-1]]))
    d = result.metrics()['outside_protocol']
    gts, preds = np.array([f[2] for f in frames]), np.array([f[3] for f in frames])
    assert d['frames'] == len(frames) == result.metrics()['frames_outside_protocol']
    assert d['accuracy'] == pytest.approx(np.mean(gts == preds))
    assert d['majority'] == pytest.approx(max(gts.mean(), 1 - gts.mean()))
    assert d['balanced_accuracy'] == pytest.approx(balanced_accuracy_score(gts, preds))
    assert d['roc_auc'] == pytest.approx(roc_auc_score(gts, [f[4] for f in frames]))
    # Flips per minute within the stretch between the phases of each bag (one run each).
    flips, truth, minutes = 0, 0, 0.0
    for k in {f[0] for f in frames}:
        mine = [f for f in frames if f[0] == k]
        minutes += (mine[-1][1] - mine[0][1]) / 60e9
        flips += sum(a[3] != b[3] for a, b in zip(mine, mine[1:]))
        truth += sum(a[2] != b[2] for a, b in zip(mine, mine[1:]))
    assert d['flips_per_min'] == pytest.approx(flips / minutes)
    assert d['truth_flips_per_min'] == pytest.approx(truth / minutes)
    text = result.summary()
    first = text.index('outside the calibration/validation phases')
    whole = text.index('whole run')
    assert first < whole < text.index(f'accuracy {result.metrics()["accuracy"]:.3f}', whole)
    for figure in (f'accuracy {d["accuracy"]:.3f} (majority baseline {d["majority"]:.3f}',
                   f'balanced accuracy {d["balanced_accuracy"]:.3f}',
                   f'ROC AUC {d["roc_auc"]:.3f}', f'published {d["flips_per_min"]:.1f}, '
                   f'ground truth {d["truth_flips_per_min"]:.1f}'):
        assert text.index(figure, first) < text.index('whole run'), figure


def test_a_3d_bundle_on_a_bag_without_depth_answers_with_its_2d_sibling(tmp_path, capsys):
    """The shipped 3D bundle, gaze without depth: every evaluation is the 2D sibling's.

    Its scores are those of the shipped 2D bundle's own detector (with the node's operating
    point, the 3D bundle's flag filter durations) fed the same samples; the summary says so.
    """
    from gaze_object_detector.core.detector import OnlineDetector
    from gaze_object_detector.resources import bundle_for

    rec = simulate_recording('nodepth', 's9', seed=611, minutes=0.2)
    rec = dataclasses.replace(rec, gaze_xyz=rec.gaze_xyz * np.array([1.0, 1.0, np.nan]))
    bag.convert_recordings([rec], tmp_path / 'bags', progress=False)
    path3, path2 = bundle_for(1088, 1080, dims=3), bundle_for(1088, 1080, dims=2)
    result = demo.run_demo(bags=tmp_path / 'bags', model=path3, rate=5.0, eval_rate_hz=30.0,
                           domain_id=DOMAIN_ID, progress=False)
    assert result.model == str(path3) and result.evaluations_node > 50
    assert result.fallback['bundle in use'] == '2D fallback'
    assert result.fallback['windows answered by the 2D fallback'] == \
        str(result.evaluations_node)
    assert f'depth fallback: the 2D bundle {path2} answered {result.evaluations_node} of' in \
        result.summary()
    alone = OnlineDetector(load_bundle(path2), eval_rate_hz=30.0)
    flt = load_bundle(path3).flag_filter
    alone.set_operating(-1.0, flt['min_on_s'], flt['min_off_s'])
    expect = [d for d in (alone.push(t, *p).detection for t, p in zip(
        rec.gaze_t.tolist(), rec.gaze_xyz.tolist())) if d is not None]
    assert result.eval_stamp.tolist() == [d.stamp_ns for d in expect]
    np.testing.assert_allclose(result.eval_score, np.float32([d.score for d in expect]),
                               atol=1e-6)
    assert result.eval_detected.tolist() == [d.detected for d in expect]
    # the CLI option reaches the node: a 3D bundle as the fallback is one clear error
    assert main(['demo', '--bag', str(tmp_path / 'bags'), '--model', str(path3),
                 '--fallback-bundle', str(path3), '--domain-id', str(DOMAIN_ID),
                 '--quiet']) == 1
    assert 'must be 2D' in capsys.readouterr().err


@pytest.mark.parametrize('vision_msgs', [True, False], ids=['vision_msgs', 'without'])
def test_a_clean_run_prints_no_warning(setup, vision_msgs):
    """The main command on two bags: no ``WARN`` on stderr (QoS, a new bag's time).

    The demo sets the node's QoS with rclpy's standard overrides and resets the node's
    window between bags (``~/reset``), so the second bag's time starting over is no
    "gaze time went backwards" warning. Run as a user runs it, in a process of its own;
    without vision_msgs (a venv) as well, where the node publishes the legacy topics.
    """
    import subprocess
    import sys

    from gaze_object_detector.ros import conversions

    if vision_msgs and not conversions.VISION_MSGS:
        pytest.skip('vision_msgs is not importable here (scripts/build_test_interfaces.sh)')
    model, bags, recs = setup
    env = dict(os.environ)
    if not vision_msgs:   # the stand-in's folders off the paths
        for name in ('PYTHONPATH', 'LD_LIBRARY_PATH', 'AMENT_PREFIX_PATH'):
            env[name] = os.pathsep.join(p for p in env.get(name, '').split(os.pathsep)
                                        if p and 'vision_msgs' not in p)
    proc = subprocess.run(
        [sys.executable, '-m', 'gaze_object_detector.cli.main', 'demo', '--bag', str(bags),
         '--model', str(model), '--fallback-bundle', 'none', '--rate', '5',
         '--domain-id', str(DOMAIN_ID), '--quiet'],
        env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert 'WARN' not in proc.stderr and 'warning' not in proc.stderr.lower(), proc.stderr
    n = sum(len(r.gaze_t) for r in recs)
    assert f'delivered: {n} of {n} gaze samples' in proc.stdout
    assert proc.stderr.count('window reset on request') == len(recs) - 1
    assert ('vision_msgs is not installed' in proc.stderr) is not vision_msgs
