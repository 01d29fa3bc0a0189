"""The decomposition's naive twin: the small ablation the tests run, the frames that mark
some of its runs diverged, and every number of the decomposition recomputed from the Parquet
rows with plain pandas (no code of the report stage), for ``test_decomposition``.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

#: 2 gains x 2 plant draws x 3 seeds x 5 architectures = 60 runs, under a second. With no
#: sliding-mode term, at sigma_e = 0.8 the fully-connected DNN and the robust controller alone
#: diverge in every run on plant 23 (so the comparator diverged: nothing to split there);
#: every other run finishes, and sigma_e = 2 is the paper's gain (the headline sentences).
STUDY = """\
name = "tiny-ablation"
description = "decomposition test"

[plant]
n = 4

[simulation]
t_final = 1.0
dt = 1e-3

[controller]
sigma_s = 0.0
gamma = 1.0

[monte_carlo]
seeds = 3
weight_init = 0.3

[sweep]
sigma_e = [0.8, 2.0]
plant_seed = [22, 23]

[[architecture]]
name = "resnet"
kind = "resnet"
blocks = 3
width = 4

[[architecture]]
name = "resnet-frozen"
kind = "resnet"
blocks = 3
width = 4
gamma = 0.0

[[architecture]]
name = "identity"
kind = "identity"

[[architecture]]
name = "fully-connected"
kind = "fully-connected"
blocks = 3
width = 4

[[architecture]]
name = "none"
kind = "none"

[report]                # the paper's settings (sigma_e = 2) are the headline grid point
reference = "paper-table1"
"""

KEY = ["sigma_e", "plant_seed", "statistic", "metric"]
METRICS = ("e_rms", "f_tilde_rms", "cost")
STEPS = ("feedback", "weights", "learning")
ENDS = ("identity", "resnet-frozen", "resnet")  # after the comparator, in step order


def doctored(rows: pd.DataFrame) -> pd.DataFrame:
    """The rows with the DNN diverged in every run at (2, 22) and the frozen ResNet in 2 of
    3 runs at (2, 23), so that its median run diverged."""
    rows = rows.copy()
    at = rows["sigma_e"] == 2.0
    rows.loc[at & (rows["plant_seed"] == 22) & (rows["architecture"] == "fully-connected"),
             "status"] = "diverged"
    frozen = at & (rows["plant_seed"] == 23) & (rows["architecture"] == "resnet-frozen")
    rows.loc[frozen & (rows["seed"] < 2), "status"] = "diverged"
    return rows


def rescued(rows: pd.DataFrame) -> pd.DataFrame:
    """The rows with the DNN and none diverged in every run but at (0.8, 23) (where they
    diverged anyway), and after them: at (0.8, 22) identity, the adaptive ResNet and the
    frozen one in 2 of 3 runs (its best-J run ends the divergence, its median run does not);
    at (2, 22) identity and the frozen ResNet (learning ends it); at (2, 23) nothing more
    (the shortcut's feedback ends it, as at (0.8, 23))."""
    rows = rows.copy()
    arch, plant, seed = rows["architecture"], rows["plant_seed"], rows["seed"]
    at = {sigma_e: rows["sigma_e"] == sigma_e for sigma_e in (0.8, 2.0)}
    diverged = (arch.isin(["fully-connected", "none"])
                | (at[0.8] & (plant == 22) & (arch.isin(["identity", "resnet"])
                                              | ((arch == "resnet-frozen") & (seed < 2))))
                | (at[2.0] & (plant == 22) & arch.isin(["identity", "resnet-frozen"])))
    rows.loc[diverged, "status"] = "diverged"
    return rows


#: Each frame the report is made of, from the stored rows.
DOCTOR = {"stored": lambda rows: rows, "doctored": doctored, "rescued": rescued}


def _value(runs: pd.DataFrame, statistic: str, metric: str) -> float:
    """Best-J run's (least J, ties to the lowest seed) or the median run's value, a
    diverged run counting as +inf (the median: the ceil(n/2)-th smallest)."""
    ok = runs["status"] == "ok"
    if statistic == "best":
        finished = runs[ok].sort_values(["cost", "seed"])
        return float(finished.iloc[0][metric]) if len(finished) else math.inf
    values = sorted(np.where(ok, runs[metric], np.inf))
    return float(values[math.ceil(len(values) / 2) - 1])


def expected_table(rows: pd.DataFrame) -> pd.DataFrame:
    records = []
    for (sigma_e, plant), cell in rows.groupby(["sigma_e", "plant_seed"]):
        by = {a: runs for a, runs in cell.groupby("architecture")}
        for statistic in ("best", "median"):
            dense = _value(by["fully-connected"], statistic, "e_rms")
            comparator = "fully-connected" if math.isfinite(dense) else "none"
            for metric in METRICS:
                values = [_value(by[a], statistic, metric) for a in (comparator, *ENDS)]
                total = values[0] - values[-1]
                split = all(map(math.isfinite, values)) and total > 0
                record = {"sigma_e": sigma_e, "plant_seed": plant, "statistic": statistic,
                          "metric": metric, "comparator": comparator, "split": split,
                          "values": values,
                          "total_pct": 100 * total / values[0] if math.isfinite(total)
                          else math.nan}
                record.update(rescue(values))
                for step, before, after in zip(STEPS, values, values[1:], strict=False):
                    record[f"step_{step}"] = before - after
                    record[f"share_{step}"] = (before - after) / total if split else math.nan
                    record[f"outcome_{step}"] = (
                        "compared" if math.isfinite(before) and math.isfinite(after) else
                        "starts from divergence" if math.isfinite(after) else
                        "ends in divergence" if math.isfinite(before) else "both diverged")
                records.append(record)
    return pd.DataFrame(records).set_index(KEY)


def rescue(values: list[float]) -> dict:
    """Where the comparator diverged: the first step whose end finished (or "never"), and
    the decrease from identity to the ResNet split into initial weights and learning."""
    comparator, identity, frozen, resnet = values
    record = {"ended_by": math.nan, "from_identity_pct": math.nan,
              "from_identity_share_weights": math.nan, "from_identity_share_learning": math.nan}
    if math.isfinite(comparator):
        return record
    finished = [s for s, v in zip(STEPS, values[1:], strict=True) if math.isfinite(v)]
    record["ended_by"] = finished[0] if finished else "never"
    if math.isfinite(identity) and math.isfinite(resnet):
        record["from_identity_pct"] = 100 * (identity - resnet) / identity
        if math.isfinite(frozen) and identity > resnet:
            record["from_identity_share_weights"] = (identity - frozen) / (identity - resnet)
            record["from_identity_share_learning"] = (frozen - resnet) / (identity - resnet)
    return record
