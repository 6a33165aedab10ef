#!/usr/bin/env python3
"""Refit the geometric engine's confident-flag weights (GeometricSettings::flag_*) from i2p-eval CSVs.

The flag is a failure score: z = flag_bias + w_a a + w_t a_turned/a + w_s a_slid/a + w_r a_rival/a
+ w_f fitness + w_v ln(yaw_vif) + w_e max(0, a_slid/a - knot); a result is confident when z < 0, or z <
-flag_rescued_margin for a pose the scaled rescue found (never where that margin is negative). The knot
(flag_slid_knot), the floor (flag_min_agreement) and that margin are the engine's, read from --engine-settings
or given by --knot, --floor and --rescued-margin. This fits the weights by a class-balanced, L2-regularised
logistic regression of "failure" (RTE >= 2 m or RRE >= 5 deg, the CSV's success column) on those
terms, pooled over the fitting CSVs, then moves the bias so that --failures (default 90 %) of the pooled
failures score >= 0. It prints the --set overrides and each CSV's rates (fitting and held-out ones).

The CSVs must carry the features: run i2p-eval with --set record_flag_features=true --csv FILE. Pure Python
(no numpy), a few seconds for a few thousand rows.

  tools/fit_flag.py --engine-settings <(i2p-eval --print-settings) --fit a.csv b.csv --check held_out.csv
  tools/fit_flag.py --engine-settings <(i2p-eval --print-settings) --weights=BIAS,W_A,W_T,W_S,W_R,W_F,W_V,W_E \
      --check some.csv   (rates of given weights)
  tools/fit_flag.py --settings <(i2p-eval --print-settings) --check some.csv --expect-same
      (the engine's configured weights; --expect-same fails when a row's decision differs from its CSV's
      confident column, i.e. when this script and the engine disagree on the score; a row another check
      decided, or one whose climbed-from pose failed the flag, counts as not confident)
"""
import argparse
import collections
import csv
import math
import sys

TERMS = ["flag_w_agreement", "flag_w_turned", "flag_w_slid", "flag_w_rival", "flag_w_fitness", "flag_w_log_yaw_vif",
         "flag_w_slid_excess"]
# The recorded diagnostics each row needs (i2p-eval --set record_flag_features=true).
FEATURES = ["flag_agreement", "flag_turned", "flag_slid", "flag_rival", "flag_fitness", "flag_log_yaw_vif"]


# Verdicts the failure score does not take: the engine says these before or after the score whatever it is.
OTHER_REASONS = ("ambiguous_along_axis", "too_few_points")


def terms(d, knot):
    """The score's terms, in TERMS' order, from one row's recorded diagnostics d."""
    a = float(d["flag_agreement"])
    slid = float(d["flag_slid"]) / a
    return [a, float(d["flag_turned"]) / a, slid, float(d["flag_rival"]) / a, float(d["flag_fitness"]),
            float(d["flag_log_yaw_vif"]), max(0.0, slid - knot)]


# One sample: its terms, whether it failed, the CSV's confident, whether nothing but the score could have said
# no, and the margin its score must stay below -margin by (flag_rescued_margin for a pose the scaled rescue
# found, else 0).
Row = collections.namedtuple("Row", "x fail confident alone margin")


def load(path, score_decided, floor, knot, rescued_margin):
    """The Rows of the samples that have flag features; with score_decided only those whose verdict the score
    decides (agreement >= floor, not called ambiguous or short of points by the engine's other checks, not
    found by the scaled rescue)."""
    rows, with_features = [], 0
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            d = dict(kv.split("=", 1) for kv in (r.get("diagnostics") or "").split(";") if "=" in kv)
            if "flag_agreement" not in d:
                continue
            missing = [k for k in FEATURES if k not in d]
            if missing:
                sys.exit(f"{path}: row {r.get('id', '?')} lacks {', '.join(missing)} (recorded by an older i2p-eval?)")
            with_features += 1
            a = float(d["flag_agreement"])
            if a <= 0:
                continue  # never confident (the engine's own rule); says nothing about the weights
            # A pose the scaled rescue found is judged at flag_rescued_margin; never confident where it is < 0.
            rescued = "scale_rescued" in d
            if score_decided and (a < floor or r.get("uncertain_reason", "") in OTHER_REASONS or rescued):
                continue
            x = terms(d, knot)
            # The engine's verdict the score alone would give: not where another check decided (the axis
            # checks, the floor, a negative rescued margin, the coverage and facing checks) or the pose the axis climb left
            # failed the flag (flag_left_confident 0).
            decided = a >= floor and r.get("uncertain_reason", "") not in OTHER_REASONS
            decided = decided and not (rescued and rescued_margin < 0)
            left_ok = d.get("flag_left_confident", "1") != "0"
            # The coverage or the facing check, after the score, said no (GeometricSettings::coverage_check_min,
            # facing_check_min).
            decided = decided and d.get("facing_vetoed", "0") != "1" and d.get("coverage_vetoed", "0") != "1"
            rows.append(Row(x, r["success"] == "0", r["confident"] == "1", decided and left_ok,
                            max(0.0, rescued_margin) if rescued else 0.0))
    if not with_features:
        sys.exit(f"{path}: no rows with flag features (run i2p-eval with --set record_flag_features=true)")
    return rows


