#!/usr/bin/env bash
# Copy a running study's finished records into a tracked folder and commit them, every few minutes, so
# that no finished run is lost if work stops, with the runs' training times beside it (train_times.csv,
# from bench/train_times.py) and, for a published study (study.json beside the records), its leaderboard
# and figures reported again from them, and, given a REPORT, that report's study tables rewritten from the
# leaderboard (bench/report_tables.py, with the spec eval/<study>.toml). Commits only those (git commit
# --only); needs the project's python.
#
#     bench/commit_records.sh RESULTS_DIR TRACKED_DIR [INTERVAL_S] [REPORT]
#     bench/commit_records.sh /work/study/runs/study-converged eval/converged/records 600 eval/REPORT.md
set -uo pipefail
results=$1
tracked=$2
interval=${3:-600}
report=${4:-}
cd "$(dirname "$0")/.."
mkdir -p "$tracked"
while true; do
    new=0
    for f in "$results"/records/*.json; do
        [ -e "$f" ] || continue
        case "$f" in *.failed.json) continue ;; esac
        name=$(basename "$f")
        # new records, and records a resumed study rewrote (an older directory's gain their environment)
        if ! cmp -s "$f" "$tracked/$name"; then cp "$f" "$tracked/$name.tmp" && mv "$tracked/$name.tmp" "$tracked/$name"; new=$((new + 1)); fi
    done
    # a spec amended in the results directory (sbdata study run --amend): the published marker follows it
    study=$(dirname "$tracked")
    if [ -f "$study/study.json" ] && ! cmp -s "$results/study.json" "$study/study.json"; then
        cp "$results/study.json" "$study/study.json.tmp" && mv "$study/study.json.tmp" "$study/study.json"
        new=$((new + 1))
    fi
    if [ "$new" -gt 0 ]; then
        # each finished run's training time, summed over every process it ran in (bench/train_times.py)
        times="$(dirname "$tracked")/train_times.csv"
        python bench/train_times.py "$results" "$times" || times=$tracked
        # a published study (study.json beside the records): its leaderboard and figures follow its records
        board=()
        if [ -f "$study/study.json" ] && python -m sbdata.cli study report "$study" --out "$study" > /dev/null; then
            board=("$study/study.json" "$study/leaderboard.json" "$study/leaderboard.md" "$study/figures")
            if [ -n "$report" ] && python bench/report_tables.py "$study" "$study.toml" "$report" > /dev/null; then
                board+=("$report")
            fi
        fi
        for attempt in 1 2 3 4 5; do
            git add -- "$tracked" "$times" "${board[@]}" && git commit -q -m "$(basename "$study"): $new new or updated run record(s) ($(ls "$tracked" | wc -l) in all)${board:+, leaderboard and figures}" --only -- "$tracked" "$times" "${board[@]}" && break
            sleep 5
        done
    fi
    sleep "$interval"
done
