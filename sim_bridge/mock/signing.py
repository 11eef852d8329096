"""MAVLink 2 signing for the mock vehicles: the project's one implementation,
:mod:`infoswarm.mavlink_signing` (the companion uses it too), under its old name."""

from infoswarm.mavlink_signing import (
    IFLAG_SIGNED,
    NEW_STREAM_MAX_LAG,
    SIGNATURE_BLOCK_LEN,
    SIGNING_EPOCH_UNIX,
    TICKS_PER_SECOND,
    Check,
    Signer,
    Verifier,
    sign_frame,
    signature,
    signing_timestamp,
)

__all__ = [
    "IFLAG_SIGNED", "NEW_STREAM_MAX_LAG", "SIGNATURE_BLOCK_LEN", "SIGNING_EPOCH_UNIX",
    "TICKS_PER_SECOND", "Check", "Signer", "Verifier", "sign_frame", "signature",
    "signing_timestamp",
]