def fit(rows, l2, iterations, rate):
    """Class-balanced logistic regression by gradient descent on standardised terms; returns raw (w, b)."""
    m = len(rows[0].x)
    mu = [sum(r.x[i] for r in rows) / len(rows) for i in range(m)]
    sd = [max(1e-9, math.sqrt(sum((r.x[i] - mu[i]) ** 2 for r in rows) / len(rows))) for i in range(m)]
    xs = [[(r.x[i] - mu[i]) / sd[i] for i in range(m)] for r in rows]
    ys = [1.0 if r.fail else 0.0 for r in rows]
    n_fail = sum(ys)
    if n_fail == 0 or n_fail == len(ys):
        sys.exit("the fitting sets need both failures and successes")
    w_fail, w_ok = len(ys) / (2 * n_fail), len(ys) / (2 * (len(ys) - n_fail))
    w, b = [0.0] * m, 0.0
    for _ in range(iterations):
        gw, gb = [0.0] * m, 0.0
        for x, y in zip(xs, ys):
            z = max(-30.0, min(30.0, b + sum(wi * xi for wi, xi in zip(w, x))))
            e = (1 / (1 + math.exp(-z)) - y) * (w_fail if y else w_ok)
            gb += e
            for i in range(m):
                gw[i] += e * x[i]
        b -= rate * gb / len(xs)
        for i in range(m):
            w[i] -= rate * (gw[i] / len(xs) + l2 * w[i])
    raw = [w[i] / sd[i] for i in range(m)]
    return raw, b - sum(raw[i] * mu[i] for i in range(m))


def read_settings(path):
    """The key = value lines of `i2p-eval --print-settings` output, as a dict of strings."""
    kv = {}
    with open(path) as f:
        for line in f:
            if "=" in line:
                k, v = line.split("=", 1)
                kv[k.strip()] = v.strip()
    return kv


def require(kv, keys, path):
    missing = [k for k in keys if k not in kv]
    if missing:
        sys.exit("%s: no %s (expected i2p-eval --print-settings output)" % (path, ", ".join(missing)))


SCORING = ["flag_slid_knot", "flag_min_agreement", "flag_rescued_margin"]  # how the engine scores a row


def settings_weights(kv, path):
    """flag_bias and the TERMS from read_settings(path)."""
    require(kv, ["flag_bias"] + TERMS, path)
    return float(kv["flag_bias"]), [float(kv[k]) for k in TERMS]


def settings_scoring(kv, path):
    """The SCORING settings (knot, floor, rescued margin) from read_settings(path)."""
    require(kv, SCORING, path)
    return [float(kv[k]) for k in SCORING]


def score(x, w, b):
    return b + sum(wi * xi for wi, xi in zip(w, x))


