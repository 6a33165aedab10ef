#!/usr/bin/env bash
# tools/fit_flag.py against the engine: i2p-eval's flag features (--set record_flag_features=true) scored with the
# engine's configured weights (i2p-eval --print-settings) give the engine's own confident flag on every row, a
# fit runs on them, and the tool refuses a CSV without features.
set -euo pipefail
eval_bin="$1"
tool="$2"
dir="$(mktemp -d)"
trap 'rm -rf "$dir"' EXIT

# 40 poor-prior samples, so that the fit learns from several failures rather than one.
"$eval_bin" --no-progress --engine geometric --threads 2 --data synthetic --seed 7 --count 40 --prior-level poor \
  --set record_flag_features=true --csv "$dir/f.csv" >"$dir/eval.txt" 2>&1 || { cat "$dir/eval.txt"; exit 1; }
"$eval_bin" --print-settings >"$dir/settings.txt"
grep -q "^flag_w_agreement = " "$dir/settings.txt" || { cat "$dir/settings.txt"; exit 1; }
python3 "$tool" --settings "$dir/settings.txt" --check "$dir/f.csv" --expect-same >"$dir/check.txt" 2>&1 \
  || { cat "$dir/check.txt"; exit 1; }
grep -q "differs from the CSV's confident: 0" "$dir/check.txt" || { cat "$dir/check.txt"; exit 1; }
# The engine skips terms that cannot move the score across 0 (no features recorded): the same flags as with
# every term computed (f.csv). The slide's hinge is used: without it some flag changes.
"$eval_bin" --no-progress --engine geometric --threads 2 --data synthetic --seed 7 --count 40 --prior-level poor \
  --csv "$dir/skip.csv" >"$dir/eval.txt" 2>&1 || { cat "$dir/eval.txt"; exit 1; }
"$eval_bin" --no-progress --engine geometric --threads 2 --data synthetic --seed 7 --count 40 --prior-level poor \
  --set flag_w_slid_excess=0 --csv "$dir/no_hinge.csv" >"$dir/eval.txt" 2>&1 || { cat "$dir/eval.txt"; exit 1; }
python3 - "$dir/f.csv" "$dir/skip.csv" "$dir/no_hinge.csv" <<'PY'
import csv, sys
conf = [[r["confident"] for r in csv.DictReader(open(p))] for p in sys.argv[1:]]
if conf[0] != conf[1]:
    sys.exit("the flag with terms skipped differs from the flag with every term: %s vs %s" % (conf[1], conf[0]))
if conf[0] == conf[2]:
    sys.exit("flag_w_slid_excess=0 changed no flag: the test cannot tell whether the hinge is used")
PY
# A weight changed by --set shows in the printed settings, and the engine's flag differs from those weights.
"$eval_bin" --print-settings --set flag_bias=100 >"$dir/changed.txt"
grep -q "^flag_bias = 100$" "$dir/changed.txt" || { cat "$dir/changed.txt"; exit 1; }
if python3 "$tool" --settings "$dir/changed.txt" --check "$dir/f.csv" --expect-same >"$dir/changed_check.txt" 2>&1; then
  echo "weights that flag everything reproduced the engine's flag"; cat "$dir/changed_check.txt"; exit 1
fi
python3 "$tool" --engine-settings "$dir/settings.txt" --fit "$dir/f.csv" --iterations 300 >"$dir/fit.txt" 2>&1 \
  || { cat "$dir/fit.txt"; exit 1; }
grep -q "^--set flag_bias=" "$dir/fit.txt" || { cat "$dir/fit.txt"; exit 1; }
# The fit scores the hinge at the engine's knot: the knot printed is the one the settings carry.
knot="$(sed -n 's/^flag_slid_knot = //p' "$dir/settings.txt")"
grep -q -- "--set flag_slid_knot=$(printf '%.4f' "$knot")" "$dir/fit.txt" || { cat "$dir/fit.txt"; exit 1; }
# Without the engine's knot and floor, the tool says how to give them.
if python3 "$tool" --fit "$dir/f.csv" --iterations 10 >"$dir/no_knot.txt" 2>&1; then
  echo "a fit without the engine's knot and floor ran"; exit 1
