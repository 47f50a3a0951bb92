// hamilton — CCSDS Attitude Ephemeris Message (AEM), KVN text form: writer and reader for
// quaternion attitude ephemerides (CCSDS 504.0-B-1 "AEM 1.0" and 504.0-B-2 "AEM 2.0").
//
// Quaternion meaning (the point where files and code most often disagree; see docs/aem.md):
//   * The ADM quaternion "from frame A to frame B" is the rotation that carries the basis vectors
//     of A onto those of B; its attitude matrix maps A-components to B-components, X_B = M_BA X_A
//     (504.0-B-2 annex F2; 504.0-B-1 does not spell this out and is read the same way).
//   * In our convention that is exactly q_A_B (B relative to A): transform(q_A_B, v_A) = v_B and
//     rotate(q_A_B, v_B) = v_A. The components map one to one: Q1,Q2,Q3 = x,y,z and QC = w.
//     No sign flip and no algebra change is involved: the file stores a rotation, not a product
//     rule, and its matrix M_BA equals to_rotation_matrix(q_A_B)ᵀ.
//   * AEM 1.0 adds ATTITUDE_DIR: A2B means the data are the quaternion from A to B (q_A_B);
//     B2A means they are the quaternion from B to A (q_B_A = q_A_B*). AEM 1.0 QUATERNION_TYPE
//     says where QC sits (FIRST: QC Q1 Q2 Q3, LAST: Q1 Q2 Q3 QC). AEM 2.0 removed both keywords:
//     the direction is always A to B and the order always Q1 Q2 Q3 QC.
//   * Either frame may be the body. With REF_FRAME_A = inertial I and REF_FRAME_B = body B the
//     A2B quaternion is our q_I_B; with the roles swapped it is q_B_I = q_I_B*.
//
// Time: epochs are CCSDS ASCII time codes A (YYYY-MM-DDThh:mm:ss[.f…][Z]) or B
// (YYYY-DDDThh:mm:ss[.f…][Z]). Inside this library an instant is a two-part TAI Julian date and
// every duration is in SI seconds with leap seconds counted (via ERFA): t = 1 s before
// 2017-01-01T00:00:00 UTC formats as 2016-12-31T23:59:60.
//
// Nothing here prints. Bad files give hamilton::InputError ("FILE:LINE: message"); bad arguments
// from the calling program give std::invalid_argument.
#pragma once

#include <hamilton/core/quaternion.hpp>
#include <hamilton/core/input_error.hpp>
#include <hamilton/estimation/measurements.hpp>

#include <Eigen/Core>

#include <array>
#include <cstddef>
#include <filesystem>
#include <iosfwd>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace hamilton::io {

// ---------------------------------------------------------------------------------------------
// CCSDS time tags
// ---------------------------------------------------------------------------------------------
namespace ccsds {

/// An instant on the TAI scale as ERFA's two-part Julian date jd1 + jd2 [days]. The split keeps
/// about 10 ps of resolution over centuries; compare instants with seconds_between().
struct TaiTime {
  double jd1 = 0.0;
  double jd2 = 0.0;
};

/// Parses a CCSDS ASCII time code A (YYYY-MM-DDThh:mm:ss[.d…][Z]) or B (YYYY-DDDThh:mm:ss[.d…][Z])
/// given on `time_system` (one of UTC, TAI, TT, GPS; case-insensitive). All fields need their
/// leading zeros; seconds = 60 is accepted only in UTC, on a day that ends with a leap second.
/// The 'Z' terminator is accepted only for UTC. Throws std::invalid_argument with the reason.
TaiTime parse_time(std::string_view text, std::string_view time_system = "UTC");

/// Formats an instant as UTC time code A with `fraction_digits` (0…9) decimals of seconds,
/// rounded; a leap second shows as ss = 60. No 'Z' is appended. Throws std::invalid_argument for
/// fraction_digits outside 0…9 or an instant ERFA cannot place in UTC (before 1960).
std::string format_utc(const TaiTime& t, int fraction_digits = 6);

/// Elapsed SI seconds from `from` to `to` (negative if `to` is earlier), leap seconds counted.
double seconds_between(const TaiTime& from, const TaiTime& to);

/// The instant `seconds` SI seconds after t (before, if negative). Precondition: finite.
TaiTime add_seconds(const TaiTime& t, double seconds);

}  // namespace ccsds

// ---------------------------------------------------------------------------------------------
// Message model
// ---------------------------------------------------------------------------------------------

/// Message version: 1.0 (504.0-B-1, with ATTITUDE_DIR and QUATERNION_TYPE) or 2.0 (504.0-B-2).
enum class AemVersion { v1_0, v2_0 };

/// AEM 1.0 ATTITUDE_DIR: which way the stored quaternion points (see the file comment).
enum class AemAttitudeDir { a2b, b2a };

/// AEM 1.0 QUATERNION_TYPE: where the scalar QC sits on a data line. AEM 2.0 is always last.
enum class AemQuaternionOrder { scalar_first, scalar_last };

