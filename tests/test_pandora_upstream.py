"""Pandora 1.9's C++ confidence kernels read freed memory; confbench's guard rows keep it harmless.

``min_max_cost`` (pandora/cost_volume_confidence/cpp/src/cost_volume_confidence_tools.cpp)
returns ``unchecked`` views of two arrays local to it, freed when it returns; the kernels then
read the per-pixel minimum of the first pixels from a block the allocator has reused
(docs/cost_measures.md). Each test runs in a child process: the unguarded call can die of SIGSEGV.

* :func:`test_upstream_reads_freed_memory` documents the upstream behaviour on Pandora's own
  pipeline (its census cost volume and disparity grids, nothing of confbench): pixels whose costs
  are all NaN get a finite risk instead of Pandora's NaN, or the process dies. It fails once a
  Pandora release no longer does that -- then the guard rows can go.
* :func:`test_measures_repeat_identically` is the confbench side: the three measures, 20 times
  on one volume that crashes unguarded, give identical output equal to a NumPy definition.
"""
import signal
import subprocess
import sys
import textwrap


from conftest import need_module

need_module("pandora", "the Pandora upstream reproduction")

UPSTREAM = textwrap.dedent('''
    import sys
    from pathlib import Path
    import cv2, numpy as np
    from pandora import matching_cost
    from pandora.img_tools import create_dataset_from_inputs
    from pandora.cost_volume_confidence.risk import Risk
    tmp, D, H, W = Path(sys.argv[1]), 6, 12, 24
    R = np.random.default_rng(1).integers(0, 256, (H, W + D)).astype(np.uint8)
    cv2.imwrite(str(tmp / "l.png"), R[:, :W].copy())
    cv2.imwrite(str(tmp / "r.png"), np.ascontiguousarray(R[:, 3:3 + W]))
    il = create_dataset_from_inputs({"img": str(tmp / "l.png"), "disp": [-(D - 1), 0], "nodata": -9999})
    ir = create_dataset_from_inputs({"img": str(tmp / "r.png"), "disp": None, "nodata": -9999})
    mc = matching_cost.AbstractMatchingCost(matching_cost_method="census", window_size=5, subpix=1, band=None)
    grids = (il["disparity"].sel(band_disp="min").data, il["disparity"].sel(band_disp="max").data)
    cv = mc.compute_cost_volume(il, ir, mc.allocate_cost_volume(il, grids, None))
    all_nan = np.isnan(cv["cost_volume"].data).all(axis=2)
    _, out = Risk(confidence_method="risk").confidence_prediction(None, il, ir, cv)
    risk = out["confidence_measure"].sel(indicator="confidence_from_risk_max").values
    print("ALL_NAN", int(all_nan.sum()), "FINITE_RISK_THERE", int((all_nan & np.isfinite(risk)).sum()))
''')

REPEAT = textwrap.dedent('''
    import numpy as np
    from confbench import allocator
    allocator.apply("reuse")  # the run's default policy (freed blocks stay on the heap)
    from confbench.methods.pandora_measures import pandora_ambiguity, pandora_risk
    D, H, W = 32, 60, 80  # crashes Pandora 1.9.0 in compute_risk without the guard rows
    cv = np.random.default_rng(0).random((D, H, W), dtype=np.float32) + 1
    for d in range(D):
        cv[d, :, :d] = np.inf
    # NumPy definition in float32 like Pandora's kernels (costs normalised by the volume's
    # min / max, eta in [0, 0.7) step 0.01)
    n = np.moveaxis(cv, 0, -1)
    lo, hi = n[np.isfinite(n)].min(), n[np.isfinite(n)].max()
    n = np.where(np.isfinite(n), (n - lo) / (hi - lo), np.float32(np.inf)).astype(np.float32)
    ext, idx = n.min(axis=2), np.arange(D)
    count, spread = 0, 0
    for eta in np.arange(0.0, 0.7, 0.01).astype(np.float32):
        ok = n <= (ext + eta)[..., None]
        count = count + ok.sum(2)
        spread = spread + np.where(ok, idx, -1).max(2) - np.where(ok, idx, D).min(2)
    want_risk_max = -(spread / 70).astype(np.float32)
    want_amb = (1 - count).astype(np.float32)
    runs = {"pandora-ambiguity": [], "pandora-ambiguity-raw": [], "pandora-risk-max": [], "pandora-risk-min": []}
    for _ in range(20):
        runs["pandora-ambiguity"].append(pandora_ambiguity(cv))
        runs["pandora-ambiguity-raw"].append(pandora_ambiguity(cv, normalization=False))
        runs["pandora-risk-max"].append(pandora_risk(cv, "max"))
        runs["pandora-risk-min"].append(pandora_risk(cv, "min"))
    for name, outs in runs.items():
        assert all(np.array_equal(outs[0], o, equal_nan=True) for o in outs), f"{name} differs between runs"
    np.testing.assert_allclose(runs["pandora-risk-max"][0], want_risk_max, rtol=0, atol=1e-5)
    np.testing.assert_array_equal(runs["pandora-ambiguity-raw"][0], want_amb)
    print("OK")
''')


def _child(script, *args, timeout=120):
    return subprocess.run([sys.executable, "-X", "faulthandler", "-c", script, *map(str, args)],
                          capture_output=True, text=True, timeout=timeout)


def _tail(p):
    return (p.stdout + p.stderr)[-2000:]


def test_upstream_reads_freed_memory(tmp_path):
    from importlib.metadata import version

    p = _child(UPSTREAM, tmp_path)
    if p.returncode == -signal.SIGSEGV:
        return  # the other face of the same bug
    assert p.returncode == 0, f"the reproduction failed otherwise (rc {p.returncode}):\n{_tail(p)}"
    words = p.stdout.split()
    all_nan, finite = int(words[words.index("ALL_NAN") + 1]), int(words[words.index("FINITE_RISK_THERE") + 1])
    assert all_nan > 0, f"the reproduction has no all-NaN pixel: {p.stdout}"
    assert finite > 0, (f"Pandora {version('pandora')} gave NaN risk at all {all_nan} all-NaN pixels: either it no "
                        "longer reads freed memory (see min_max_cost in cost_volume_confidence/cpp/src/"
                        "cost_volume_confidence_tools.cpp; then drop the guard rows of confbench/methods/"
                        "pandora_measures.py, this test and the note in docs/cost_measures.md) or this host's "
                        "allocator left the freed block intact (then make the reproduction reuse it)")


def test_measures_repeat_identically():
    p = _child(REPEAT)
    assert p.returncode == 0 and "OK" in p.stdout, f"rc {p.returncode}:\n{_tail(p)}"
