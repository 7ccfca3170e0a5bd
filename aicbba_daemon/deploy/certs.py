"""A certificate authority and X.509 v3 certificates for mutual TLS (the ``cryptography`` package).

Every certificate is v3 with ``subjectAltName`` (rustls, zenoh's TLS stack, refuses one without),
CN = the identity's id, ECDSA P-256 keys, signed by the deployment's own CA. Install the package
with ``pip install ".[deploy]"`` in the aicbba checkout.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
from dataclasses import dataclass
from typing import Any

#: Subject of the deployment CA.
CA_NAME = "aicbba deployment CA"


def _crypto() -> Any:
    try:
        import cryptography  # noqa: F401
    except ImportError:
        raise RuntimeError(
            'deploy: needs the cryptography package (pip install ".[deploy]" in the aicbba checkout)'
        ) from None
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    return x509, hashes, serialization, ec, ExtendedKeyUsageOID, NameOID


@dataclass(frozen=True)
class Issued:
    """A certificate and its private key, both PEM; ``obj``/``key`` are the cryptography objects."""

    cert_pem: bytes
    key_pem: bytes
    obj: Any
    key: Any


def san_entry(name: str) -> Any:
    """A subjectAltName entry: an IP address when ``name`` is one, else a DNS name."""
    x509 = _crypto()[0]
    try:
        return x509.IPAddress(ipaddress.ip_address(name))
    except ValueError:
        return x509.DNSName(name)


def _pem(key: Any, cert: Any) -> tuple[bytes, bytes]:
    _, _, serialization, *_ = _crypto()
    key_pem = key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
    )
    return cert.public_bytes(serialization.Encoding.PEM), key_pem


def make_ca(days: int = 3650, name: str = CA_NAME) -> Issued:
    """A self-signed CA certificate (basicConstraints CA, keyCertSign) valid for ``days``."""
    x509, hashes, _, ec, _, NameOID = _crypto()
    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    now = dt.datetime.now(dt.timezone.utc)
    ski = x509.SubjectKeyIdentifier.from_public_key(key.public_key())
    cert = (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                key_cert_sign=True,
                crl_sign=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(ski, critical=False)
        .add_extension(x509.SubjectAlternativeName([x509.DNSName("aicbba-ca")]), critical=False)
        .sign(key, hashes.SHA256())
    )
    return Issued(*_pem(key, cert), cert, key)


def issue(ca: Issued, common_name: str, names: list[str] | None = None, days: int = 365) -> Issued:
    """A leaf certificate for ``common_name`` signed by ``ca``: v3, subjectAltName = ``names``
    (default: the common name), usable as a TLS server and client certificate."""
    x509, hashes, _, ec, EKU, NameOID = _crypto()
    key = ec.generate_private_key(ec.SECP256R1())
    now = dt.datetime.now(dt.timezone.utc)
    sans = [san_entry(n) for n in (names or [common_name])]
    cert = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)]))
        .issuer_name(ca.obj.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                key_encipherment=False,
                key_cert_sign=False,
                crl_sign=False,
                content_commitment=False,
                data_encipherment=False,
                key_agreement=True,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(x509.ExtendedKeyUsage([EKU.SERVER_AUTH, EKU.CLIENT_AUTH]), critical=False)
        .add_extension(x509.SubjectAlternativeName(sans), critical=False)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca.key.public_key()), critical=False)
        .sign(ca.key, hashes.SHA256())
    )
    return Issued(*_pem(key, cert), cert, key)
