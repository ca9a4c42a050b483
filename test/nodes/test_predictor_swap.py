"""``inference.swap.PredictorSwap``: a predictor is built and probed off the control loop, swapped in between
solves, and any failure leaves exact iLQR in charge (no middleware: a fake MPC and builders)."""
import logging

import pytest

from quattro_ros.assembly.factory import make_mpc
from quattro_ros.control.predictor import NoModelError
from quattro_ros.inference.swap import PredictorSwap
from quattro_ros.systems import get_system


class Predictor:
    name = "fake"

    def __init__(self, fail_probe=False):
        self.calls, self.closed, self.fail_probe = [], False, fail_probe

    def predict(self, X, prompt):
        self.calls.append((X.shape, prompt.shape))
        if self.fail_probe:
            raise RuntimeError("probe failed")
        return None

    def close(self):
        self.closed = True


@pytest.fixture()
def swap():
    mpc, _ = make_mpc(get_system("cartpole"), "ilqr")
    built = []

    def build(config, settings):
        assert settings.solver == "ilqr_tf"
        if config["backend"] == "missing":
            raise NoModelError("no trained model for task x: train one")
        if config["backend"] == "broken":
            raise OSError("no such file")
        built.append(Predictor(fail_probe=config["backend"] == "bad_probe"))
        return built[-1]

    s = PredictorSwap(mpc, build, lambda config: config["backend"], logging.getLogger("test_swap"))
    s.built = built
    return s


def tf(backend):
    return {"solver": "ilqr_tf", "backend": backend}


def test_a_load_builds_and_probes_once_with_the_protocols_shapes(swap):
    predictor, solver, desc, error = swap.load(tf("good"))
    st, sys_ = swap.mpc.settings, swap.mpc.system
    assert (predictor, solver, desc, error) == (swap.built[0], "ilqr_tf", "good", "")
    assert predictor.calls == [((st.horizon + 1, sys_.n), (st.prompt_len, sys_.m * (1 + sys_.n)))]
    assert swap.load({"solver": "ilqr", "backend": "good"}) == (None, "ilqr", "good", "")


@pytest.mark.parametrize("backend,says", [("missing", "no trained model for task x: train one"),
                                          ("broken", "broken unavailable (OSError: no such file); running exact iLQR"),
                                          ("bad_probe", "bad_probe unavailable (RuntimeError: probe failed)")])
def test_a_failed_load_leaves_exact_ilqr_in_charge_and_says_why(swap, backend, says):
    swap.apply(swap.load(tf("good")), initial=True)
    old = swap.mpc.predictor
    assert swap.mpc.settings.solver == "ilqr_tf" and swap.status == "good" and swap.swaps == 0
    swap.apply(swap.load(tf(backend)))
    assert swap.mpc.predictor is None and swap.mpc.settings.solver == "ilqr" and old.closed
    assert swap.status == "exact iLQR (fallback)" and swap.error.startswith(says)
    assert swap.load_failures == 1 and swap.swaps == 1
    swap.apply(swap.load(tf("good")))                    # a later good load clears the error
    assert swap.mpc.settings.solver == "ilqr_tf" and swap.error == "" and swap.swaps == 2


def test_a_background_load_is_taken_between_solves_only(swap):
    assert swap.loader.take() is None
    swap.swap_if_ready()
    assert swap.mpc.predictor is None and swap.swaps == 0
    swap.loader.request(tf("good"), "good").join()
    assert swap.mpc.predictor is None                    # not until the control loop takes it
    swap.swap_if_ready()
    assert swap.mpc.predictor is swap.built[0] and swap.swaps == 1
    swap.swap_if_ready()
    assert swap.swaps == 1
