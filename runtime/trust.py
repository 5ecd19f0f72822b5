"""Which bundles the chair runs: Ed25519 signatures over bundle.json, and the pinned shipped bundles.

A bundle's ``bundle.json`` holds the SHA-256 of every graph, so a signature over its exact
bytes covers the whole bundle. The model builder signs with ``wheelintent sign --bundle DIR
--key KEY.pem`` (a detached ``bundle.sig`` inside the bundle; ``wheelintent keygen --out DIR``
makes a key pair). The chair trusts:

- the public keys of its configuration (``wheelintent run --trusted-key PUB.pem``, repeatable,
  and ``--trust-config FILE.json`` with ``{"trusted_keys": ["PUB.pem", ...]}``), and
- the bundles shipped in this package, by the SHA-256 of their ``bundle.json`` pinned in
  :data:`PINNED_BUNDLE_SHA256` (no private key is in the repository).

Anything else (no ``bundle.sig``, a signature by another key, a ``bundle.json`` changed after
signing) is refused, unless the development flag ``allow_unsigned`` is set: the bundle then
loads with a loud :data:`UNSIGNED_WARNING` that every output record carries.

Signatures use ``cryptography`` (pyca/cryptography, Ed25519 through OpenSSL).
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

SIGNATURE_FILE = "bundle.sig"
SIGNATURE_FORMAT = "wheelintent.sig/1"

#: SHA-256 of the bundle.json of each bundle shipped in ``wheelintent.models`` (scripts/upgrade_default_bundle.py
#: prints it). A shipped bundle is trusted by this pin, not by a key.
PINNED_BUNDLE_SHA256: dict[str, str] = {
    # the default: MTCNN face detector + landmark pose, angle rules learned (scripts/build_default_bundle.sh)
    "head-default": "9ba4c50d693a38ddedd49e22d71d023ec7fbe329001b5c8a208205a523e07d3d",
    # the thesis's skin / pose-CNN bundle (scripts/build_skin_bundle.sh), kept selectable and evaluated
    "head-skin": "dd729f545b7346bf86de5853ee3f11a85e3b3bcf5a135f9148191b469ec0e355",
    # the hand bundle: stage observe_hand, rules height / ellipse_robust (scripts/build_hand_bundle.sh)
    "hand-default": "ec3cc91831cd55a267e66ce10a06b47d978657ff144ba63013792937897daa7d",
}

#: What every output record carries when an unsigned or untrusted bundle runs under the development flag.
UNSIGNED_WARNING = (
    "UNTRUSTED BUNDLE: not signed by a trusted key and not a pinned shipped bundle; "
    "running only because of --allow-unsigned (development, never on a user's chair)"
)


class TrustError(ValueError):
    """A bundle, key or signature file the trust check refuses (``file``, ``problem``)."""

    def __init__(self, file: str | Path, problem: str) -> None:
        self.file = str(file)
        self.problem = problem
        super().__init__(f"{self.file}: {problem}")


def key_id(public_key: Ed25519PublicKey) -> str:
    """A short name of a public key: the first 16 hex digits of the SHA-256 of its 32 raw bytes."""
    raw = public_key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)
    return hashlib.sha256(raw).hexdigest()[:16]


def load_public_key(path: str | Path) -> Ed25519PublicKey:
    """An Ed25519 public key from a PEM file (``wheelintent keygen`` writes ``*.pub.pem``)."""
    path = Path(path)
    try:
        key = serialization.load_pem_public_key(path.read_bytes())
    except OSError as exc:
        raise TrustError(path, f"cannot read the public key: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise TrustError(path, f"not a PEM public key: {exc}") from None
    if not isinstance(key, Ed25519PublicKey):
        raise TrustError(path, f"is a {type(key).__name__}, not an Ed25519 public key")
    return key


def load_private_key(path: str | Path) -> Ed25519PrivateKey:
    """An Ed25519 private key from an unencrypted PKCS#8 PEM file."""
    path = Path(path)
    try:
        key = serialization.load_pem_private_key(path.read_bytes(), password=None)
    except OSError as exc:
        raise TrustError(path, f"cannot read the private key: {exc.strerror or exc}") from None
    except (ValueError, TypeError) as exc:
        raise TrustError(path, f"not an unencrypted PEM private key: {exc}") from None
    if not isinstance(key, Ed25519PrivateKey):
        raise TrustError(path, f"is a {type(key).__name__}, not an Ed25519 private key")
    return key