def rates(rows, w, b):
    fails = [score(r.x, w, b) + r.margin >= 0 for r in rows if r.fail]
    oks = [score(r.x, w, b) + r.margin >= 0 for r in rows if not r.fail]
    return sum(fails), len(fails), sum(oks), len(oks)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fit", nargs="+", default=[], help="CSVs the weights are fitted on")
    ap.add_argument("--weights", help="no fit: rates of these comma-separated flag_bias and " + ", ".join(TERMS))
    ap.add_argument("--settings", help="no fit: rates of the weights in this i2p-eval --print-settings output")
    ap.add_argument("--expect-same", action="store_true",
                    help="with --weights or --settings: exit 1 when a row's decision differs from the CSV's confident")
    ap.add_argument("--check", nargs="*", default=[], help="held-out CSVs, rates only")
    ap.add_argument("--failures", type=float, default=0.90, help="share of the pooled failures to flag")
    ap.add_argument("--all-rows", action="store_true",
                    help="fit on every row with features, also those the engine's other checks decide (the "
                         "axis and self-similarity checks, the floor); default: only the rows the score decides")
    ap.add_argument("--engine-settings",
                    help="i2p-eval --print-settings output: the engine's " + ", ".join(SCORING) +
                         " (how the rows are scored)")
    ap.add_argument("--floor", type=float, help="the engine's flag_min_agreement (instead of --engine-settings)")
    ap.add_argument("--knot", type=float, help="the engine's flag_slid_knot (instead of --engine-settings)")
    ap.add_argument("--rescued-margin", type=float,
                    help="the engine's flag_rescued_margin (instead of --engine-settings)")
    ap.add_argument("--l2", type=float, default=0.01)
    ap.add_argument("--iterations", type=int, default=3000)
    ap.add_argument("--rate", type=float, default=0.5)
    args = ap.parse_args()
    if sum(map(bool, (args.fit, args.weights, args.settings))) != 1:
        sys.exit("give one of --fit CSVs, --weights or --settings")
    if args.settings:
        kv = read_settings(args.settings)  # once: the path may be a pipe
        b, w = settings_weights(kv, args.settings)
        args.knot, args.floor, args.rescued_margin = settings_scoring(kv, args.settings)
    elif args.engine_settings:
        knot, floor, margin = settings_scoring(read_settings(args.engine_settings), args.engine_settings)
        args.knot = knot if args.knot is None else args.knot
        args.floor = floor if args.floor is None else args.floor
        args.rescued_margin = margin if args.rescued_margin is None else args.rescued_margin
    if None in (args.knot, args.floor, args.rescued_margin):
        sys.exit("give --engine-settings <(i2p-eval --print-settings), or --knot, --floor and --rescued-margin: "
                 "the engine's " + ", ".join(SCORING))
    scoring = (args.floor, args.knot, args.rescued_margin)
    data = {p: load(p, False, *scoring) for p in args.fit + args.check}
    fit_rows = {p: load(p, not args.all_rows, *scoring) for p in args.fit}
    if args.weights:
        values = [float(v) for v in args.weights.split(",")]
        if len(values) != 1 + len(TERMS):
            sys.exit("--weights needs %d numbers" % (1 + len(TERMS)))
        b, w = values[0], values[1:]
    elif not args.settings:
        pooled = [r for p in args.fit for r in fit_rows[p]]
        if not pooled:
            sys.exit("no row of the fitting sets is decided by the score (--all-rows fits on every row)")
        w, b = fit(pooled, args.l2, args.iterations, args.rate)
        # Move the bias: the failure at the --failures quantile of the pooled failures' scores lands on 0.
        fail_scores = sorted((score(r.x, w, 0.0) for r in pooled if r.fail), reverse=True)
        if not fail_scores:
            sys.exit("the fitting sets have no failures")
        k = max(0, math.ceil(args.failures * len(fail_scores)) - 1)
        b = -fail_scores[k]
    print("--set flag_bias=%.4f " % b + " ".join("--set %s=%.4f" % (t, wi) for t, wi in zip(TERMS, w)) +
          " --set flag_slid_knot=%.4f" % args.knot)
    for p in args.fit + args.check:
        ff, nf, fo, no = rates(data[p], w, b)
        kind = "fit " if p in args.fit else "held"
        print("%s %s: failures flagged %d/%d (%.1f %%), successes flagged %d/%d (%.1f %%)" % (
            kind, p, ff, nf, 100.0 * ff / nf if nf else float("nan"), fo, no, 100.0 * fo / no if no else float("nan")))
    if args.expect_same:
        differ = 0
        for p in args.check:
            differ += sum((score(r.x, w, b) + r.margin < 0 and r.alone) != r.confident for r in data[p])
        print("rows whose decision differs from the CSV's confident: %d" % differ)
        if differ:
            sys.exit(1)


if __name__ == "__main__":
    main()
