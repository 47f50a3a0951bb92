#!/bin/sh
# The program against hostile paths (issue 12, "Files"), in a private directory: FIFOs and a private
# character device (mknod with /dev/null's numbers, root only; the system's /dev is never
# written), symbolic links (to a file, dangling, a chain), mode-600 files, an output that is an
# input (by hard link and by symbolic link), `--out -`, a --residuals directory that does not exist,
# non-regular inputs, stale temporaries. Checks exit codes, messages, that nothing was destroyed
# (checksums, test -p / -c / -L) and that no temporary is left. Every call runs under `timeout 20`,
# so a hang fails instead of hanging.
#
# Usage: file_abuse.sh HAMILTON WORKDIR   (WORKDIR is emptied first)
set -u
h=$1
w=$2
rm -rf "$w"
mkdir -p "$w"
failures=0

fail() {
  echo "FAIL: $*" >&2
  failures=$((failures + 1))
}

# expect CODE REGEX ARGS...: runs `hamilton ARGS...`; the exit code must be CODE and, unless REGEX
# is empty, the combined output must have a line matching the extended REGEX.
expect() {
  code=$1
  re=$2
  shift 2
  out=$(timeout 20 "$h" "$@" 2>&1)
  rc=$?
  if [ "$rc" -ne "$code" ]; then
    fail "exit $rc, expected $code: hamilton $*"
    printf '%s\n' "$out" | tail -5 >&2
  elif [ -n "$re" ] && ! printf '%s\n' "$out" | grep -Eq -e "$re"; then
    fail "no line matching '$re': hamilton $*"
    printf '%s\n' "$out" | tail -5 >&2
  fi
}

