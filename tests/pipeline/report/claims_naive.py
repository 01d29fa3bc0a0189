"""An independent check of a report's claims.json against that report's own CSV files.

Each claim's values are re-derived with pandas and scipy from the CSVs beside it (never from
the package's statistics): the values compared, the decrease against its base, the
direction beyond the tolerance, a bound true of the value as printed, the counts and the
sample ``n``, the interval over plant draws (scipy's ``quantile_test``), and the text as the
one renderer writes the record. :func:`problems` lists what is wrong; empty means right.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from resnet_mc.pipeline.report.claims import from_record, render

#: Values read back from a CSV equal the claim's to the last bits (full precision CSVs).
EXACT = dict(rel=1e-12, abs=0.0)


def _close(a: Any, b: Any) -> bool:
    if a is None or b is None:
        return a is None and b is None
    a, b = float(a), float(b)  # "inf" / "-inf" read as floats too
    if math.isinf(a) or math.isinf(b):
        return a == b
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-12)


def _way(s: float, o: float, tol: float) -> str:
    if abs(s - o) <= tol * max(abs(s), abs(o)):
        return "equal"
    return "lower" if s < o else "higher"


def _plant(frame: pd.DataFrame, plant: int | None) -> pd.DataFrame:
    if "plant_seed" not in frame or plant is None:
        return frame
    return frame[frame["plant_seed"] == plant]


def _at(frame: pd.DataFrame, point: dict | None) -> pd.DataFrame:
    for key, value in (point or {}).items():
        frame = frame[frame[key] == value]
    return frame


def _median_ci(values: np.ndarray) -> tuple[float, float, float | None]:
    """The interval of a median over plant draws, independently: scipy's distribution-free
    quantile interval at 95 % from 6 values, the range (no level) below."""
    values = np.sort(values)
    if len(values) < 6:
        return float(values[0]), float(values[-1]), None
    ci = stats.quantile_test(values, p=0.5).confidence_interval(0.95)
    return float(ci.low), float(ci.high), 0.95


def problems(folder: Path) -> list[str]:
    """What is wrong with the claims of the report in ``folder`` (empty: nothing)."""
    records = json.loads((folder / "claims.json").read_text(encoding="utf-8"))
    csv = {p.stem: pd.read_csv(p) for p in folder.glob("*.csv")}
    out: list[str] = []
    ids = [r["id"] for r in records]
    if len(set(ids)) != len(ids):
        out.append("claims with the same id")
    for rec in records:
        for problem in _check(rec, csv):
            out.append(f"{rec['id']}: {problem}")
    return out


def _check(rec: dict, csv: dict[str, pd.DataFrame]) -> list[str]:
    bad: list[str] = []
    if render(from_record(rec)) != rec["text"]:
        bad.append("text is not the render of the record")
    kind, tol = rec["kind"], rec.get("tolerance") or 1e-9
    s, o, v = rec["subject_value"], rec["other_value"], rec["value"]
    if kind == "decrease":
        base_value, nonbase = (o, s) if rec["base"] == rec["other"] else (s, o)
        if not _close(v, 100.0 * (base_value - nonbase) / base_value):
            bad.append(f"value {v} is not the decrease against base {rec['base']}")
        if rec["direction"] != _way(s, o, tol):
            bad.append(f"direction {rec['direction']} of {s} vs {o}")
        word = {"lower": " lower than ", "higher": " higher than ", "equal": " equals "}
        if word[rec["direction"]] not in rec["text"]:
            bad.append("the text does not say the direction")
        bad += _decrease_values(rec, csv)
    elif kind == "bound":
        printed = float(rec["text"].split("stays below ")[1].split(" ")[0])
        if not printed > s:
            bad.append(f"bound {printed} as printed is not above {s}")
        row = _plant(csv["table1"], rec["plant_seed"])
        row = row[(row["architecture"] == rec["subject"]) & (row["seed"] == rec["seed"])]
        if not len(row) or not any(_close(x, s) for x in row["e_tail_max"]):
            bad.append("its max ‖e‖ is not the table's")
        if rec["other_value"] is not None and rec["direction"] != _way(s, o, tol):
            bad.append("direction against the paper's bound")
    elif kind == "median-decrease":
        bad += _median_decrease(rec, csv)
    elif kind == "count":
        bad += _count(rec, csv)
    elif kind == "divergence":
        row = _plant(csv["table1"], rec["plant_seed"])
        row = row[(row["architecture"] == rec["subject"]) & (row["selection"] == "best J")]
        r = row.iloc[0]
        if not (r["diverged"] == r["runs"] == rec["n"] and _close(r["t_diverged_median"], v)):
            bad.append("not the table's diverged runs and median time")
    elif kind == "share":
        bad += _share(rec, csv)
    elif kind == "best-of-n":
        bad += _best_of_n(rec, csv)
    elif kind == "probability":
        row = _improvement(rec, csv, "median")
        if not len(row) or not _close(row["p_resnet_lower"].iloc[0], v):
            bad.append("P(lower) is not improvement.csv's")
    return bad


def _best_of_n(rec: dict, csv: dict) -> list[str]:
    """From best_of_n.csv: the curve's values at the N quoted, the decrease against its base
    (a single run's expected ‖e_rms‖, or the other network's), and from which N on the
    subject's stays the lower."""
    bad = []
    curve = _plant(csv["best_of_n"], rec["plant_seed"])
    ours = curve[curve["architecture"] == rec["subject"]].set_index("N")
    if rec["counts"] == "pair":
        theirs = curve[curve["architecture"] == rec["other"]].set_index("N")
        m = min(len(ours), len(theirs))
        e, f = ours["expected_e_rms_of_best"].loc[1:m], theirs["expected_e_rms_of_best"].loc[1:m]
        for n, value in rec["extra"]["at"]:
            if not _close(value, 100 * (f.loc[n] - e.loc[n]) / f.loc[n]):
                bad.append(f"the decrease at N = {n} is not best_of_n.csv's")
        lower = list(e < f)
        from_n = next((n for n in range(1, m + 1) if all(lower[n - 1:])), None)
        if from_n != rec["extra"]["lower_from"] or rec["n"] != m:
            bad.append(f"lower from N = {from_n} over {m}, not as claimed")
        if not _close(rec["value"], 100 * (f.loc[m] - e.loc[m]) / f.loc[m]):
            bad.append("value is not the decrease at N = M against the other's")
        return bad
    m = len(ours)
    for n, cost, e_rms in rec["extra"]["at"]:
        if not (_close(cost, ours.at[n, "expected_best_cost"])
                and _close(e_rms, ours.at[n, "expected_e_rms_of_best"])):
            bad.append(f"N = {n} is not best_of_n.csv's")
    one, best = ours.at[1, "expected_e_rms_of_best"], ours.at[m, "expected_e_rms_of_best"]
    if rec["n"] != m or not _close(rec["value"], 100 * (one - best) / one):
        bad.append("value is not the decrease from a single run's expected ‖e_rms‖")
    if rec["direction"] != _way(best, one, 1e-9):
        bad.append("direction of the best of all against a single run")
    return bad