def keygen(out_dir: str | Path, name: str = "bundle-signing") -> tuple[Path, Path]:
    """Write a new key pair ``NAME.key.pem`` (private, mode 0600) and ``NAME.pub.pem``; refuse to overwrite."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    priv_path, pub_path = out / f"{name}.key.pem", out / f"{name}.pub.pem"
    for p in (priv_path, pub_path):
        if p.exists():
            raise TrustError(p, "exists: refusing to overwrite a key")
    key = Ed25519PrivateKey.generate()
    pem = key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
    )
    fd = os.open(priv_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "wb") as fh:
        fh.write(pem)
    pub_path.write_bytes(
        key.public_key().public_bytes(
            serialization.Encoding.PEM, serialization.PublicFormat.SubjectPublicKeyInfo
        )
    )
    return priv_path, pub_path


def sign_bytes(data: bytes, key: Ed25519PrivateKey) -> dict[str, str]:
    """The detached signature record of ``data`` (the exact bytes of a bundle.json)."""
    return {
        "format": SIGNATURE_FORMAT,
        "algorithm": "ed25519",
        "key_id": key_id(key.public_key()),
        "signed_file": "bundle.json",
        "bundle_json_sha256": hashlib.sha256(data).hexdigest(),
        "signature": base64.b64encode(key.sign(data)).decode("ascii"),
    }


def sign_bundle(bundle_dir: str | Path, key_path: str | Path) -> Path:
    """Sign ``bundle_dir/bundle.json`` with the private key file; write ``bundle_dir/bundle.sig``."""
    root = Path(bundle_dir)
    meta_path = root / "bundle.json"
    if not meta_path.is_file():
        raise TrustError(meta_path, "missing: not a bundle directory")
    key = load_private_key(key_path)
    record = sign_bytes(meta_path.read_bytes(), key)
    out = root / SIGNATURE_FILE
    tmp = root / f".{SIGNATURE_FILE}.tmp"
    tmp.write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    tmp.replace(out)
    return out


@dataclass(frozen=True)
class Verdict:
    """Why a bundle is trusted: ``how`` is "pinned", "signed" or "unsigned" (development flag only)."""

    how: str
    detail: str
    warning: str | None = None


@dataclass(frozen=True)
class Trust:
    """What the chair trusts: public keys, the pinned shipped bundles, and the development override."""

    keys: tuple[Ed25519PublicKey, ...] = ()
    pinned: frozenset[str] = field(default_factory=lambda: frozenset(PINNED_BUNDLE_SHA256.values()))
    allow_unsigned: bool = False

    @classmethod
    def from_files(
        cls,
        key_files: Iterable[str | Path] = (),
        config: str | Path | None = None,
        allow_unsigned: bool = False,
    ) -> Trust:
        """Trust the keys of ``key_files`` and of a ``config`` JSON file ``{"trusted_keys": [paths]}``."""
        paths = [Path(p) for p in key_files]
        if config is not None:
            paths += trust_config_keys(config)
        return cls(tuple(load_public_key(p) for p in paths), allow_unsigned=allow_unsigned)

    def verify(self, root: str | Path, meta_bytes: bytes) -> Verdict:
        """Check the exact bytes of a bundle.json against the pins and ``root/bundle.sig``; raise TrustError."""
        root = Path(root)
        digest = hashlib.sha256(meta_bytes).hexdigest()
        if digest in self.pinned:
            return Verdict(
                "pinned", f"bundle.json SHA-256 {digest[:16]}... is pinned in the package"
            )
        sig_path = root / SIGNATURE_FILE
        problem, signer = self._check_signature(sig_path, meta_bytes)
        if problem is None:
            return Verdict("signed", f"signed by trusted key {signer}")
        if self.allow_unsigned:
            return Verdict("unsigned", problem, UNSIGNED_WARNING)
        raise TrustError(
            sig_path,
            f"{problem}: the bundle is not trusted (sign it with `wheelintent sign` and "
            "give the chair the public key with --trusted-key; --allow-unsigned is for "
            "development only)",
        )

    def _check_signature(self, sig_path: Path, meta_bytes: bytes) -> tuple[str | None, str | None]:
        """(None, signer's key id) if a trusted key signed these bytes, else (what is wrong, None)."""
        if not sig_path.is_file():
            return "missing: the bundle is unsigned", None
        try:
            record = json.loads(sig_path.read_text(encoding="utf-8"))
            sig = base64.b64decode(record["signature"], validate=True)
        except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError) as exc:
            return f"not a {SIGNATURE_FORMAT} signature file ({type(exc).__name__})", None
        if record.get("format") != SIGNATURE_FORMAT or record.get("algorithm") != "ed25519":
            return f"not a {SIGNATURE_FORMAT} ed25519 signature file", None
        if not self.keys:
            return "signed, but the chair trusts no key (give one with --trusted-key)", None
        for key in self.keys:
            try:
                key.verify(sig, meta_bytes)
            except InvalidSignature:
                continue
            return None, key_id(key)
        return (
            f"the signature (key {record.get('key_id')!r}) does not verify with any trusted key "
            f"({', '.join(key_id(k) for k in self.keys)}): bundle.json was changed after signing, "
            "or another key signed it"
        ), None


def trust_config_keys(config: str | Path) -> list[Path]:
    """The public key paths of a trust configuration file (relative paths are relative to the file)."""
    config = Path(config)
    try:
        data: Any = json.loads(config.read_text(encoding="utf-8"))
    except OSError as exc:
        raise TrustError(
            config, f"cannot read the trust configuration: {exc.strerror or exc}"
        ) from None
    except ValueError as exc:
        raise TrustError(config, f"not valid JSON: {exc}") from None
    keys = data.get("trusted_keys") if isinstance(data, dict) else None
    if not isinstance(keys, list) or not keys or not all(isinstance(k, str) and k for k in keys):
        raise TrustError(
            config, 'expected {"trusted_keys": ["PUB.pem", ...]} with at least one path'
        )
    return [(config.parent / k) if not Path(k).is_absolute() else Path(k) for k in keys]


#: The trust of a bundle the caller has just written itself and checks before it signs (the exporter):
#: no warning, since nothing drives on it.
BUILDER_CHECK = Trust(pinned=frozenset(), allow_unsigned=True)


class WarningSink:
    """Wraps an output sink so that every record it writes carries the untrusted-bundle warning."""

    def __init__(self, inner: Any, warning: str) -> None:
        self.inner = inner
        self.warning = warning

    def window(self, record: dict[str, Any], command: Any, received: float = 0.0) -> None:
        self.inner.window({"warning": self.warning, **record}, command, received)

    def stop(self, reason: str) -> None:
        self.inner.window(
            {
                "warning": self.warning,
                "event": "stop",
                "reason": reason,
                "command": {"action": "stop"},
            },
            None,
            0.0,
        )

    def close(self) -> None:
        self.inner.close()

    def __getattr__(self, name: str) -> Any:  # e.g. the wrapped sink's counters
        return getattr(self.inner, name)
