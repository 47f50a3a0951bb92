add_test(NAME cli.help COMMAND hamilton_cli --help)
add_test(NAME cli.no_subcommand_is_usage_error COMMAND hamilton_cli)
set_tests_properties(cli.no_subcommand_is_usage_error PROPERTIES WILL_FAIL TRUE)

# hamilton_cli_test(NAME EXIT_CODE REGEX SUBCOMMAND ARGS...): runs `hamilton SUBCOMMAND ARGS...` and
# passes when the exit code is EXIT_CODE and the combined stdout+stderr has a line matching the
# extended REGEX.
function(hamilton_cli_test name code regex subcommand)
  add_test(NAME ${name}
           COMMAND sh -c "re=$1
code=$2
shift 2
out=$(\"$@\" 2>&1)
rc=$?
printf '%s\\n' \"$out\"
test \"$rc\" -eq \"$code\" && printf '%s\\n' \"$out\" | grep -Eq -e \"$re\""
                   ${name} "${regex}" ${code} $<TARGET_FILE:hamilton_cli> ${subcommand} ${ARGN})
endfunction()

# --- hamilton point -------------------------------------------------------------------------
function(hamilton_point_test name code regex)
  hamilton_cli_test(${name} ${code} "${regex}" point ${ARGN})
endfunction()
# Known answers, by hand: the default gimbal (az about x, then el about y, boresight z, identity
# mounting) points at R_x(az) R_y(el) e_z = (sin el, -sin az cos el, cos az cos el); for az = 30 deg,
# el = 20 deg that is (0.34202014, -0.46984631, 0.81379768), and the other branch is (az+180, 180-el).
set(HAMILTON_POINT_D30_20 0.3420201433256687,-0.46984631039295416,0.8137976813493738)
hamilton_point_test(cli.point.help 0 "hamilton point --attitude 0,0,0,1 --target" --help)
hamilton_point_test(cli.point.eci_known_answer 0 "^solution 1: az_deg = 30\\.000000, el_deg = 20\\.000000$"
                    --attitude 0,0,0,1 --target ${HAMILTON_POINT_D30_20})
hamilton_point_test(cli.point.eci_known_answer_json 0
                    "\"az_deg\": 30\\.000000000, \"el_deg\": 20\\.000000000, \"within_limits\": true[}], [{]\"az_deg\": -150\\.000000000, \"el_deg\": 160\\.000000000"
                    --attitude 0,0,0,1 --target ${HAMILTON_POINT_D30_20} --json)
# Attitude 90 deg about z: q_ECI_B maps body to ECI, so the same body direction is (-d_y, d_x, d_z) in ECI.
hamilton_point_test(cli.point.attitude_known_answer 0 "^solution 1: az_deg = 30\\.000000, el_deg = 20\\.000000$"
                    --attitude 0,0,0.7071067811865476,0.7071067811865476
                    --target 0.46984631039295416,0.3420201433256687,0.8137976813493738)
# The deck's mounting Q_P90 * Q_Y180: ABF x, y, z are body z, -y, x, so d_ABF is (d_z, -d_y, d_x) in the body.
hamilton_point_test(cli.point.deck_mount_known_answer 0 "^solution 1: az_deg = 30\\.000000, el_deg = 20\\.000000$"
                    --attitude 0,0,0,1 --deck-mount --target 0.8137976813493738,0.46984631039295416,0.3420201433256687)
# Positions: the line of sight is target - observer = 5e5 m along the 30/20 direction.
hamilton_point_test(cli.point.observer_known_answer 0 "^solution 1: az_deg = 30\\.000000, el_deg = 20\\.000000$"
                    --attitude 0,0,0,1 --target 7171010.071662834,-234923.15519647708,406898.8406746869
                    --observer 7000000,0,0)
# ECR: with az about z, el about -y and boresight x, az is the right ascension. The Greenwich meridian
# (ECR x) lies at the Earth rotation angle, 2pi(0.7790572732640 + 1.00273781191135448 (JD_UT1 - 2451545))
# = 177.20547 deg at 2026-03-20T00:00:00 UT1, up to ~0.3 arcsec of second-order pole tilt.
hamilton_point_test(cli.point.ecr_greenwich_is_era 0 "^solution 1: az_deg = 177\\.205[3-6][0-9]*, el_deg = 0\\.14"
                    --attitude 0,0,0,1 --frame ecr --time 2026-03-20T00:00:00Z --target 1,0,0
                    --az-axis 0,0,1 --el-axis 0,-1,0 --boresight 1,0,0)
# ECR pole = the CIP: IAU 2006 X = 2004.19 arcsec/century * 0.2621 century = 525 arcsec = 0.1459 deg,
# plus nutation (< 7 arcsec in X, < 10 arcsec in Y), so el = asin(X) in 0.144..0.148 deg and |az| < 0.004 deg.
hamilton_point_test(cli.point.ecr_pole_json 0 "\"az_deg\": -?0\\.00[0-3][0-9]*, \"el_deg\": 0\\.14[4-7][0-9]*,"
                    --attitude 0,0,0,1 --frame ecr --time 2026-03-20T00:00:00Z --target 0,0,1 --json)
# Error paths: 2 for bad usage, 1 for bad values and unreachable targets.
hamilton_point_test(cli.point.ecr_needs_time 2 "hamilton point: error: --frame ecr needs --time"
                    --attitude 0,0,0,1 --frame ecr --target 1,0,0)
hamilton_point_test(cli.point.missing_target 2 "--target is required" --attitude 0,0,0,1)
hamilton_point_test(cli.point.attitude_wrong_count 2 "--attitude" --attitude 0,0,1 --target 1,0,0)
hamilton_point_test(cli.point.target_not_a_number 2 "Could not convert" --attitude 0,0,0,1 --target a,0,0)
hamilton_point_test(cli.point.bad_frame 2 "--frame" --attitude 0,0,0,1 --target 1,0,0 --frame j2000)
hamilton_point_test(cli.point.mount_and_deck_mount 2 "excludes" --attitude 0,0,0,1 --target 1,0,0
                    --mount 0,0,0,1 --deck-mount)
hamilton_point_test(cli.point.attitude_not_unit 1 "hamilton point: error: --attitude: .*unit quaternion"
                    --attitude 0,0,0,1.1 --target 1,0,0)
hamilton_point_test(cli.point.target_not_finite 1 "hamilton point: error: --target: every component must be finite"
                    --attitude 0,0,0,1 --target nan,0,0)
hamilton_point_test(cli.point.target_zero 1 "hamilton point: error: --target" --attitude 0,0,0,1 --target 0,0,0)
hamilton_point_test(cli.point.not_a_leap_second 1 "hamilton point: error: invalid UTC time .*leap second"
                    --attitude 0,0,0,1 --frame ecr --time 2017-12-31T23:59:60Z --target 1,0,0)
hamilton_point_test(cli.point.malformed_time 1 "hamilton point: error: invalid UTC time"
                    --attitude 0,0,0,1 --frame ecr --time 2026-03-20T00:00:00 --target 1,0,0)
hamilton_point_test(cli.point.dut1_too_large 1 "hamilton point: error: DUT1"
                    --attitude 0,0,0,1 --frame ecr --time 2026-03-20T00:00:00Z --target 1,0,0 --dut1 1.5)
# Boresight 45 deg from the elevation axis sweeps 45..135 deg from the azimuth axis; the target is 20 deg away.
hamilton_point_test(cli.point.unreachable 1 "hamilton point: error: the target is out of this gimbal's reach"
                    --attitude 0,0,0,1 --target 0.9396926208,0.3420201433,0 --boresight 0,1,1)
hamilton_point_test(cli.point.outside_limits 1 "hamilton point: error: neither solution is within the gimbal limits"
                    --attitude 0,0,0,1 --target ${HAMILTON_POINT_D30_20} --az-limits-deg 40,90)
hamilton_point_test(cli.point.degenerate_gimbal 1 "hamilton point: error: .*parallel"
                    --attitude 0,0,0,1 --target 1,0,0 --az-axis 0,1,0)

# --- hamilton simulate ----------------------------------------------------------------------
function(hamilton_simulate_test name code regex)
  hamilton_cli_test(${name} ${code} "${regex}" simulate ${ARGN})
endfunction()
set(HAMILTON_SIM_DIR ${CMAKE_CURRENT_BINARY_DIR}/simulate)
file(MAKE_DIRECTORY ${HAMILTON_SIM_DIR})
file(WRITE ${HAMILTON_SIM_DIR}/bad.json "{\n  \"name\": \"bad\",\n  \"duraton\": 60,\n  \"star_trackers\": [{\"id\": \"a\"}]\n}\n")
hamilton_simulate_test(cli.simulate.help 0 "hamilton simulate default --out" --help)
hamilton_simulate_test(cli.simulate.list 0 "^nadir-leo +one orbit" --list)
# The default: 600 s at 10 Hz is 6001 gyro rows; 2 trackers at 1 Hz (offset 0.5 s) are 601 + 600 exposures.
hamilton_simulate_test(cli.simulate.default 0 "^stars +1201 exposures, 12010 stars"
                       default --out ${HAMILTON_SIM_DIR}/default --seed 7)
hamilton_simulate_test(cli.simulate.unknown_name 2 "unknown scenario 'nosuch'" nosuch --out ${HAMILTON_SIM_DIR}/x)
hamilton_simulate_test(cli.simulate.missing_file 1 "nosuch\\.json: file not found" ${HAMILTON_SIM_DIR}/nosuch.json
                       --out ${HAMILTON_SIM_DIR}/x)
hamilton_simulate_test(cli.simulate.bad_json 1 "bad\\.json:3: duraton: unknown key" ${HAMILTON_SIM_DIR}/bad.json
                       --out ${HAMILTON_SIM_DIR}/x)
hamilton_simulate_test(cli.simulate.missing_out 2 "--out DIR is required" default)
hamilton_simulate_test(cli.simulate.bad_seed 2 "--seed" default --out ${HAMILTON_SIM_DIR}/x --seed abc)
# A seed is exactly the decimal number written: -1 used to become 2^64-1, and out-of-range values saturated.
hamilton_simulate_test(cli.simulate.negative_seed 2 "--seed: must be a decimal integer from 0 to 2\\^64-1" default
                       --out ${HAMILTON_SIM_DIR}/x --seed -1)
hamilton_simulate_test(cli.simulate.seed_out_of_range 2 "--seed: must be a decimal integer" default
                       --out ${HAMILTON_SIM_DIR}/x --seed 18446744073709551616)
hamilton_simulate_test(cli.simulate.hex_seed 2 "--seed: must be a decimal integer" default
                       --out ${HAMILTON_SIM_DIR}/x --seed 0x10)
# Same seed, same bytes; a scenario printed as JSON is accepted back (its values agree with the
# built-in's to rounding: degrees in the file).
add_test(NAME cli.simulate.deterministic_and_json_round_trip
         COMMAND sh -c "set -e
h=$1; d=$2
\"$h\" simulate slew --out \"$d/a\" --seed 11 >/dev/null
\"$h\" simulate slew --out \"$d/b\" --seed 11 >/dev/null
\"$h\" simulate slew --print-scenario > \"$d/slew.json\"
\"$h\" simulate \"$d/slew.json\" --out \"$d/c\" --seed 11 >/dev/null
for f in gyro.csv stars.csv truth.csv false_stars.csv outages.csv dataset.json; do
  cmp \"$d/a/$f\" \"$d/b/$f\"
done
test \"$(wc -l < \"$d/a/gyro.csv\")\" -eq \"$(wc -l < \"$d/c/gyro.csv\")\""
                 sh $<TARGET_FILE:hamilton_cli> ${HAMILTON_SIM_DIR}/rt)

# --- hamilton estimate (GoogleTest driving the program; see the file comment) -------------------
find_package(nlohmann_json 3.10 REQUIRED)
hamilton_add_test(test_cli_estimate test_cli_estimate.cpp LIBS hamilton::hamilton nlohmann_json::nlohmann_json)
target_compile_definitions(test_cli_estimate PRIVATE HAMILTON_CLI="$<TARGET_FILE:hamilton_cli>")
add_dependencies(test_cli_estimate hamilton_cli)

# `hamilton evaluate --plot`: the four plots of one run, listed in the JSON and written as
# well-formed SVG (checked by xmllint when the machine has it); --residuals without --plot is usage.
add_test(NAME cli.evaluate.plots
         COMMAND sh -c "set -e
h=$1; d=$2
rm -rf \"$d\"
\"$h\" simulate default --seed 5 --out \"$d/ds\" >/dev/null
\"$h\" estimate \"$d/ds\" --method mekf --out \"$d/run.csv\" --residuals \"$d/res.csv\" --quiet
\"$h\" evaluate \"$d/ds\" \"$d/run.csv\" --plot \"$d/plots\" --residuals \"$d/res.csv\" --json > \"$d/eval.json\"
grep -q '\"plots_skipped\": \\[\\]' \"$d/eval.json\"
for f in attitude-error bias residuals nees; do
  grep -q \"plots/run-$f.svg\" \"$d/eval.json\"
  test -s \"$d/plots/run-$f.svg\"
  if command -v xmllint >/dev/null 2>&1; then xmllint --noout \"$d/plots/run-$f.svg\"; fi
done
\"$h\" evaluate \"$d/ds\" \"$d/run.csv\" --plot \"$d/plots2\" | grep -q '^plot skipped .*run-residuals.svg'
set +e
\"$h\" evaluate \"$d/ds\" \"$d/run.csv\" --residuals \"$d/res.csv\" >/dev/null 2>&1
test $? -eq 2"
                 sh $<TARGET_FILE:hamilton_cli> ${CMAKE_CURRENT_BINARY_DIR}/evaluate_plots)

# Hostile paths (FIFOs, a private character device when root, symbolic links, outputs that are
# inputs, --out -, a missing --residuals directory, stale temporaries): tests/cli/file_abuse.sh.
add_test(NAME cli.file_abuse
         COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/file_abuse.sh $<TARGET_FILE:hamilton_cli>
                 ${CMAKE_CURRENT_BINARY_DIR}/file_abuse)
set_tests_properties(cli.file_abuse PROPERTIES TIMEOUT 600)
hamilton_add_test(test_cli_calibration test_cli_calibration.cpp LIBS hamilton::hamilton nlohmann_json::nlohmann_json)
target_compile_definitions(test_cli_calibration PRIVATE HAMILTON_CLI="$<TARGET_FILE:hamilton_cli>")
add_dependencies(test_cli_calibration hamilton_cli)
hamilton_add_test(test_cli_attitudes test_cli_attitudes.cpp LIBS hamilton::hamilton nlohmann_json::nlohmann_json)
target_compile_definitions(test_cli_attitudes PRIVATE HAMILTON_CLI="$<TARGET_FILE:hamilton_cli>")
add_dependencies(test_cli_attitudes hamilton_cli)

# `hamilton import`: the example exports to datasets, bad input refused with nothing written.
hamilton_add_test(test_cli_import test_cli_import.cpp LIBS hamilton::hamilton nlohmann_json::nlohmann_json)
target_compile_definitions(test_cli_import PRIVATE HAMILTON_CLI="$<TARGET_FILE:hamilton_cli>"
                           HAMILTON_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/data/examples/import")
add_dependencies(test_cli_import hamilton_cli)
