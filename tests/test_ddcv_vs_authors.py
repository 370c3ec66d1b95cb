"""ddcv-ref against the DDCV authors' own code (CwLiuzzZ/Un-ViTAStereo), via golden outputs.

tests/golden/ddcv_authors/golden.npz holds a small generated input (SGBM left/right disparities of a
bundled procedural scene, a smooth relative depth) and what the authors' functions returned on it:
``LoRa_Window_Vote_test`` (the vote score), their gradient threshold, ``tensor_warp`` and the LR
quantile mask. PROVENANCE.md names the commit, the calls and the versions;
benchmarks/reference_checks/make_ddcv_golden.py regenerates them (needs torch and a copy of
their code; neither is needed here, nor committed).
"""
from pathlib import Path

import numpy as np
import pytest

from confbench.methods.ddcv.reference import warp_right_to_left
from confbench.methods.ddcv.refvariant import ddcv_ref_confidence, lr_unconfident

GOLD = Path(__file__).resolve().parent / "golden" / "ddcv_authors"


@pytest.fixture(scope="module")
def g():
    return np.load(GOLD / "golden.npz")


def test_provenance():
    text = (GOLD / "PROVENANCE.md").read_text()
    assert "github.com/CwLiuzzZ/Un-ViTAStereo, commit " in text and "LoRa_Window_Vote_test" in text
    assert "torch 2." in text and "numpy 2." in text


def test_ref_matches_authors_vote_function(g):
    dl, prior, score = g["dl"], g["prior"], g["score"]
    valid = dl > 0
    assert valid.mean() > 0.5 and np.isfinite(score[valid]).all()
    conf, gamma = ddcv_ref_confidence(dl, prior, lr_check=False, return_gamma=True)
    assert gamma == pytest.approx(float(g["thr"]), rel=1e-6)
    theirs = 1 - score[valid]
    assert np.unique(theirs).size > 1000  # a rich map: the equality below is not a constant's
    diff = np.abs(conf[valid] - theirs)
    assert diff.max() < 1e-6, diff.max()   # float32 rounding of the authors' torch arithmetic


def test_lr_step_matches_authors_warp(g):
    dl, dr = g["dl"], g["dr"]
    werr = np.abs(warp_right_to_left(dl, dr) - g["warped"]).max()
    assert werr < 1e-3, werr               # torch's float32 grid coordinates
    mine = lr_unconfident(g["lr_dense"], dr, 0.85)
    assert mine.mean() == pytest.approx(0.15, abs=0.01)
    assert np.mean(mine != g["lr_mask"]) < 1e-3
