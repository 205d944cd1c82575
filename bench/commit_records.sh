#!/usr/bin/env bash
# Copy a running study's finished records into a tracked folder and commit them, every few minutes, so
# that no finished run is lost if work stops. Commits only that folder (git commit --only).
#
#     bench/commit_records.sh RESULTS_DIR TRACKED_DIR [INTERVAL_S]
#     bench/commit_records.sh /work/study/runs/study-converged eval/converged/records 600
set -uo pipefail
results=$1
tracked=$2
interval=${3:-600}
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
    if [ "$new" -gt 0 ]; then
        for attempt in 1 2 3 4 5; do
            git add -- "$tracked" && git commit -q -m "$(basename "$(dirname "$tracked")"): $new new or updated run record(s) ($(ls "$tracked" | wc -l) in all)" --only -- "$tracked" && break
            sleep 5
        done
    fi
    sleep "$interval"
done
