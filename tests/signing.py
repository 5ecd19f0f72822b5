"""Tests sign the bundles they export, as a model builder does, so they run the chair's strict trust path."""

from __future__ import annotations

from pathlib import Path

from wheelintent.runtime.trust import Trust, keygen, sign_bundle


def sign_for_test(bundle_dir: Path) -> Path:
    """Sign ``bundle_dir`` with a new throwaway key beside it; return the public key's path."""
    priv, pub = keygen(Path(bundle_dir).parent / f"{Path(bundle_dir).name}-keys")
    sign_bundle(bundle_dir, priv)
    return pub


def trusted_key(bundle_dir: Path) -> Path:
    """The public key :func:`sign_for_test` made for ``bundle_dir``."""
    return Path(bundle_dir).parent / f"{Path(bundle_dir).name}-keys" / "bundle-signing.pub.pem"


def trust_args(bundle_dir: Path) -> list[str]:
    """``wheelintent run`` arguments that trust the test key of ``bundle_dir``."""
    return ["--trusted-key", str(trusted_key(bundle_dir))]


def trust_of(bundle_dir: Path) -> Trust:
    """A Trust that accepts the test key of ``bundle_dir`` (and the pinned shipped bundles)."""
    return Trust.from_files([trusted_key(bundle_dir)])
