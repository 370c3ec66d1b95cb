"""Ambiguous prediction files are a typed refusal (issue #22), never a skip.

Before, the run level recognised the ambiguity by the text of the message (" files match frame "):
a reworded message would have turned the refusal into a silent skip under ``--skip-missing``.
Now :class:`confbench.errors.AmbiguousInputError` is raised by the layout and caught by type.
"""
import cv2
import numpy as np
import pytest

from confbench.cli import main
from confbench.errors import AmbiguousInputError, InputError
from confbench.frame import Frame
from confbench.inputs import predictions
from confbench.io.pfm import read_pfm, write_pfm

from synth import make_folder_dataset


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    return make_folder_dataset(tmp_path_factory.mktemp("ambig"), n=3)


def _preds(ds, folder):
    """Good float predictions for f000..f002, f001 twice (.npy and .pfm: two raw maps, a real
    ambiguity; a colour-mapped PNG beside a raw map is passed over, tests/test_first_contact.py)."""
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(3):
        g = read_pfm(ds / "gt" / f"f{i:03d}.pfm")
        d = np.where(np.isfinite(g), g, 5.0).astype(np.float32) + 0.25
        if i == 1:
            np.save(folder / "f001.npy", d)
            write_pfm(folder / "f001.pfm", d)
        else:
            write_pfm(folder / f"f{i:03d}.pfm", d)
    return folder


def test_layout_raises_the_typed_error_with_the_candidates(tmp_path):
    np.save(tmp_path / "000000_10.npy", np.ones((2, 3), np.float32))
    cv2.imwrite(str(tmp_path / "000000_10.png"), np.ones((2, 3), np.uint16))
    with pytest.raises(AmbiguousInputError) as ei:
        predictions.FileLayout(tmp_path).find(Frame("t", "000000_10", None, None))
    assert isinstance(ei.value, InputError)  # still an input error for every existing handler
    assert sorted(p.name for p in ei.value.candidates) == ["000000_10.npy", "000000_10.png"]
    # a missing file is NOT the typed ambiguity
    with pytest.raises(InputError) as miss:
        predictions.FileLayout(tmp_path).find(Frame("t", "000001_10", None, None))
    assert not isinstance(miss.value, AmbiguousInputError)


@pytest.mark.parametrize("reword", [False, True])
def test_ambiguity_is_refused_under_skip_missing_whatever_its_wording(ds, tmp_path, capsys, monkeypatch, reword):
    preds = _preds(ds, tmp_path / "p")
    if reword:
        orig = predictions.FileLayout.find

        def find(self, frame):
            try:
                return orig(self, frame)
            except AmbiguousInputError as exc:  # same type, other words
                raise AmbiguousInputError("cannot choose between several candidates", exc.candidates) from None

        monkeypatch.setattr(predictions.FileLayout, "find", find)
    out = tmp_path / "out"
    rc = main(["run", "--dataset", "folder", "--root", str(ds), "--pred", f"net={preds}", "--inputs", "none",
               "--methods", "da", "--reldepth", "none", "--no-plots", "--quiet", "--skip-missing", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 1, err
    needle = "several candidates" if reword else "2 disparity files match frame f001"
    assert needle in err and len(err.strip().splitlines()) == 1, err
    assert not (out / "summary.csv").exists()  # refused, not evaluated with f001 skipped