def _improvement(rec: dict, csv: dict, statistic: str, metric: str | None = None
                 ) -> pd.DataFrame:
    frame = _plant(csv["improvement"], rec["plant_seed"])
    return frame[(frame["versus"] == rec["other"]) & (frame["statistic"] == statistic)
                 & (frame["metric"] == (metric or rec["metric"]))]


def _decrease_values(rec: dict, csv: dict) -> list[str]:
    """The values compared are the report's: Table I's best-J runs, summary's medians."""
    bad = []
    if rec["statistic"] == "best":
        table = _plant(csv["table1"], rec["plant_seed"])
        table = table[table["selection"] == "best J"].set_index("architecture")
        for who, value in (("subject", rec["subject_value"]), ("other", rec["other_value"])):
            if not _close(table.loc[rec[who], rec["metric"]], value):
                bad.append(f"{who}'s {rec['metric']} is not table1.csv's")
    else:
        summary = _plant(csv["summary"], rec["plant_seed"]).set_index("architecture")
        for who, value in (("subject", rec["subject_value"]), ("other", rec["other_value"])):
            if not _close(summary.loc[rec[who], f"{rec['metric']}_p50"], value):
                bad.append(f"{who}'s median is not summary.csv's")
        row = _improvement(rec, csv, "median")
        if rec["interval"] is not None and not (
                _close(row["improvement_lo"].iloc[0], rec["interval"][0])
                and _close(row["improvement_hi"].iloc[0], rec["interval"][1])):
            bad.append("interval is not improvement.csv's")
    return bad


def _median_decrease(rec: dict, csv: dict) -> list[str]:
    """A median over plant draws of the per-draw decrease, recomputed from the per-draw
    values (improvement.csv, or sensitivity.csv for a sweep) with its interval."""
    bad = []
    if "sensitivity" in csv:
        table = _at(csv["sensitivity"], rec["point"])
        values = table.loc[table["architecture"] == rec["other"],
                           f"decrease_{rec['statistic']}_{rec['metric']}_pct"]
    else:
        values = _improvement(rec, csv, rec["statistic"])["improvement_pct"]
    values = values.dropna().to_numpy(dtype=float)
    values = values[np.isfinite(values)]
    if len(values) != rec["n"]:
        bad.append(f"n {rec['n']} is not the {len(values)} plant draws compared")
        return bad
    if not _close(np.median(values), rec["value"]):
        bad.append(f"value {rec['value']} is not the median {np.median(values)}")
    if rec["interval"] is not None:
        low, high, level = _median_ci(values)
        if not (_close(low, rec["interval"][0]) and _close(high, rec["interval"][1])
                and level == rec["level"]):
            bad.append(f"interval {rec['interval']} at {rec['level']} is not "
                       f"{[low, high]} at {level}")
    return bad


