"""Auxiliary maps and cost volumes: an input may provide them, a method declares them as needs."""
import numpy as np
import pytest

from confbench.errors import ConfbenchError
from confbench.frame import Inputs
from confbench.inputs.base import InputMaps
from confbench.methods.base import register_method


def test_inputs_available_lists_aux_and_cost_volume():
    d = np.ones((4, 5), np.float32)
    inp = Inputs(disparity=d, cost_volume=np.zeros((3, 4, 5), np.float32), aux={"peak": d})
    assert {"disparity", "cost_volume", "aux:peak"} <= inp.available()
    assert "aux:entropy" not in inp.available() and "right_cost_volume" not in inp.available()


def test_input_maps_validate_shapes():
    d = np.ones((4, 5))
    m = InputMaps(disparity=d, cost_volume=np.zeros((3, 4, 5)), aux={"peak": np.ones((4, 5))})
    assert m.cost_volume.dtype == np.float32 and m.aux["peak"].dtype == np.float32
    with pytest.raises(ValueError, match=r"cost_volume must be \(D, 4, 5\)"):
        InputMaps(disparity=d, cost_volume=np.zeros((4, 5)))
    with pytest.raises(ValueError, match="auxiliary map 'peak'"):
        InputMaps(disparity=d, aux={"peak": np.ones((5, 4))})


def test_register_method_accepts_aux_needs_only_with_a_name():
    register_method("_test-aux-need", needs={"disparity", "aux:peak"})(lambda inputs: inputs.aux["peak"])
    with pytest.raises(ConfbenchError, match="unknown needs"):
        register_method("_test-aux-bad", needs={"aux:"})(lambda inputs: inputs.disparity)