/// Header section. Strings are the file's values with surrounding blanks removed.
struct AemHeader {
  AemVersion version = AemVersion::v2_0;
  std::vector<std::string> comments;
  std::optional<std::string> classification;  ///< AEM 2.0 only
  std::string creation_date;                  ///< CCSDS time string (UTC), as written
  std::string originator;
  std::optional<std::string> message_id;  ///< AEM 2.0 only
};

/// Metadata of one segment, as written (validated; time strings kept verbatim).
struct AemMetadata {
  std::vector<std::string> comments;
  std::string object_name;
  std::string object_id;
  std::optional<std::string> center_name;
  std::string ref_frame_a;
  std::string ref_frame_b;
  AemAttitudeDir attitude_dir = AemAttitudeDir::a2b;  ///< AEM 2.0: always a2b
  std::string time_system;                            ///< upper case: UTC, TAI, TT or GPS
  std::string start_time;
  std::optional<std::string> useable_start_time;
  std::optional<std::string> useable_stop_time;
  std::string stop_time;
  std::string attitude_type;  ///< QUATERNION, QUATERNION/DERIVATIVE, QUATERNION/RATE (1.0), QUATERNION/ANGVEL (2.0)
  AemQuaternionOrder quaternion_order = AemQuaternionOrder::scalar_last;  ///< AEM 2.0: always last
  std::optional<std::string> euler_rot_seq;  ///< accepted and kept; meaningless for quaternions
  std::optional<std::string> rate_frame;     ///< RATE_FRAME (1.0) or ANGVEL_FRAME (2.0), raw
  std::optional<std::string> interpolation_method;
  std::optional<int> interpolation_degree;
};

/// One data line.
struct AemRecord {
  double t = 0.0;  ///< [s] SI seconds since the reader's reference epoch (leap seconds counted)
  /// The attitude of REF_FRAME_B relative to REF_FRAME_A in our convention, q_A_B, unit norm
  /// (normalized after the tolerance check), with ATTITUDE_DIR and QUATERNION_TYPE already applied.
  Quaternion q_A_B = Quaternion::identity();
  /// The values after the quaternion (QUATERNION/DERIVATIVE: 4, QUATERNION/RATE or /ANGVEL: 3),
  /// exactly as written: file order and file units (1/s or deg/s), not converted. extra_count = 0
  /// for ATTITUDE_TYPE = QUATERNION.
  std::array<double, 4> extra{};
  int extra_count = 0;
  std::size_t line = 0;  ///< 1-based line in the source, for error messages
};

/// One metadata block and its data block.
struct AemSegment {
  std::string source;          ///< file name (or the name given to the parser) for error messages
  std::size_t meta_line = 0;   ///< line of META_START
  AemMetadata metadata;
  double start_t = 0.0;        ///< START_TIME [s] since the reference epoch
  double stop_t = 0.0;         ///< STOP_TIME [s]
  std::optional<double> useable_start_t;
  std::optional<double> useable_stop_t;
  std::vector<std::string> data_comments;  ///< COMMENT lines right after DATA_START
  std::vector<AemRecord> records;           ///< at least one; t strictly increasing
};

struct AemMessage {
  AemHeader header;
  std::vector<AemSegment> segments;  ///< at least one
};

// ---------------------------------------------------------------------------------------------
// Reader
// ---------------------------------------------------------------------------------------------

struct AemReadOptions {
  /// A data quaternion is accepted when | |q| − 1 | ≤ unit_tolerance, then normalized. The default
  /// admits files printed with 6 significant digits (rounding alone leaves up to ~1e-6).
  double unit_tolerance = 1e-5;
};

/// Parses AEM KVN text. `source_name` is used in error messages; `reference_epoch_utc` (a CCSDS
/// UTC time string such as a dataset's "2026-03-20T00:00:00Z") is t = 0 for every t in the result.
///
/// Accepted: versions 1.0 and 2.0; blank lines anywhere; CR, LF, CR LF or LF CR line ends; TAB as a
/// blank; COMMENT lines where the standard allows them (after CCSDS_AEM_VERS, at the start of a
/// metadata block, right after DATA_START); any number of segments; metadata keywords in any order;
/// ATTITUDE_TYPE QUATERNION, QUATERNION/DERIVATIVE and QUATERNION/RATE (1.0) or /ANGVEL (2.0);
/// TIME_SYSTEM UTC, TAI, TT or GPS; enumerated values in upper or lower case.
/// Rejected, as InputError at FILE:LINE: unknown or duplicate keyword for the block and version,
/// missing mandatory keyword (reported at the line that closes the block), a keyword outside its
/// block, comments elsewhere, wrong field count on a data line, a field that is not a finite number,
/// bad time format, START_TIME > STOP_TIME, USEABLE_* outside START/STOP, data epochs outside
/// START_TIME…STOP_TIME or not strictly increasing, a quaternion beyond unit_tolerance, lines over
/// 254 characters or with control characters, a missing DATA_STOP at the end, no segment at all.
/// Never throws anything but InputError for bad text (std::invalid_argument for a bad
/// reference_epoch_utc, std::bad_alloc when out of memory).
AemMessage parse_aem(std::istream& in, const std::string& source_name, std::string_view reference_epoch_utc,
                     const AemReadOptions& options = {});

