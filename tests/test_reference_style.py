"""Controllers written for the reference harness, get_control_output(x, t) (state first), are adapted."""

from __future__ import annotations

import numpy as np
import pytest

import scoring
from controllers.registry import ControllerSpecError
from scoring.runner import rows_to_csv
from simulator.controller import ReferenceStyleController, as_controller
from tests.cli import assert_one_line_error, cli
from tests.small_stage import small_stage_file

REFERENCE_STYLE = '''
import numpy as np

class Ref:
    """The reference's protocol: get_control_output(x, t), init() and reset()."""
    def __init__(self):
        self.log = []
    def init(self):
        self.log.append("init")
    def reset(self):
        self.log = ["reset"]
    def get_control_output(self, x, t):
        x = np.asarray(x)            # a scalar t in the state's place would fail here
        return np.array([-0.4 * x[2] + 0.3 * np.sin(t), 0.0])

class Ours:
    def get_control(self, t, x):
        return np.array([-0.4 * x[2] + 0.3 * np.sin(t), 0.0])

class Neither:
    def control(self, x):
        return x[:2]

REF = Ref()
OURS = Ours()
NEITHER = Neither()
'''


def test_argument_order_init_and_reset(tmp_path):
    ns: dict = {}
    exec(REFERENCE_STYLE, ns)  # noqa: S102 - the fixture source above
    ref = as_controller(ns["Ref"]())
    assert isinstance(ref, ReferenceStyleController)
    ref.reset()
    assert ref.inner.log == ["reset", "init"]
    x = np.array([0.1, 0.2, 0.3, 0.4])
    np.testing.assert_array_equal(ref.get_control(0.5, x), ns["Ours"]().get_control(0.5, x))

    class Both(ns["Ours"], ns["Ref"]):
        pass

    with pytest.raises(TypeError, match="both"):
        as_controller(Both())


def test_reference_style_file_scores_like_the_same_controller_in_our_protocol(tmp_path):
    path = tmp_path / "ctrl.py"
    path.write_text(REFERENCE_STYLE)
    stage = str(small_stage_file(tmp_path, reps=2, profiles=2))
    ref = scoring.evaluate(f"{path}:REF", "pendubot", stage=stage, jobs=1, progress=False)
    ours = scoring.evaluate(f"{path}:OURS", "pendubot", stage=stage, jobs=1, progress=False)
    assert rows_to_csv(ref.rows) == rows_to_csv(ours.rows)
    assert ref.performance == ours.performance
    obj = scoring.evaluate(ns_obj(), "pendubot", stage=stage, jobs=1, progress=False)
    assert rows_to_csv(obj.rows) == rows_to_csv(ours.rows)
    proc = cli("--controller", f"{path}:NEITHER", "--robot", "pendubot", "--criteria", "performance",
               "--out", str(tmp_path / "o"))
    assert_one_line_error(proc, "neither", "get_control_output(x, t)")
    with pytest.raises(ControllerSpecError, match="neither"):
        scoring.evaluate(object(), "pendubot", progress=False)


def ns_obj():
    ns: dict = {}
    exec(REFERENCE_STYLE, ns)  # noqa: S102
    return ns["Ref"]()
