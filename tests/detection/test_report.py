import math

import pytest

from sanet.data.format import RecordingSet
from sanet.detection.report import format_table, median_ms, pick_episodes, short_name


def test_pick_episodes_follows_the_checkpoints_split(synthetic_dataset, tmp_path):
    eps = RecordingSet(synthetic_dataset).episodes()
    held = [str(eps[1].path.resolve()), str(eps[4].path.resolve())]
    extra = {"data": [str(tmp_path), str(synthetic_dataset)], "heldout_paths": held}
    assert [e.name for e in pick_episodes(eps, extra, synthetic_dataset)] == [
        eps[1].name,
        eps[4].name,
    ]
    assert len(pick_episodes(eps, extra, synthetic_dataset, "all")) == len(eps)
    other = {"data": str(tmp_path), "heldout_paths": held}
    assert len(pick_episodes(eps, other, synthetic_dataset)) == len(eps)  # not trained on it
    # an older checkpoint without paths: held-out names within its one data set
    legacy = {"data": str(synthetic_dataset), "heldout_episodes": [eps[2].name]}
    assert [e.name for e in pick_episodes(eps, legacy, synthetic_dataset)] == [eps[2].name]
    with pytest.raises(ValueError, match="held-out episodes"):
        pick_episodes(
            eps, {"data": str(tmp_path), "heldout_paths": []}, synthetic_dataset, "heldout"
        )


class Counting:
    def __init__(self):
        self.calls, self.backgrounds = 0, []

    def reset(self, background=None):
        self.backgrounds.append(background is not None)

    def detect(self, rgb, depth):
        self.calls += 1
        return []


def test_median_ms_times_frames_after_a_reset_with_the_background(synthetic_dataset):
    eps = RecordingSet(synthetic_dataset).episodes()[:2]
    det = Counting()
    ms = median_ms(det, eps, n=6)
    assert ms >= 0 and det.backgrounds == [True, True]
    assert det.calls == 2 * (3 + 1)  # 3 timed frames per episode and one warm-up each
    assert math.isnan(median_ms(Counting(), [], n=4))


def test_format_table_has_a_column_pair_per_scenario_and_dashes_for_missing():
    cn = {"detector": "runs/x/cn", "ap50": 0.99, "ap50_under30": 0.98, "ap50_30to60": 1.0}
    cn.update(ap50_over60=1.0, recall=0.97, precision=float("nan"), ms_eager=20.0)
    cn.update(fp_per_frame_human=0.01, fp_distractor_per_frame_human=0.0)
    rows = [cn, {"detector": "mog2", "ap50": 0.9, "fp_per_frame_boxes": 0.1}]
    lines = format_table(rows).splitlines()
    assert "FP/frame boxes (all) | FP/frame on boxes | FP/frame human (all)" in lines[0]
    cells = lines[2].split(" | ")
    assert cells[0] == "| cn" and cells[1] == "0.990" and cells[6] == "-" and cells[-1] == "- |"
    assert lines[3].startswith("| mog2 | 0.900 | - |")
    assert short_name("mog2+runs/x/cn") == "mog2+cn" and short_name("gt") == "gt"