/// parse_aem() over an in-memory text.
AemMessage parse_aem_string(std::string_view text, const std::string& source_name,
                            std::string_view reference_epoch_utc, const AemReadOptions& options = {});

/// parse_aem() over a file; an unreadable file is InputError(path, 0, …).
AemMessage read_aem(const std::filesystem::path& path, std::string_view reference_epoch_utc,
                    const AemReadOptions& options = {});

/// The segment's attitude as (t, q_I_B) samples, given which frame name is the inertial one.
/// Frame names match as CCSDS text values do: case-insensitive, '_' equal to a blank, runs of
/// blanks equal to one. If REF_FRAME_A is the inertial frame, q_I_B = q_A_B; if REF_FRAME_B is,
/// q_I_B = q_A_B* (the body is frame A). Throws InputError (segment.source, META_START line) when
/// neither frame, or both, match `inertial_frame`. bias is left empty.
std::vector<AttitudeSample> to_q_inertial_body(const AemSegment& segment, std::string_view inertial_frame);

// ---------------------------------------------------------------------------------------------
// Writer
// ---------------------------------------------------------------------------------------------

/// What to write around a series of q_I_B. Text values (names, frames, originator, message id) must
/// be printable ASCII, non-empty, without leading/trailing blanks, and all upper or all lower case
/// (504.0-B-2 6.8.6); comments may be any case. Lines may not exceed 254 characters.
struct AemWriteOptions {
  AemVersion version = AemVersion::v2_0;
  /// AEM 1.0 only; AEM 2.0 requires a2b and scalar_last (std::invalid_argument otherwise).
  AemAttitudeDir attitude_dir = AemAttitudeDir::a2b;
  AemQuaternionOrder quaternion_order = AemQuaternionOrder::scalar_last;
  /// false: REF_FRAME_A = inertial_frame, REF_FRAME_B = body_frame; true: the other way round.
  bool body_is_frame_a = false;
  std::string inertial_frame = "ICRF";
  std::string body_frame = "SC_BODY_1";
  std::string object_name = "UNKNOWN";
  std::string object_id = "UNKNOWN";
  std::optional<std::string> center_name = std::string("EARTH");
  std::string originator = "HAMILTON";
  std::optional<std::string> message_id;  ///< AEM 2.0 only
  /// CCSDS UTC string for CREATION_DATE; empty = the current system time (UTC, whole seconds).
  std::string creation_date;
  std::vector<std::string> header_comments;
  std::vector<std::string> metadata_comments;
  /// START_TIME / STOP_TIME [s since epoch]; default the first / last sample. Must enclose the samples.
  std::optional<double> start_t;
  std::optional<double> stop_t;
  std::optional<double> useable_start_t;  ///< must lie within START…STOP
  std::optional<double> useable_stop_t;
  std::optional<std::string> interpolation_method;  ///< e.g. "LINEAR", "LAGRANGE"
  std::optional<int> interpolation_degree;          ///< required with interpolation_method
  int time_fraction_digits = 6;  ///< decimals of seconds in epochs, 0…9
};

/// Writes a one-segment AEM (TIME_SYSTEM = UTC, ATTITUDE_TYPE = QUATERNION) for samples of
/// (t [s since epoch_utc], q_I_B). The written quaternion is the one the metadata define (see the
/// file comment), with the sign chosen so that QC ≥ 0 (504.0-B-1 3.2.5.3.1 recommends it); 16
/// significant digits. Preconditions, else std::invalid_argument: at least one sample; t finite and
/// strictly increasing, also after rounding to time_fraction_digits; every q_I_B unit within 1e-6;
/// valid options. `epoch_utc` is a CCSDS UTC string (e.g. "2026-03-20T00:00:00Z").
void write_aem(std::ostream& out, const std::vector<AttitudeSample>& samples, std::string_view epoch_utc,
               const AemWriteOptions& options = {});

/// write_aem() into a string.
std::string format_aem(const std::vector<AttitudeSample>& samples, std::string_view epoch_utc,
                       const AemWriteOptions& options = {});

/// write_aem() into a file, atomically: the text goes to a unique temporary file in the same
/// directory, which is flushed to disk and renamed over `path`; on any failure the temporary is
/// removed, an existing file at `path` is left as it was, and InputError(path, 0, reason) is thrown
/// (std::invalid_argument for bad arguments, before anything is written).
void write_aem_file(const std::filesystem::path& path, const std::vector<AttitudeSample>& samples,
                    std::string_view epoch_utc, const AemWriteOptions& options = {});

}  // namespace hamilton::io