def _count(rec: dict, csv: dict) -> list[str]:
    counts, k, n = rec["counts"], rec["value"], rec["n"]
    bad = [] if 0 <= k <= n else [f"{k} of {n}"]
    if "sensitivity" in csv:
        return bad + _sweep_count(rec, csv)
    table = _plant(csv["table1"], rec["plant_seed"])
    table = table[table["selection"] == "best J"]
    if counts == "finished":
        r = table[table["architecture"] == rec["subject"]].iloc[0]
        stopped = r.get("plant_nonfinite", 0) + r.get("gain_singular", 0)
        if (r["runs"] - r["diverged"] - stopped, r["runs"]) != (k, n):
            bad.append("not the table's finished runs")
    elif counts == "plant-nonfinite":
        r = table[table["architecture"] == rec["subject"]].iloc[0]
        if (r["plant_nonfinite"], r["runs"]) != (k, n):
            bad.append("not the table's runs stopped at a non-finite plant")
        if not _close(r["t_plant_nonfinite_median"], rec["subject_value"]):
            bad.append("not the table's median t of a non-finite plant")
    elif counts == "gain-singular":
        r = table[table["architecture"] == rec["subject"]].iloc[0]
        if (r["gain_singular"], r["runs"]) != (k, n):
            bad.append("not the table's runs stopped at a singular input gain")
        if not _close(r["t_gain_singular_median"], rec["subject_value"]):
            bad.append("not the table's median t of a singular input gain")
    elif counts in ("below", "tie"):
        r = table[table["architecture"] == rec["subject"]].iloc[0]
        if r["runs"] != n or (r["runs"] - r["diverged"]) < k:
            bad.append("more runs counted than finished")
    elif counts == "all-diverged":
        mine = table[table["architecture"] == rec["subject"]]
        if ((mine["diverged"] == mine["runs"]).sum(), len(mine)) != (k, n):
            bad.append("not the plant draws where every run diverged")
    elif counts == "lower":
        rows = _improvement(rec, csv, rec["statistic"])
        rows = rows[np.isfinite(rows["resnet"]) & np.isfinite(rows["other"])]
        lower = sum(_way(a, b, rec["tolerance"]) == "lower"
                    for a, b in zip(rows["resnet"], rows["other"], strict=True))
        if (lower, len(rows)) != (k, n):
            bad.append(f"lower on {lower} of {len(rows)}, not {k} of {n}")
    return bad


def _sweep_count(rec: dict, csv: dict) -> list[str]:
    """A sweep's count, from sensitivity.csv per (grid point, plant draw)."""
    table = _at(csv["sensitivity"], rec["point"])
    counts = rec["counts"]
    if counts == "all-diverged":
        mine = table[(table["architecture"] == rec["subject"]) & (table["runs"] > 0)]
        got = ((mine["diverged"] == mine["runs"]).sum(), len(mine))
    else:
        mine = table[table["architecture"] == rec["other"]]
        outcome = mine[f"comparison_{rec['statistic']}"]
        decrease = mine[f"decrease_{rec['statistic']}_{rec['metric']}_pct"].to_numpy(float)
        compared = np.isfinite(decrease)
        if counts == "lower":
            got = (int((decrease[compared] > 0).sum()), int(compared.sum()))
        elif counts == "advantage":
            got = (int((decrease[compared] > 0).sum()
                       + (outcome == "other diverged").sum()), len(mine))
        elif counts == "at-least-paper":
            got = (int((decrease[compared] >= rec["paper_value"]).sum()), int(compared.sum()))
        else:
            name = {"other-diverged": "other diverged", "subject-diverged": "resnet diverged",
                    "both-diverged": "both diverged"}[counts]
            got = (int((outcome == name).sum()), len(mine))
    return [] if tuple(got) == (rec["value"], rec["n"]) else [
        f"{rec['value']} of {rec['n']}, the table says {got[0]} of {got[1]}"]


def _share(rec: dict, csv: dict) -> list[str]:
    """A decomposition claim: its numbers from decomposition.csv's per-draw rows (a median
    over the draws split, a count of draws), the rows it holds equal to the spread's."""
    draws = csv["decomposition"]
    draws = draws[(draws["metric"] == rec["metric"]) & (draws["statistic"] == rec["statistic"])]
    spread = csv["decomposition_spread"]
    spread = spread[(spread["metric"] == rec["metric"])
                    & (spread["statistic"] == rec["statistic"])].set_index("point")
    bad = []
    held = ([rec["extra"]["rec"]] if "rec" in rec["extra"]
            else [r for _, r in rec["extra"]["cells"]])
    for row in held:
        want = spread.loc[row["point"]]
        for key, value in row.items():
            if key in want.index and isinstance(value, (int, float)) and not _close(
                    want[key], value):
                bad.append(f"{key} at point {row['point']} is not the spread's")
    points = [r["point"] for r in held]
    mine = draws[draws["point"].isin(points)]
    column = {"headline": "share_learning", "from-identity": "from_identity_share_learning"
              }.get(rec["counts"])
    if column is not None:
        values = mine[column].dropna()
        if len(values) != rec["n"] or (len(values) and not _close(np.median(values),
                                                                  rec["value"])):
            bad.append(f"not the median of {column} over the draws split")
    elif rec["counts"] in ("divergence", "divergence-elsewhere"):
        if int(mine["ended_by"].notna().sum()) != rec["value"]:
            bad.append("not the draws where the comparator diverged")
    return bad