fi
grep -q -- "--engine-settings" "$dir/no_knot.txt" || { cat "$dir/no_knot.txt"; exit 1; }
# Without features (the default), the tool says what is missing.
"$eval_bin" --no-progress --engine geometric --data synthetic --seed 7 --count 1 --csv "$dir/plain.csv" >/dev/null 2>&1
if python3 "$tool" --engine-settings "$dir/settings.txt" --fit "$dir/plain.csv" >"$dir/plain.txt" 2>&1; then echo "a CSV without features was accepted"; exit 1; fi
grep -q "record_flag_features=true" "$dir/plain.txt" || { cat "$dir/plain.txt"; exit 1; }
# The fit learns from the rows whose verdict the score decides: failures that only the axis checks caught
# (reason ambiguous_along_axis) or that sit below the floor are not its to learn, so a set whose failures are
# all such has none to fit (--all-rows fits on them anyway).
python3 - "$dir/others.csv" <<'PY'
import csv, sys
with open(sys.argv[1], "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["id", "success", "confident", "uncertain_reason", "diagnostics"])
    for i in range(40):
        fail = i % 4 == 0
        a = 0.62 if fail else 0.9 - 0.002 * i
        reason = "ambiguous_along_axis" if fail and i % 8 == 0 else ("prior_disagrees" if fail else "")
        if fail and i % 8 != 0:
            a = 0.45  # below the floor
        d = "flag_agreement=%g;flag_turned=%g;flag_slid=%g;flag_rival=0;flag_fitness=0.5;flag_log_yaw_vif=0.1" % (
            a, a * 0.9, a * (1.1 if fail else 0.9))
        w.writerow(["s%d" % i, 0 if fail else 1, 0 if fail else 1, reason, d])
PY
if python3 "$tool" --knot 0.97 --floor 0.5 --rescued-margin 1 --fit "$dir/others.csv" --iterations 50 >"$dir/others.txt" 2>&1; then
  echo "failures the score does not decide were fitted on"; cat "$dir/others.txt"; exit 1
fi
grep -q "need both failures and successes" "$dir/others.txt" || { cat "$dir/others.txt"; exit 1; }
python3 "$tool" --knot 0.97 --floor 0.5 --rescued-margin 1 --fit "$dir/others.csv" --iterations 50 --all-rows >"$dir/others_all.txt" 2>&1 \
  || { cat "$dir/others_all.txt"; exit 1; }
# A pose the scaled rescue found is confident only below -flag_rescued_margin, never where it is negative:
# constant scores (every weight 0) of -2 and -0.5 against a margin of 1, one plain and one rescued row, both
# confident in the CSV.
python3 - "$dir/rescued.csv" <<'PY'
import csv, sys
with open(sys.argv[1], "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["id", "success", "confident", "uncertain_reason", "diagnostics"])
    d = "flag_agreement=0.9;flag_turned=0.8;flag_slid=0.8;flag_rival=0;flag_fitness=0.5;flag_log_yaw_vif=0.1"
    w.writerow(["plain", 1, 1, "", d])
    w.writerow(["rescued", 1, 1, "", d + ";scale_rescued=2"])
PY
# A row the coverage or the facing check vetoed after the score passed it is not confident, and the script says
# so too.
python3 - "$dir/vetoed.csv" <<'PY'
import csv, sys
with open(sys.argv[1], "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["id", "success", "confident", "uncertain_reason", "diagnostics"])
    d = "flag_agreement=0.9;flag_turned=0.8;flag_slid=0.8;flag_rival=0;flag_fitness=0.5;flag_log_yaw_vif=0.1"
    w.writerow(["vetoed", 1, 0, "prior_disagrees", d + ";facing_vetoed=1"])
    w.writerow(["vetoed_coverage", 1, 0, "prior_disagrees", d + ";coverage_vetoed=1"])
PY
python3 "$tool" --knot 0.97 --floor 0.5 --rescued-margin 1 --weights="-2,0,0,0,0,0,0,0" --check "$dir/vetoed.csv" \
  --expect-same >"$dir/vetoed.txt" 2>&1 || { echo "a row a check vetoed was scored confident"; cat "$dir/vetoed.txt"; exit 1; }
same() {  # BIAS MARGIN: the script's decisions on rescued.csv equal the CSV's
  python3 "$tool" --knot 0.97 --floor 0.5 --rescued-margin "$2" --weights="$1,0,0,0,0,0,0,0" \
    --check "$dir/rescued.csv" --expect-same >"$dir/rescued.txt" 2>&1
}
same -2 1 || { echo "a rescued pose scored below -margin was not confident"; cat "$dir/rescued.txt"; exit 1; }
if same -0.5 1; then echo "a rescued pose scored above -margin was confident"; exit 1; fi
if same -2 -1; then echo "a rescued pose was confident under a negative margin"; exit 1; fi
echo "fit_flag: the engine's flag reproduced on $(($(wc -l < "$dir/f.csv") - 1)) rows"
