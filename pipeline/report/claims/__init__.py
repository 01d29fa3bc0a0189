"""A report's claims: the records (:mod:`~.records`, written to ``claims.json``) and the one
renderer of their sentences (:mod:`~.sentences`)."""

from resnet_mc.pipeline.report.claims.records import (
    BOUND_DIGITS,
    KINDS,
    TOLERANCE,
    Claim,
    bound_above,
    claims_json,
    from_record,
    read_claims,
    write_claims,
)
from resnet_mc.pipeline.report.claims.sentences import RUNS, plural, render
from resnet_mc.pipeline.report.statistics import direction

__all__ = ["BOUND_DIGITS", "KINDS", "RUNS", "TOLERANCE", "Claim", "bound_above", "claims_json",
           "direction", "from_record", "plural", "read_claims", "render", "write_claims"]
