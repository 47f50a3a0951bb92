#!/usr/bin/env bash
# The scaling curve (issue 15, target 6): wall time, CPU time and peak memory of
# `hamilton estimate` for each method against the length of the record.
#
# For every span it simulates the built-in `full-day` scenario (24 h nadir pointing, gyro 10 Hz,
# one tracker at 1 Hz, at most 5 stars) with its duration set to the span, into a temporary
# directory, runs each method on it under /usr/bin/time -v, and deletes the data before the next
# span (7 d of CSV is ~1.7 GB). The simulation itself is not timed.
#
# Usage: scripts/scaling.sh [-b BUILD_DIR] [-o CSV] [-s "SPANS_S"] [-m "METHODS"] [-r REPEATS] [-t TMPDIR]
#   -b  build tree holding bin/hamilton (default: build-rel)
#   -o  CSV to write (default: scaling.csv); columns span_s,method,wall_s,cpu_s,max_rss_kb
#   -s  spans in seconds (default: 1 h, 6 h, 1 d, 3 d, 7 d)
#   -m  methods (default: "mekf smoother batch")
#   -r  runs per (span, method); every run is one CSV row (default 1)
#   -t  where the temporary data go (default: $TMPDIR or /tmp)
# Then: build-rel/bin/scaling_plot scaling.csv docs/scaling.svg  (fits the exponents, draws the plot)
#
# Wall time is what the targets are about, but on a shared machine (or under `nice -n 19` while
# others build) it measures the wait for a core: compare cpu_s (user + sys) there, which load
# does not inflate, and plot with `scaling_plot --no-wall`. Peak memory is unaffected by load.
#
# A run that fails (out of memory, time limit, error) is reported on stderr and written with
# empty wall_s/cpu_s/max_rss_kb and its exit status in the last column, so that the CSV says it.
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
build="$root/build-rel"
out="scaling.csv"
spans="3600 21600 86400 259200 604800"
methods="mekf smoother batch"
repeats=1
tmp_root="${TMPDIR:-/tmp}"
while getopts "b:o:s:m:r:t:h" opt; do
  case "$opt" in
    b) build=$(cd "$OPTARG" && pwd) ;;
    o) out="$OPTARG" ;;
    s) spans="$OPTARG" ;;
    m) methods="$OPTARG" ;;
    r) repeats="$OPTARG" ;;
    t) tmp_root="$OPTARG" ;;
    h) sed -n '2,20p' "$0"; exit 0 ;;
    *) exit 2 ;;
  esac
done
hamilton="$build/bin/hamilton"
[[ -x "$hamilton" ]] || { echo "scaling.sh: error: no $hamilton (build it first)" >&2; exit 2; }
[[ -x /usr/bin/time ]] || { echo "scaling.sh: error: /usr/bin/time is needed (apt-get install time)" >&2; exit 2; }
catalog="${HAMILTON_CATALOG:-$root/data/catalog/stars.dat}"
[[ -f "$catalog" ]] || catalog="/work/main/data/catalog/stars.dat"
[[ -f "$catalog" ]] || { echo "scaling.sh: error: no star catalog (set HAMILTON_CATALOG)" >&2; exit 2; }

work=$(mktemp -d "$tmp_root/hamilton-scaling.XXXXXX")
trap 'rm -rf "$work"' EXIT
partial="$work/result.csv"
echo "span_s,method,wall_s,cpu_s,max_rss_kb,exit_status" >"$partial"

# The full-day scenario with another duration: the printed scenario is the exact JSON that
# `hamilton simulate FILE` reads back.
"$hamilton" simulate full-day --print-scenario >"$work/full-day.json"
grep -q '"duration": 86400.0,' "$work/full-day.json" ||
  { echo "scaling.sh: error: the full-day scenario no longer has \"duration\": 86400.0" >&2; exit 1; }

for span in $spans; do
  data="$work/data-$span"
  sed -e "s/\"duration\": 86400.0,/\"duration\": $span.0,/" -e "s/\"name\": \"full-day\"/\"name\": \"scaling-$span\"/" \
    "$work/full-day.json" >"$work/scenario-$span.json"
  echo "scaling.sh: simulating $span s" >&2
  "$hamilton" simulate "$work/scenario-$span.json" --out "$data" --seed 1 --catalog "$catalog" >/dev/null
  echo "scaling.sh: $(du -sh "$data" | cut -f1) of data" >&2
  for method in $methods; do
    for ((r = 0; r < repeats; ++r)); do
      log="$work/time.log"
      status=0
      /usr/bin/time -v -o "$log" "$hamilton" estimate "$data" --method "$method" --quiet --accept-poor-fit \
        --out "$work/estimate.csv" || status=$?
      if [[ $status -eq 0 ]]; then
        wall=$(awk -F': ' '/Elapsed \(wall clock\)/ {n = split($2, p, ":"); s = 0; for (i = 1; i <= n; ++i) s = s * 60 + p[i]; print s}' "$log")
        user=$(awk -F': ' '/User time \(seconds\)/ {print $2}' "$log")
        sys=$(awk -F': ' '/System time \(seconds\)/ {print $2}' "$log")
        cpu=$(awk -v u="$user" -v s="$sys" 'BEGIN {printf "%.2f", u + s}')
        rss=$(awk -F': ' '/Maximum resident set size/ {print $2}' "$log")
        echo "scaling.sh: $span s $method: wall $wall s, cpu $cpu s, max RSS $rss kB" >&2
        echo "$span,$method,$wall,$cpu,$rss,0" >>"$partial"
      else
        echo "scaling.sh: $span s $method FAILED (exit status $status)" >&2
        tail -n 5 "$log" >&2 || true
        echo "$span,$method,,,,$status" >>"$partial"
      fi
      rm -f "$work/estimate.csv"
    done
  done
  rm -rf "$data"
done
mv "$partial" "$out"
echo "scaling.sh: wrote $out" >&2
