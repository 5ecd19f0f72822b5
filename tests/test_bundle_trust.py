"""Issue 11 item 3: signed bundles, the pinned shipped bundle, the development override, the self-test."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

onnx = pytest.importorskip("onnx")

from wheelintent.export.bundle_writer import write_head_bundle  # noqa: E402
from wheelintent.export.handmade import handmade_head_state  # noqa: E402
from wheelintent.runtime.bundle import BundleError, load_bundle  # noqa: E402
from wheelintent.runtime.recogniser import OnnxRecogniser  # noqa: E402
from wheelintent.runtime.trust import (  # noqa: E402
    PINNED_BUNDLE_SHA256,
    UNSIGNED_WARNING,
    Trust,
    TrustError,
    keygen,
    sign_bundle,
)

DEFAULT = Path(__file__).resolve().parents[1] / "models" / "head-skin"  # the skin / pose-CNN bundle
DEV = Trust(allow_unsigned=True)


@pytest.fixture(scope="module")
def keys(tmp_path_factory) -> tuple[Path, Path]:
    return keygen(tmp_path_factory.mktemp("keys"))


@pytest.fixture(scope="module")
def unsigned(tmp_path_factory) -> Path:
    return write_head_bundle(
        handmade_head_state(crop_size=24),
        tmp_path_factory.mktemp("b") / "b",
        provenance={},
        policy={"neutral_seconds": 0.0},
    )


@pytest.fixture
def bundle(unsigned: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(unsigned, tmp_path / "b"))


def test_keygen_writes_a_private_key_only_its_owner_reads(keys) -> None:
    priv, pub = keys
    assert priv.stat().st_mode & 0o777 == 0o600 and b"PRIVATE KEY" in priv.read_bytes()
    assert b"PUBLIC KEY" in pub.read_bytes()
    with pytest.raises(TrustError, match="refusing to overwrite"):
        keygen(priv.parent)


def test_unsigned_bundle_is_refused_by_default(bundle: Path) -> None:
    with pytest.raises(BundleError) as info:
        load_bundle(bundle)
    assert info.value.file.endswith("bundle.sig") and "unsigned" in info.value.problem


def test_signed_bundle_loads_with_its_key_only(bundle: Path, keys, tmp_path: Path) -> None:
    priv, pub = keys
    sign_bundle(bundle, priv)
    b = load_bundle(bundle, trust=Trust.from_files([pub]))
    assert b.trust.how == "signed" and b.warning is None
    with pytest.raises(BundleError, match="trusts no key"):
        load_bundle(bundle)  # signed, but the chair was given no key
    _, other = keygen(tmp_path / "other")
    with pytest.raises(BundleError, match="does not verify"):
        load_bundle(bundle, trust=Trust.from_files([other]))
    # a trust configuration file names the keys
    cfg = tmp_path / "trust.json"
    cfg.write_text(json.dumps({"trusted_keys": [str(pub)]}))
    assert load_bundle(bundle, trust=Trust.from_files(config=cfg)).trust.how == "signed"


def test_any_change_to_bundle_json_after_signing_is_refused(bundle: Path, keys) -> None:
    priv, pub = keys
    sign_bundle(bundle, priv)
    text = (bundle / "bundle.json").read_text()
    (bundle / "bundle.json").write_text(
        text.replace('"confirm_windows": 2', '"confirm_windows": 1')
    )
    with pytest.raises(BundleError, match="does not verify"):
        load_bundle(bundle, trust=Trust.from_files([pub]))
    (bundle / "bundle.json").write_text(text + " ")  # one byte of whitespace
    with pytest.raises(BundleError, match="does not verify"):
        load_bundle(bundle, trust=Trust.from_files([pub]))


def test_the_exporter_signs_with_a_key_file(tmp_path: Path, keys) -> None:
    priv, pub = keys
    b = write_head_bundle(
        handmade_head_state(crop_size=24), tmp_path / "b", provenance={}, sign_key=priv
    )
    assert load_bundle(b, trust=Trust.from_files([pub])).trust.how == "signed"


def test_shipped_default_bundle_is_trusted_by_its_pinned_hash() -> None:
    assert (
        hashlib.sha256((DEFAULT / "bundle.json").read_bytes()).hexdigest()
        == PINNED_BUNDLE_SHA256["head-skin"]
    )
    b = load_bundle(DEFAULT)
    assert b.trust.how == "pinned"
    OnnxRecogniser(b)


def test_a_changed_default_bundle_is_no_longer_pinned(tmp_path: Path) -> None:
    b = Path(shutil.copytree(DEFAULT, tmp_path / "b"))
    text = (b / "bundle.json").read_text()
    (b / "bundle.json").write_text(text.replace('"confirm_windows": 3', '"confirm_windows": 1'))
    with pytest.raises(BundleError, match="unsigned"):
        load_bundle(b)


def _still_folder(tmp_path: Path) -> Path:
    folder = tmp_path / "frames"
    folder.mkdir()
    img = np.full((240, 320, 3), (70, 80, 60), np.uint8)
    cv2.ellipse(img, (160, 110), (40, 55), 0, 0, 360, (110, 140, 195), -1)
    for i in range(15):
        cv2.imwrite(str(folder / f"{i:03d}.png"), img)
    return folder


def test_cli_refuses_unsigned_and_warns_in_every_record_under_the_development_flag(
    bundle: Path, tmp_path: Path, capsys
) -> None:
    from wheelintent.cli import main

    folder = _still_folder(tmp_path)
    assert main(["run", "--bundle", str(bundle), "--source", str(folder)]) == 1
    err = capsys.readouterr().err
    assert "bundle refused" in err and "bundle.sig" in err and "--allow-unsigned" in err
    assert (
        main(
            [
                "run",
                "--bundle",
                str(bundle),
                "--source",
                str(folder),
                "--allow-unsigned",
                "--summary",
            ]
        )
        == 0
    )
    out = capsys.readouterr()
    recs = [json.loads(x) for x in out.out.splitlines()]
    assert len(recs) == 15 and all(r["warning"] == UNSIGNED_WARNING for r in recs)
    assert "WARNING" in out.err and UNSIGNED_WARNING in out.err


def test_cli_sign_and_keygen_then_run_with_the_trusted_key(
    bundle: Path, tmp_path: Path, capsys
) -> None:
    from wheelintent.cli import main

    assert main(["keygen", "--out", str(tmp_path / "k")]) == 0
    priv, pub = tmp_path / "k" / "bundle-signing.key.pem", tmp_path / "k" / "bundle-signing.pub.pem"
    assert main(["sign", "--bundle", str(bundle), "--key", str(priv)]) == 0
    assert (bundle / "bundle.sig").is_file()
    capsys.readouterr()
    assert (
        main(
            [
                "run",
                "--bundle",
                str(bundle),
                "--source",
                str(_still_folder(tmp_path)),
                "--trusted-key",
                str(pub),
            ]
        )
        == 0
    )
    recs = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert len(recs) == 15 and not any("warning" in r for r in recs)
    assert (
        main(
            [
                "run",
                "--bundle",
                str(bundle),
                "--source",
                str(tmp_path),
                "--trusted-key",
                str(tmp_path / "missing.pem"),
            ]
        )
        == 1
    )
    assert "missing.pem" in capsys.readouterr().err


# ---------------------------------------------------------------- the behavioural self-test
def _tamper(src: Path, tmp_path: Path, edit) -> Path:
    b = Path(shutil.copytree(src, tmp_path / "t"))
    (b / "bundle.sig").unlink(missing_ok=True)
    meta = json.loads((b / "bundle.json").read_text())
    edit(b, meta)
    (b / "bundle.json").write_text(json.dumps(meta))
    return b


def _selftest_refuses(b: Path) -> str:
    with pytest.raises(BundleError) as info:
        OnnxRecogniser(load_bundle(b, trust=DEV))
    assert "self-test" in info.value.problem
    return info.value.problem


def _negated_pose_net(b: Path, meta: dict) -> None:
    """A pose graph with the same inputs and outputs that reports the opposite angles (a swapped graph)."""
    path = b / "pose_net.onnx"
    m = onnx.load(str(path))
    out = m.graph.output[0].name
    for node in m.graph.node:
        node.output[:] = [f"{o}_raw" if o == out else o for o in node.output]
    m.graph.node.append(onnx.helper.make_node("Neg", [f"{out}_raw"], [out]))
    data = m.SerializeToString()
    path.write_bytes(data)
    g = next(g for g in meta["graphs"] if g["name"] == "pose_net")
    g["sha256"] = hashlib.sha256(data).hexdigest()  # "its sha256 in bundle.json is updated"


@pytest.mark.skipif(not (DEFAULT / "bundle.json").is_file(), reason="models/head-skin is not built")
@pytest.mark.parametrize(
    "name", ["swapped_graph", "tiny_tau", "swapped_commands", "swapped_nod_commands"]
)
def test_self_test_refuses_a_bundle_that_misbehaves(tmp_path: Path, name: str) -> None:
    def edit(b: Path, meta: dict) -> None:
        rules, cmds = meta["decision"]["rules"], meta["decision"]["commands"]
        if name == "swapped_graph":
            _negated_pose_net(b, meta)
        elif (
            name == "tiny_tau"
        ):  # tau 0 is refused by its range; the smallest tau the range allows, no floor
            rules["rotation"].update(tau=1e-6, tau_floor=0.0)
        elif name == "swapped_commands":
            for c, d in (
                ("centre_to_right", "left"),
                ("left_to_centre", "left"),
                ("centre_to_left", "right"),
                ("right_to_centre", "right"),
            ):
                cmds[c]["direction"] = d
        else:
            cmds["centre_to_down"]["speed"], cmds["centre_to_up"]["speed"] = "slower", "faster"

    problem = _selftest_refuses(_tamper(DEFAULT, tmp_path, edit))
    want = {
        "swapped_graph": "turn_right",
        "tiny_tau": "'still'",
        "swapped_commands": "turn_right",
        "swapped_nod_commands": "nod_down",
    }[name]
    assert want in problem


def test_self_test_is_required_and_complete(unsigned: Path, tmp_path: Path) -> None:
    b = _tamper(unsigned, tmp_path, lambda b, m: m.pop("selftest"))
    with pytest.raises(BundleError, match="selftest"):
        load_bundle(b, trust=DEV)
    b = _tamper(
        unsigned,
        tmp_path / "2",
        lambda b, m: m["selftest"].update(
            windows=[w for w in m["selftest"]["windows"] if w["name"] != "turn_left"]
        ),
    )
    assert "left/keep" in _selftest_refuses(b)
    # a hand-made bundle's self-test also catches a swapped dead-band sign
    b = _tamper(
        unsigned,
        tmp_path / "3",
        lambda b, m: m["decision"]["rules"]["rotation"].update(right_sign=-1.0),
    )
    assert "turn_right" in _selftest_refuses(b)


def test_the_warning_sink_marks_stop_events_too() -> None:
    import io

    from wheelintent.runtime.sinks import JsonLinesSink
    from wheelintent.runtime.trust import WarningSink

    out = io.StringIO()
    sink = WarningSink(JsonLinesSink(out), UNSIGNED_WARNING)
    sink.window({"frame": 0, "command": {"action": "none"}}, None)
    sink.stop("frame_timeout")
    lines = [json.loads(x) for x in out.getvalue().splitlines()]
    assert [x["warning"] for x in lines] == [UNSIGNED_WARNING] * 2
    assert lines[1]["event"] == "stop" and lines[1]["reason"] == "frame_timeout"
    assert lines[1]["command"] == {"action": "stop"} and sink.lines == 2
