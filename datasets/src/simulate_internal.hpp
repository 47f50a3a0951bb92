// Private helpers shared by the simulator's source files.
#pragma once

#include <string>

namespace hamilton::simulate_detail {

/// Empty when `s` is a UTC time Instant::from_utc_iso accepts (YYYY-MM-DDThh:mm:ss[.f…]Z, a valid
/// date and time, second 60 only where ERFA's table has a leap second); otherwise the reason.
std::string utc_epoch_error(const std::string& s);

}  // namespace hamilton::simulate_detail
