"""Synthetic labelled scenes: rendered 3-D heads and hands moving as labelled (docs/SYNTH.md)."""

from wheelintent.synth.generate import generate_dataset
from wheelintent.synth.hand_render import render_hand
from wheelintent.synth.head_render import Expression, Truth, render_head
from wheelintent.synth.scene import SceneConfig
from wheelintent.synth.subjects import Subject, make_subject

__all__ = [
    "Expression",
    "SceneConfig",
    "Subject",
    "Truth",
    "generate_dataset",
    "make_subject",
    "render_hand",
    "render_head",
]
