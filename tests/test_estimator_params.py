"""get_params (sklearn style) comes from the constructor's signature, keyword-only parameters included."""

from __future__ import annotations

import inspect

from wheelintent.training.head_recogniser import HeadRecogniser
from wheelintent.training.methods import constructor_params
from wheelintent.training.pose_net import PoseNet


class _Est:
    def __init__(self, a: int = 1, *, b: str = "x") -> None:
        self.a = a
        self.b = b


def test_keyword_only_parameters_are_reported():
    assert constructor_params(_Est(2, b="y")) == {"a": 2, "b": "y"}


def test_estimators_report_every_constructor_parameter():
    for cls in (HeadRecogniser, PoseNet):
        est = cls()
        assert set(est.get_params()) == set(inspect.signature(cls).parameters)
