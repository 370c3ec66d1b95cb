"""One naming rule for every per-frame file (issue #33): predictions, precomputed confidences,
SEDNet's maps and relative-depth priors are found by FileLayout, with the same placeholders
({id}, alias {frame_id}, {scene}, {res}, {dataset}) and the same refusal of ambiguous matches."""
import numpy as np
import pytest

from confbench.errors import AmbiguousInputError, ConfigError, MissingInputError
from confbench.frame import Frame
from confbench.io.layout import FileLayout
from confbench.reldepth import make_reldepth


def _frame(tmp_path):
    return Frame(dataset="kitti2015", frame_id="000001_10", left_path=None, right_path=None)


@pytest.mark.parametrize("pattern", ["{id}_x.npy", "{frame_id}_x.npy", "{dataset}/{id}_x", "{dataset}/{frame_id}_x.npy"])
def test_the_same_placeholders_for_predictions_and_priors(tmp_path, pattern):
    fr = _frame(tmp_path)
    (tmp_path / "kitti2015").mkdir()
    target = tmp_path / ("kitti2015/000001_10_x.npy" if "{dataset}" in pattern else "000001_10_x.npy")
    np.save(target, np.ones((4, 5), np.float32))
    assert FileLayout(tmp_path, pattern=pattern).find(fr) == target
    assert make_reldepth({"type": "files", "root": tmp_path, "pattern": pattern}).find(fr) == target


def test_the_same_refusal_of_ambiguous_files(tmp_path):
    fr = _frame(tmp_path)
    np.save(tmp_path / "000001_10.npy", np.ones((4, 5), np.float32))
    (tmp_path / "kitti2015").mkdir()
    np.save(tmp_path / "kitti2015" / "000001_10.npy", np.ones((4, 5), np.float32))
    with pytest.raises(AmbiguousInputError, match="2 disparity files match"):
        FileLayout(tmp_path).find(fr)
    with pytest.raises(AmbiguousInputError, match="2 relative depth files match"):
        make_reldepth({"type": "files", "root": tmp_path}).find(fr)


def test_a_missing_prior_file_is_a_missing_input_and_a_bad_placeholder_a_config_error(tmp_path):
    fr = _frame(tmp_path)
    with pytest.raises(MissingInputError, match="no relative depth file for frame 000001_10"):
        make_reldepth({"type": "files", "root": tmp_path}).find(fr)
    with pytest.raises(ConfigError, match="unknown placeholder"):
        FileLayout(tmp_path, pattern="{frame}.npy").find(fr)
