"""``wheelintent export``: writes a verified bundle with the policy and evaluation asked for; clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("onnx")

from wheelintent.cli import main  # noqa: E402
from wheelintent.runtime.bundle import load_bundle  # noqa: E402
from wheelintent.runtime.trust import Trust  # noqa: E402

#: bundles this module writes itself are unsigned: load them under the development flag
DEV = Trust(allow_unsigned=True)


def test_export_handmade_with_policy_and_evaluation(tmp_path: Path) -> None:
    ev = tmp_path / "eval.json"
    ev.write_text(
        json.dumps({"rotation_intent_accuracy": 0.93, "fired_per_minute_stationary": 0.0})
    )
    data = tmp_path / "data"
    data.mkdir()
    (data / "dataset.json").write_text("{}")
    out = tmp_path / "bundle"
    assert (
        main(
            [
                "export",
                "--handmade",
                "--out",
                str(out),
                "--evaluation",
                str(ev),
                "--confirm",
                "3",
                "--on-low-confidence",
                "stop",
                "--data",
                str(data),
            ]
        )
        == 0
    )
    meta = load_bundle(out, trust=DEV).meta
    assert meta["policy"]["confirm_windows"] == 3 and meta["policy"]["on_low_confidence"] == "stop"
    assert meta["provenance"]["evaluation"]["rotation_intent_accuracy"] == 0.93
    assert meta["provenance"]["training_data"][0]["name"] == "data"
    assert len(meta["provenance"]["training_data"][0]["sha256"]) == 64
    assert "wheelintent export" in meta["provenance"]["command"]
    # exporting again over the same bundle replaces it
    assert main(["export", "--handmade", "--out", str(out)]) == 0
    assert load_bundle(out, trust=DEV).meta["policy"]["confirm_windows"] == 2


def test_export_errors(tmp_path: Path, capsys) -> None:
    assert main(["export", "--state", str(tmp_path / "nope"), "--out", str(tmp_path / "b")]) == 1
    assert "no state.json" in capsys.readouterr().err
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "notes.txt").write_text("mine")
    assert main(["export", "--handmade", "--out", str(busy)]) == 1
    assert "refusing to overwrite" in capsys.readouterr().err
    assert (busy / "notes.txt").is_file()


def test_evaluation_with_nan_is_recorded_as_null(tmp_path: Path) -> None:
    from wheelintent.export.bundle_writer import write_head_bundle
    from wheelintent.export.handmade import handmade_head_state

    out = write_head_bundle(
        handmade_head_state(crop_size=24),
        tmp_path / "b",
        provenance={},
        evaluation={"fired_per_minute": float("nan"), "acc": np.float32(0.5)},
    )
    ev = load_bundle(out, trust=DEV).meta["provenance"]["evaluation"]
    assert ev == {"fired_per_minute": None, "acc": 0.5}


@pytest.mark.parametrize(
    "opt,value,say",
    [
        ("--min-confidence", "nan", "finite"),
        ("--frame-timeout", "inf", "finite"),
        ("--confirm", "-1", "less than"),
        ("--neutral-seconds", "-1", "less than"),
    ],
)
def test_export_refuses_bad_numbers_with_a_clear_error(
    tmp_path: Path, capsys, opt: str, value: str, say: str
) -> None:
    assert main(["export", "--handmade", "--out", str(tmp_path / "b"), opt, value]) == 1
    err = capsys.readouterr().err
    assert say in err and "Traceback" not in err and not (tmp_path / "b").exists()