same() { cmp -s "$1" "$2" || fail "$1 and $2 differ"; }
mode_of() { stat -c %a "$1"; }
snapshot() { (cd "$1" && cksum ./* | sort) > "$2"; }
unchanged() {
  snapshot "$1" "$w/now.sum"
  cmp -s "$2" "$w/now.sum" || fail "$1 changed ($3)"
}

# A short dataset (60 s of the default scenario) keeps every estimate to a fraction of a second.
timeout 20 "$h" simulate default --print-scenario | sed 's/"duration": *[0-9.e+]*/"duration": 60/' > "$w/short.json"
grep -q '"duration": 60' "$w/short.json" || fail "could not shorten the scenario"
expect 0 "" simulate "$w/short.json" --out "$w/ds" --seed 3
snapshot "$w/ds" "$w/ds.sum"
expect 0 "" estimate "$w/ds" --out "$w/mekf.csv" --quiet
expect 0 "" estimate "$w/ds" --method smoother --out "$w/smoother.csv" --quiet
test -s "$w/mekf.csv" || fail "no baseline estimate"

# --- outputs: FIFO, character device, stdout ----------------------------------------------------
mkfifo "$w/out.fifo"
timeout 20 cat "$w/out.fifo" > "$w/fifo.copy" &
reader=$!
expect 0 "" estimate "$w/ds" --out "$w/out.fifo" --quiet
wait "$reader"
test -p "$w/out.fifo" || fail "the FIFO was replaced"
same "$w/fifo.copy" "$w/mekf.csv"

if [ "$(id -u)" -eq 0 ]; then
  mknod "$w/null" c 1 3
  expect 0 "" estimate "$w/ds" --out "$w/null" --residuals "$w/null" --quiet
  test -c "$w/null" || fail "the character device was replaced"
  ln -s null "$w/to-null"
  expect 0 "" estimate "$w/ds" --out "$w/to-null" --quiet
  test -c "$w/null" && test -L "$w/to-null" || fail "the link to the device was replaced"
  mknod "$w/chr-stars" c 1 3
else
  echo "not root: skipping the character-device cases"
fi

timeout 20 "$h" estimate "$w/ds" --out - > "$w/stdout.csv" 2> "$w/stderr.txt"
rc=$?
[ "$rc" -eq 0 ] || fail "--out - exited $rc"
same "$w/stdout.csv" "$w/mekf.csv"
expect 2 "--out - and --json" estimate "$w/ds" --out - --json
expect 2 "--out - and --residuals -" estimate "$w/ds" --out - --residuals -
timeout 20 "$h" estimate "$w/ds" --out "$w/with-res.csv" --residuals - > "$w/res-stdout.csv" 2> "$w/stderr.txt"
rc=$?
[ "$rc" -eq 0 ] || fail "--residuals - exited $rc"
head -1 "$w/res-stdout.csv" | grep -q '^t,tracker,index,star_id,res_x' || fail "--residuals - did not write the residual log to stdout"
grep -q ' rows; ' "$w/res-stdout.csv" && fail "the summary went into the residual log on stdout"
same "$w/with-res.csv" "$w/mekf.csv"

# --- outputs: symbolic links and modes -----------------------------------------------------------
cp "$w/mekf.csv" "$w/real.csv"
chmod 600 "$w/real.csv"
ln -s real.csv "$w/link.csv"
ln -s link.csv "$w/chain.csv"
expect 0 "" estimate "$w/ds" --method smoother --out "$w/chain.csv" --quiet
test -L "$w/chain.csv" && test -L "$w/link.csv" && test -f "$w/real.csv" || fail "a link in the chain was replaced"
same "$w/real.csv" "$w/smoother.csv"
[ "$(mode_of "$w/real.csv")" = 600 ] || fail "mode 600 became $(mode_of "$w/real.csv")"
ln -s made.csv "$w/dangling.csv"
expect 0 "" estimate "$w/ds" --out "$w/dangling.csv" --quiet
test -L "$w/dangling.csv" || fail "the dangling link was replaced"
same "$w/made.csv" "$w/mekf.csv"
mkdir "$w/adir"
expect 2 "is a directory" estimate "$w/ds" --out "$w/adir"
ln -s adir "$w/to-dir"
expect 2 "is a directory" estimate "$w/ds" --out "$w/mekf.csv" --residuals "$w/to-dir"

# --- an output that is an input, or another output ---------------------------------------------
ln "$w/ds/gyro.csv" "$w/hard.csv"
ln -s ds/stars.csv "$w/soft.csv"
expect 2 "is the same file as the gyro file" estimate "$w/ds" --out "$w/hard.csv"
expect 2 "is the same file as the stars file" estimate "$w/ds" --out "$w/soft.csv"
expect 2 "same file as the dataset.json" estimate "$w/ds" --out "$w/ds/dataset.json"
expect 2 "--residuals .* is the same file as the truth file" estimate "$w/ds" --out "$w/x.csv" --residuals "$w/ds/truth.csv"
expect 2 "--residuals .* is the same file as --out" estimate "$w/ds" --out "$w/r.csv" --residuals "$w/./r.csv"
printf '%s\n' "$w/ds" > "$w/list.txt"
expect 2 "same file as --manifest" estimate --manifest "$w/list.txt" --out "$w/list.txt"
mkdir "$w/plots"
printf 'not a plot\n' > "$w/plots/mekf-nees.svg"
expect 2 "the plot .*mekf-nees.svg' is the same file as --residuals" evaluate "$w/ds" "$w/mekf.csv" --plot "$w/plots" --residuals "$w/plots/mekf-nees.svg"
grep -q 'not a plot' "$w/plots/mekf-nees.svg" || fail "evaluate overwrote its --residuals input"
test ! -e "$w/x.csv" && test ! -e "$w/r.csv" || fail "a refused run wrote an output"
same "$w/hard.csv" "$w/ds/gyro.csv"
unchanged "$w/ds" "$w/ds.sum" "outputs that are inputs"

# --- all or nothing: a --residuals directory that does not exist --------------------------------
cp "$w/smoother.csv" "$w/keep.csv"
cp "$w/keep.csv" "$w/keep.orig"
expect 1 "nodir/res.csv" estimate "$w/ds" --out "$w/keep.csv" --residuals "$w/nodir/res.csv"
same "$w/keep.csv" "$w/keep.orig"
expect 1 "nodir/res.csv" estimate "$w/ds" --out "$w/new-est.csv" --residuals "$w/nodir/res.csv"
test ! -e "$w/new-est.csv" || fail "the estimate was published although --residuals failed"

# --- inputs that are not regular files ----------------------------------------------------------
cp -r "$w/ds" "$w/ds-fifo"
rm "$w/ds-fifo/gyro.csv"
mkfifo "$w/ds-fifo/gyro.csv"
expect 1 '"gyro.csv" in .* is a FIFO, not a regular file' estimate "$w/ds-fifo" --out "$w/y.csv"
cp -r "$w/ds" "$w/ds-dir"
rm "$w/ds-dir/stars.csv"
mkdir "$w/ds-dir/stars.csv"
expect 1 '"stars.csv" in .* is a directory, not a regular file' estimate "$w/ds-dir" --out "$w/y.csv"
cp -r "$w/ds" "$w/ds-json"
rm "$w/ds-json/dataset.json"
mkfifo "$w/ds-json/dataset.json"
expect 1 "dataset.json: is a FIFO, not a regular file" estimate "$w/ds-json" --out "$w/y.csv"
expect 1 "dataset.json: is a FIFO, not a regular file" evaluate "$w/ds-json" "$w/mekf.csv"
mkfifo "$w/list.fifo"
expect 1 "list.fifo: is a FIFO, not a regular file" estimate --manifest "$w/list.fifo" --out-dir "$w/od"
mkfifo "$w/est.fifo"
expect 1 "est.fifo: is a FIFO, not a regular file" evaluate "$w/ds" "$w/est.fifo"
mkfifo "$w/scenario.fifo"
expect 1 "scenario.fifo: is a FIFO, not a regular file" simulate "$w/scenario.fifo" --out "$w/s2"
if [ -c "$w/chr-stars" 2>/dev/null ]; then
  cp -r "$w/ds" "$w/ds-chr"
  rm "$w/ds-chr/stars.csv"
  mv "$w/chr-stars" "$w/ds-chr/stars.csv"
  expect 1 '"stars.csv" in .* is a character device, not a regular file' estimate "$w/ds-chr" --out "$w/y.csv"
  test -c "$w/ds-chr/stars.csv" || fail "the device input was replaced"
fi
test ! -e "$w/y.csv" || fail "a run with a bad input wrote an output"
test -p "$w/ds-fifo/gyro.csv" && test -p "$w/ds-json/dataset.json" && test -p "$w/list.fifo" || fail "a FIFO input was replaced"

# --- simulate into its own directory, and into a directory holding a FIFO ----------------------
expect 0 "" simulate "$w/short.json" --out "$w/ds" --seed 3
unchanged "$w/ds" "$w/ds.sum" "the same simulation again"
expect 2 "gyro.csv' is a FIFO" simulate "$w/short.json" --out "$w/ds-fifo" --seed 3
test -p "$w/ds-fifo/gyro.csv" || fail "simulate replaced a FIFO"
expect 2 "is the same file as the scenario file" simulate "$w/ds/dataset.json" --out "$w/ds"
expect 2 "exists and is not a directory" simulate "$w/short.json" --out "$w/mekf.csv"

# --- temporaries: stale ones of dead processes are removed; long names work -------------------
sh -c 'exit 0' &
dead=$!
wait "$dead"
: > "$w/.mekf.csv.hmtmp-$dead-abc123"
: > "$w/.mekf.csv.hmtmp-$$-abc123"   # this script is alive: kept
: > "$w/.other.csv.hmtmp-$dead-abc123"  # another target: kept
expect 0 "" estimate "$w/ds" --out "$w/mekf.csv" --quiet
test ! -e "$w/.mekf.csv.hmtmp-$dead-abc123" || fail "a stale temporary was not removed"
test -e "$w/.mekf.csv.hmtmp-$$-abc123" && test -e "$w/.other.csv.hmtmp-$dead-abc123" || fail "a temporary not stale was removed"
rm -f "$w/.mekf.csv.hmtmp-$$-abc123" "$w/.other.csv.hmtmp-$dead-abc123"
long=$(printf '%0246d' 0).csv   # 250 bytes
expect 0 "" estimate "$w/ds" --out "$w/$long" --quiet
same "$w/$long" "$w/mekf.csv"

left=$(find "$w" -name '*.hmtmp-*' -o -name '*.tmp.*')
[ -z "$left" ] || fail "temporaries left behind: $left"

if [ "$failures" -ne 0 ]; then
  echo "$failures check(s) failed" >&2
  exit 1
fi
echo "all file-abuse checks passed"
